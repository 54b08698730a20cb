"""Time the record parser against the byte-at-a-time transcription of its contract.

Builds one stream of a 5-bird flock in group mode (POSITION/QUATERNION, 15
bytes a record) with line noise (random garbage bursts and dropped bytes),
feeds it in chunks of several sizes to `RecordParser` and to the baseline
`gesturelab.tracker._reference.BytewiseParser` (measured in this same run),
checks they agree, and prints records per second and the speed-up. Also
prints the emulator's pty throughput as a multiple of real time at 50 Hz.

A live flock at 50 Hz sends 5 x 50 = 250 records per second: both parsers
are far faster; the ratio matters for replaying long raw captures and for
leaving the host's CPU to the avatar. Target (2-core machine): >= 10x at
4096-byte chunks.

    .venv/bin/python benchmarks/bench_tracker.py [--records 20000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gesturelab.tracker._reference import BytewiseParser
from gesturelab.tracker.protocol import OutputFormat, RecordParser, encode_record

FMT = OutputFormat.POSITION_QUATERNION
BIRDS = 5


def noisy_stream(n_records: int, rng: np.random.Generator) -> bytes:
    q = rng.normal(size=(n_records, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    p = rng.uniform(-0.8, 0.8, (n_records, 3))
    out = bytearray()
    for k in range(0, n_records, BIRDS):
        for b in range(BIRDS):
            i = min(k + b, n_records - 1)
            rec = bytearray(encode_record(FMT, quaternion_xyzw=q[i], position_m=p[i],
                                          address=b + 1))
            if rng.random() < 0.01:
                del rec[int(rng.integers(len(rec)))]
            out += rec
        if rng.random() < 0.01:
            out += rng.integers(0, 256, int(rng.integers(1, 20))).astype(np.uint8).tobytes()
    return bytes(out)


def best_time_s(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def run_fast(data: bytes, chunk: int) -> RecordParser:
    p = RecordParser(FMT, group_mode=True)
    for i in range(0, len(data), chunk):
        p.feed(data[i:i + chunk])
    return p


def run_naive(data: bytes, chunk: int) -> BytewiseParser:
    p = BytewiseParser(FMT, group_mode=True)
    for i in range(0, len(data), chunk):
        p.feed(data[i:i + chunk])
    return p


def emulator_speed(seconds: float = 2.0) -> float:
    """Virtual seconds recorded per real second at speed 50, 5 birds."""
    from gesturelab.tracker.emulator import FlockEmulator, PtyEmulator, ScriptedSource
    from gesturelab.tracker.port import FlockOfBirds

    src = ScriptedSource.synthetic(BIRDS, duration_s=seconds)
    emu = FlockEmulator(src, addresses=range(1, BIRDS + 1))
    with PtyEmulator(emu, speed=50.0) as pty, FlockOfBirds.open(
            pty.port, addresses=range(1, BIRDS + 1)) as fob:
        fob.configure(output_format=FMT, autoconfig_wait_s=0.0)
        t0 = time.perf_counter()
        rec = fob.record(duration_s=seconds, rate_hz=50.0)
        dt = time.perf_counter() - t0
    assert rec.lost_frames == 0
    return seconds / dt


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    data = noisy_stream(args.records, np.random.default_rng(2026))
    print(f"stream: {len(data)} bytes, {args.records} records sent, 5 birds, group mode")
    print("chunk_bytes  naive_rec_per_s  fast_rec_per_s  speedup  records  dropped_bytes")
    for chunk in (15, 64, 512, 4096):
        fast = run_fast(data, chunk)
        naive = run_naive(data, chunk)
        assert (fast.records, fast.dropped_bytes) == (naive.records, naive.dropped_bytes)
        t_naive = best_time_s(lambda c=chunk: run_naive(data, c), max(1, args.repeats // 2))
        t_fast = best_time_s(lambda c=chunk: run_fast(data, c), args.repeats)
        print(f"{chunk:11d}  {fast.records / t_naive:15.0f}  {fast.records / t_fast:14.0f}  "
              f"{t_naive / t_fast:7.1f}  {fast.records:7d}  {fast.dropped_bytes:13d}")
    print(f"emulator over a pty at speed x50: {emulator_speed():.1f} x real time")


if __name__ == "__main__":
    main()
