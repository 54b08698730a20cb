"""Per-user speed calibration on real pen data: the $1 logs.

Six writers x 16 shapes x {slow, medium, fast} x 10 repetitions. For each
writer a `Calibration` is fitted from 3 inks of each speed of every shape
(per-letter ranges: one per shape), the other 7 of each are normalised, and
each is classified by its normalised speed: below 1/4 slow, above 3/4 fast,
else medium ("medium" is the writer's usual). The baseline is the same
classification with one calibration for everyone (thresholds on raw
duration from all writers' calibration inks pooled).

It also reports where each speed lands (usual should sit at 0.5), and the
size/speed correlation of the expression parameters before and after the
decorrelated map.

Run: ``.venv/bin/python benchmarks/bench_calibration.py [--data DIR] [--seeds N]``
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gesturelab.calibration import Axis, Calibration, Range
from gesturelab.features import feature_matrix
from gesturelab.ink_io import Dollar1Gesture, load_dollar1
from gesturelab.mapping import direct_map, fit_decorrelated_map

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = ROOT.parent / "shared" / "datasets" / "dollar1"
CONDITION = {"slow": "slow", "medium": "usual", "fast": "fast"}
SPEEDS = ("slow", "medium", "fast")
N_CALIBRATION = 3
TARGET = 0.95
#: The $1 logs vary only speed; for the correlation the size range of each
#: letter is set by hand (the workbench's sliders) at usual area /4 .. x4.
SIZE_SPAN = 4.0

SPEED_LOG = Axis("speed", "duration_s", low="slow", high="fast", floor=1e-3, increasing=False)
SPEED_LINEAR = Axis(
    "speed", "duration_s", low="slow", high="fast", scale="linear", increasing=False
)
SPEED_MEAN_SPEED = Axis("speed", "mean_speed_px_s", low="slow", high="fast", floor=1e-3)
SIZE_LOG = Axis("size", "area_px2", low="small", high="large", floor=1.0)


def classify(v: np.ndarray) -> np.ndarray:
    """0 slow, 1 medium, 2 fast by the fixed thresholds 1/4 and 3/4."""
    return np.where(v < 0.25, 0, np.where(v > 0.75, 2, 1))


def split_first(gestures: Sequence[Dollar1Gesture]) -> np.ndarray:
    """Calibration mask: repetitions 1..3 of each writer, shape and speed."""
    return np.array([g.number <= N_CALIBRATION for g in gestures])


def split_random(gestures: Sequence[Dollar1Gesture], rng: np.random.Generator) -> np.ndarray:
    """Calibration mask: 3 random repetitions of each writer, shape and speed."""
    groups: dict[tuple, list[int]] = {}
    for i, g in enumerate(gestures):
        groups.setdefault((g.subject, g.shape, g.speed), []).append(i)
    mask = np.zeros(len(gestures), dtype=bool)
    for idx in groups.values():
        mask[rng.choice(idx, N_CALIBRATION, replace=False)] = True
    return mask


def evaluate(
    gestures: Sequence[Dollar1Gesture],
    raw: dict[str, np.ndarray],
    cal_mask: np.ndarray,
    *,
    axis: Axis,
    per_writer: bool,
    per_letter: bool,
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Normalised speed of every held-out ink, its true class, and fit notes."""
    subj = np.array([g.subject for g in gestures])
    truth = np.array([SPEEDS.index(g.speed) for g in gestures])
    groups = sorted(set(subj)) if per_writer else [None]
    values = np.full(len(gestures), np.nan)
    notes: list[str] = []
    for s in groups:
        mine = np.ones(len(gestures), bool) if s is None else subj == s
        fit_idx = np.flatnonzero(mine & cal_mask)
        cal = Calibration.fit(
            [gestures[i].ink for i in fit_idx],
            [CONDITION[gestures[i].speed] for i in fit_idx],
            axes=(axis,),
        )
        notes += list(cal.notes)
        for i in np.flatnonzero(mine & ~cal_mask):
            letter = gestures[i].shape if per_letter else None
            values[i] = cal.normalise({axis.feature: raw[axis.feature][i]}, letter=letter)["speed"]
    test = ~cal_mask
    return values[test], truth[test], notes


def accuracy(values: np.ndarray, truth: np.ndarray) -> float:
    return float(np.mean(classify(values) == truth))


