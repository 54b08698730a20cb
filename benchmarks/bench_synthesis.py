"""Time exact and fast synthesis against the loop transcription of the contract.

For n = 1..4 expression axes, 20 joints and prototypes of about 200 frames,
prints the median time per call of the naive baseline (gesturelab.reference,
measured in this same run), of the exact mode and of the fast mode, the
exact/naive speed-up, and the fast mode's largest angular deviation from the
exact mode. Targets (2-core machine): exact >= 4x faster than naive; fast
<= 0.25 ms at n = 3.

    .venv/bin/python benchmarks/bench_synthesis.py [--repeats 30]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from synthetic import prototype_set

from gesturelab import Synthesizer, load_library, quat
from gesturelab.reference import naive_synthesize_rotations


def median_time_s(fn, repeats: int) -> float:
    fn()  # warm caches
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(2026)
    print("n  frames  naive_ms  exact_ms  fast_ms  exact_speedup  fast_max_dev_deg")
    for n in range(1, 5):
        ps = prototype_set(n, n, n_joints=20, frames=(190, 211), spread_rad=0.6)
        synth = Synthesizer(ps)
        params = rng.random((args.repeats, n))
        p = params[0]
        naive = median_time_s(lambda p=p, ps=ps: naive_synthesize_rotations(ps, p), 5)
        exact = median_time_s(lambda p=p, s=synth: s(p), args.repeats)
        fast = median_time_s(lambda p=p, s=synth: s(p, method="fast"), args.repeats * 10)
        dev = max(
            float(np.max(quat.angle_between(synth(q).rotations, synth(q, method="fast").rotations)))
            for q in params
        )
        frames = synth(p).n_frames
        print(
            f"{n}  {frames:6d}  {naive * 1e3:8.2f}  {exact * 1e3:8.3f}  {fast * 1e3:7.3f}  "
            f"{naive / exact:13.1f}x  {np.degrees(dev):16.3f}"
        )

    print("\nshipped gestures: fast mode's largest deviation from exact over 50 random parameters")
    for gesture in load_library():
        synth = Synthesizer(gesture.prototypes)
        params = rng.random((50, len(gesture.axes)))
        dev = max(
            float(np.max(quat.angle_between(synth(q).rotations, synth(q, method="fast").rotations)))
            for q in params
        )
        print(f"  {gesture.name:6s} axes {gesture.axes}: {np.degrees(dev):.3f} deg")


if __name__ == "__main__":
    main()
