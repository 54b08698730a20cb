"""BVH read time: `gesturelab.bvh.read_bvh` against a plain-Python parser.

The baseline is the straightforward reader one writes first: walk the
tokens, build the hierarchy, then ``float()`` every value into nested lists
(the shape of the pure-Python BVH packages on PyPI). Both read the real
Mixamo clip (69 frames x 168 channels) and, because that file is small, the
same clip repeated to 2070 frames (about a minute at 30 fps). The baseline's
output is checked against ours before timing. Also reported: conversion of
the parsed clip to a `Motion` (Euler channels -> quaternions).

Run: ``.venv/bin/python benchmarks/bench_bvh.py [--bvh FILE] [--repeat N]``
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from gesturelab.bvh import bvh_to_motion, parse_bvh

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_BVH = ROOT.parent / "shared" / "datasets" / "bvh" / "mixamo_freebvh.bvh"


def baseline_parse(text: str) -> tuple[list[tuple[str, int, list[float], list[str]]], float, list]:
    """Token-walking BVH parser in plain Python: joints, frame time, frames."""
    tokens = text.split()
    joints: list[tuple[str, int, list[float], list[str]]] = []
    stack: list[int] = []
    i = 0
    in_end = False
    while tokens[i] != "MOTION":
        t = tokens[i]
        if t in ("ROOT", "JOINT"):
            joints.append((tokens[i + 1], stack[-1] if stack else -1, [], []))
            i += 2
        elif t == "End":
            in_end = True
            i += 2
        elif t == "{":
            if not in_end:
                stack.append(len(joints) - 1)
            i += 1
        elif t == "}":
            if in_end:
                in_end = False
            else:
                stack.pop()
            i += 1
        elif t == "OFFSET":
            if not in_end:
                joints[-1][2].extend(float(x) for x in tokens[i + 1 : i + 4])
            i += 4
        elif t == "CHANNELS":
            n = int(tokens[i + 1])
            joints[-1][3].extend(tokens[i + 2 : i + 2 + n])
            i += 2 + n
        else:
            i += 1
    n_frames = int(tokens[i + 2])
    frame_time = float(tokens[i + 5])
    i += 6
    n_ch = sum(len(j[3]) for j in joints)
    frames = []
    for _ in range(n_frames):
        frames.append([float(x) for x in tokens[i : i + n_ch]])
        i += n_ch
    return joints, frame_time, frames


def repeated(text: str, times: int) -> str:
    head, _, motion = text.partition("MOTION")
    lines = [ln for ln in motion.splitlines() if ln.strip()]
    frames = lines[2:]
    body = "\n".join(frames * times)
    return f"{head}MOTION\nFrames: {len(frames) * times}\n{lines[1]}\n{body}\n"


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bvh", type=Path, default=DEFAULT_BVH)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    if not args.bvh.exists():
        raise SystemExit(f"{args.bvh} not found (the shared datasets folder is needed)")
    text = args.bvh.read_text()
    for label, body in (("Mixamo clip", text), ("Mixamo clip x30", repeated(text, 30))):
        ours = parse_bvh(body)
        joints, frame_time, frames = baseline_parse(body)
        assert [j[0] for j in joints] == list(ours.joint_names)
        assert frame_time == ours.frame_time_s
        np.testing.assert_array_equal(np.array(frames), ours.values)
        t_ours = best_of(lambda b=body: parse_bvh(b), args.repeat)
        t_base = best_of(lambda b=body: baseline_parse(b), args.repeat)
        t_conv = best_of(lambda o=ours: bvh_to_motion(o, metres_per_unit=0.01), args.repeat)
        print(
            f"{label}: {ours.n_frames} frames x {ours.values.shape[1]} channels; "
            f"parse {t_ours * 1e3:.2f} ms vs plain Python {t_base * 1e3:.2f} ms "
            f"(x{t_base / t_ours:.1f} faster); to Motion {t_conv * 1e3:.2f} ms"
        )


if __name__ == "__main__":
    main()