def ceilings(
    gestures: Sequence[Dollar1Gesture], durations: np.ndarray, cal_mask: np.ndarray
) -> tuple[float, float]:
    """What no calibration from these inks can beat, per writer and shape on log duration.

    1. Anchors (class means) from all 10 repetitions, judged on all of them.
    2. The two thresholds that classify the held-out inks best, found on
       those very inks (an upper bound for any threshold rule).
    """
    u = -np.log(durations)
    truth = np.array([SPEEDS.index(g.speed) for g in gestures])
    cell = np.array([f"{g.subject}/{g.shape}" for g in gestures])
    hits_in = hits_best = n_best = 0
    for c in sorted(set(cell)):
        m = cell == c
        anchors = [float(np.mean(u[m & (truth == k)])) for k in range(3)]
        v = np.clip(np.interp(u[m], anchors, [0.0, 0.5, 1.0]), 0.0, 1.0)
        hits_in += int(np.sum(classify(v) == truth[m]))
        x, y = u[m & ~cal_mask], truth[m & ~cal_mask]
        xs = np.sort(x)
        cuts = np.concatenate([[-np.inf], (xs[1:] + xs[:-1]) / 2, [np.inf]])
        best = 0
        for i, b1 in enumerate(cuts):
            for b2 in cuts[i:]:
                best = max(best, int(np.sum(np.where(x < b1, 0, np.where(x > b2, 2, 1)) == y)))
        hits_best += best
        n_best += len(x)
    return hits_in / len(gestures), hits_best / n_best


def drift(gestures: Sequence[Dollar1Gesture], durations: np.ndarray) -> dict[str, tuple]:
    """Mean log-duration of repetitions 1-3 and 4-10 relative to their cell's mean."""
    u = np.log(durations)
    cell = np.array([f"{g.subject}/{g.shape}/{g.speed}" for g in gestures])
    dev = np.empty_like(u)
    for c in set(cell):
        m = cell == c
        dev[m] = u[m] - u[m].mean()
    num = np.array([g.number for g in gestures])
    speed = np.array([g.speed for g in gestures])
    return {
        s: (
            float(np.mean(dev[(speed == s) & (num <= 3)])),
            float(np.mean(dev[(speed == s) & (num > 3)])),
        )
        for s in SPEEDS
    }


def correlation_study(gestures: Sequence[Dollar1Gesture], cal_mask: np.ndarray) -> list[tuple]:
    """Per writer: r(size, speed) of the parameters, direct vs decorrelated."""
    rows = []
    subj = np.array([g.subject for g in gestures])
    for s in sorted(set(subj)):
        fit_idx = np.flatnonzero((subj == s) & cal_mask)
        test_idx = np.flatnonzero((subj == s) & ~cal_mask)
        inks = [gestures[i].ink for i in fit_idx]
        conds = [CONDITION[gestures[i].speed] for i in fit_idx]
        speed_cal = Calibration.fit(inks, conds, axes=(SPEED_LOG,))
        ranges = {k: dict(v) for k, v in speed_cal.ranges.items()}
        areas = feature_matrix(inks, ["area_px2"])[:, 0]
        labels = np.array([ink.label for ink in inks])
        usual = np.array([c == "usual" for c in conds])
        for letter in ranges:
            sel = usual if letter == "*" else usual & (labels == letter)
            u = float(np.exp(np.mean(np.log(np.maximum(areas[sel], 1.0)))))
            ranges[letter]["size"] = Range(u / SIZE_SPAN, u, u * SIZE_SPAN)
        cal = Calibration((SIZE_LOG, SPEED_LOG), ranges, user=f"s{s:02d}")
        direct = direct_map()
        decor = fit_decorrelated_map(cal, inks, conds)
        norm = np.array([list(cal.normalise_ink(gestures[i].ink).values()) for i in test_idx])
        before = direct.apply(norm)
        after = decor.apply(norm)
        rows.append(
            (
                s,
                float(np.corrcoef(before[:, 0], before[:, 1])[0, 1]),
                float(np.corrcoef(after[:, 0], after[:, 1])[0, 1]),
                float(decor.leak_matrix()[0, 1]),
            )
        )
    return rows


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--seeds", type=int, default=10, help="random calibration splits")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    gestures = load_dollar1(args.data)
    t_load = time.perf_counter() - t0
    names = ["duration_s", "mean_speed_px_s"]
    raw_m = feature_matrix([g.ink for g in gestures], names)
    raw = {n: raw_m[:, i] for i, n in enumerate(names)}
    writers = sorted({g.subject for g in gestures})
    shapes = sorted({g.shape for g in gestures})
    print(
        f"$1 logs: {len(gestures)} inks, writers {writers}, {len(shapes)} shapes "
        f"(read in {t_load:.2f} s)"
    )
    first = split_first(gestures)
    print(
        f"calibration: repetitions 1-{N_CALIBRATION} of each writer, shape and speed "
        f"({int(first.sum())} inks); held out: {int((~first).sum())}\n"
    )

    variants = [
        ("no calibration: raw duration, one range for everyone", SPEED_LINEAR, False, False),
        ("no calibration: log duration, one range for everyone", SPEED_LOG, False, False),
        ("per writer, pooled over shapes, log duration", SPEED_LOG, True, False),
        ("per writer and shape, linear duration", SPEED_LINEAR, True, True),
        ("per writer and shape, log mean pen-tip speed", SPEED_MEAN_SPEED, True, True),
        ("per writer and shape, log duration  [chosen]", SPEED_LOG, True, True),
    ]
    print(f"{'speed classification (held-out inks)':58s} accuracy")
    chosen = None
    for name, axis, per_writer, per_letter in variants:
        t1 = time.perf_counter()
        values, truth, notes = evaluate(
            gestures, raw, first, axis=axis, per_writer=per_writer, per_letter=per_letter
        )
        dt = time.perf_counter() - t1
        print(f"  {name:56s} {accuracy(values, truth):.4f}   ({dt:.2f} s)")
        if "[chosen]" in name:
            chosen = (values, truth, notes)
    assert chosen is not None
    values, truth, notes = chosen
    acc = accuracy(values, truth)

    rng = np.random.default_rng(20070101)
    rand = []
    for _ in range(args.seeds):
        v, t, _n = evaluate(
            gestures,
            raw,
            split_random(gestures, rng),
            axis=SPEED_LOG,
            per_writer=True,
            per_letter=True,
        )
        rand.append(accuracy(v, t))
    print(
        f"  {'same, 3 random repetitions per cell (' + str(args.seeds) + ' splits)':56s} "
        f"{np.mean(rand):.4f} +- {np.std(rand):.4f}"
    )
    ceil_in, ceil_best = ceilings(gestures, raw["duration_s"], first)
    print(f"  {'ceiling: anchors from all 10 repetitions (in-sample)':56s} {ceil_in:.4f}")
    print(f"  {'ceiling: best two thresholds chosen on the held-out inks':56s} {ceil_best:.4f}")
    print(
        f"\ntarget >= {TARGET}: {'met' if acc >= TARGET else 'NOT met'} "
        f"(chosen variant, first repetitions: {acc:.4f})"
    )

    subj_test = np.array([g.subject for g, c in zip(gestures, first, strict=True) if not c])
    print(
        "\nper writer (chosen): "
        + "  ".join(
            f"s{s:02d} {accuracy(values[subj_test == s], truth[subj_test == s]):.3f}"
            for s in writers
        )
    )
    pred = classify(values)
    print("confusion (rows true slow/medium/fast, columns predicted):")
    for k, name in enumerate(SPEEDS):
        counts = [int(np.sum((truth == k) & (pred == j))) for j in range(3)]
        print(f"  {name:7s} " + " ".join(f"{c:5d}" for c in counts))
    print(
        "median normalised speed of held-out inks: "
        + ", ".join(f"{name} {np.median(values[truth == k]):.3f}" for k, name in enumerate(SPEEDS))
    )
    print(
        "drift, mean log duration minus its cell's mean (repetitions 1-3 / 4-10): "
        + ", ".join(
            f"{k} {a:+.3f}/{b:+.3f}" for k, (a, b) in drift(gestures, raw["duration_s"]).items()
        )
    )
    print(f"letters whose ends were borrowed from the pooled span: {len(notes)}")
    for n in notes:
        print(f"  {n}")

    print(
        "\nsize/speed correlation of the parameters, held-out inks "
        f"(size range set by hand at usual /{SIZE_SPAN:g} .. x{SIZE_SPAN:g}):"
    )
    print(f"  {'writer':8s} {'direct r':>9s} {'decorrelated r':>15s} {'leak size<-speed':>17s}")
    rows = correlation_study(gestures, first)
    for s, r0, r1, leak in rows:
        print(f"  s{s:02d}      {r0:9.3f} {r1:15.3f} {leak:17.3f}")
    r0s = np.array([r[1] for r in rows])
    r1s = np.array([r[2] for r in rows])
    print(f"  mean |r|  {np.mean(np.abs(r0s)):9.3f} {np.mean(np.abs(r1s)):15.3f}")

    t2 = time.perf_counter()
    inks = [g.ink for g in gestures if g.subject == writers[0] and g.number <= N_CALIBRATION]
    conds = [CONDITION[g.speed] for g in gestures if g.subject == writers[0] and g.number <= 3]
    reps = 5
    for _ in range(reps):
        cal = Calibration.fit(inks, conds, axes=(SPEED_LOG,))
    t_fit = (time.perf_counter() - t2) / reps
    sample = [g.ink for g in gestures[:500]]
    t3 = time.perf_counter()
    for ink in sample:
        cal.normalise_ink(ink)
    t_norm = (time.perf_counter() - t3) / len(sample)
    print(
        f"\ntimings: fit from {len(inks)} inks {t_fit * 1e3:.1f} ms; "
        f"measure + normalise one ink {t_norm * 1e6:.0f} us"
    )


if __name__ == "__main__":
    main()
