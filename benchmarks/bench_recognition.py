"""Benchmark the $P recognizer on the $1 pen logs (16 shapes, 6 writers, 3 speeds).

Prints:

1. user-dependent accuracy with 1, 3 and 5 templates per class, per speed
   (templates and the test sample from one writer at one speed, the $1
   paper's protocol: random templates, one other sample per class tested);
2. user-independent accuracy (templates from the other five writers);
3. score distributions and rejection rates for shapes in and out of the
   template set, the evidence for the default threshold;
4. the time per recognition with 16 classes x 5 templates against two
   baselines measured in the same run: the paper's matcher as plain Python
   loops (`naive_cloud_distance` over every template) and the vectorised
   matcher without pruning (`Recognizer.distances`); ratios are printed;
5. accuracy and time for three values of $P's start-point parameter epsilon.

Usage::

    .venv/bin/python benchmarks/bench_recognition.py [--reps 20] [--data PATH] [--timing-only]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from gesturelab.ink_io import DOLLAR1_SPEEDS, load_dollar1
from gesturelab.recognition import (
    DEFAULT_THRESHOLD,
    EPSILON,
    N_POINTS,
    Recognizer,
    default_recognizer,
    naive_cloud_distance,
    start_indices,
)

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "dollar1"


def user_dependent(by_cell, rng, reps):
    """Accuracy per (speed, templates per class)."""
    hits = defaultdict(list)
    for (_subject, speed), by_shape in sorted(by_cell.items()):
        shapes = sorted(by_shape)
        for n_tmpl in (1, 3, 5):
            for _ in range(reps):
                templates, tests = [], []
                for shape in shapes:
                    order = rng.permutation(len(by_shape[shape]))
                    templates += [by_shape[shape][i] for i in order[:n_tmpl]]
                    tests.append(by_shape[shape][order[n_tmpl]])
                rec = Recognizer(templates, threshold=0.0)
                for ink in tests:
                    hits[speed, n_tmpl].append(rec.recognize(ink).label == ink.label)
    return hits


def user_independent(gestures, rng, reps, n_tmpl, *, epsilon=EPSILON):
    """Accuracy with templates drawn from the other writers."""
    subjects = sorted({g.subject for g in gestures})
    hits = []
    for held in subjects:
        pool = defaultdict(list)
        for g in gestures:
            if g.subject != held:
                pool[g.shape].append(g.ink)
        tests = [g.ink for g in gestures if g.subject == held]
        for _ in range(reps):
            templates = []
            for shape in sorted(pool):
                order = rng.permutation(len(pool[shape]))[:n_tmpl]
                templates += [pool[shape][i] for i in order]
            rec = Recognizer(templates, threshold=0.0, epsilon=epsilon)
            pick = rng.choice(len(tests), size=48, replace=False)
            hits += [rec.recognize(tests[i]).label == tests[i].label for i in pick]
    return hits


def rejection(by_cell, rng, reps):
    """Scores of in-set (correct / wrong) and out-of-set queries, user-dependent."""
    correct, wrong, outside = [], [], []
    for by_shape in by_cell.values():
        shapes = sorted(by_shape)
        for _ in range(reps):
            known = set(rng.choice(shapes, size=len(shapes) // 2, replace=False).tolist())
            templates, tests = [], []
            for shape in shapes:
                order = rng.permutation(len(by_shape[shape]))
                if shape in known:
                    templates += [by_shape[shape][i] for i in order[:5]]
                tests.append(by_shape[shape][order[5]])
            rec = Recognizer(templates, threshold=0.0)
            for ink in tests:
                r = rec.recognize(ink)
                if ink.label not in known:
                    outside.append(r.score)
                elif r.best_label == ink.label:
                    correct.append(r.score)
                else:
                    wrong.append(r.score)
    return np.array(correct), np.array(wrong), np.array(outside)


def rejection_user_independent(gestures, rng, reps):
    """As `rejection`, with 5 templates per known shape from the other writers."""
    correct, wrong, outside = [], [], []
    shapes = sorted({g.shape for g in gestures})
    for held in sorted({g.subject for g in gestures}):
        pool = defaultdict(list)
        for g in gestures:
            if g.subject != held:
                pool[g.shape].append(g.ink)
        tests = [g.ink for g in gestures if g.subject == held]
        for _ in range(reps):
            known = set(rng.choice(shapes, size=len(shapes) // 2, replace=False).tolist())
            templates = [
                pool[s][i] for s in sorted(known) for i in rng.permutation(len(pool[s]))[:5]
            ]
            rec = Recognizer(templates, threshold=0.0)
            for i in rng.choice(len(tests), size=48, replace=False):
                r = rec.recognize(tests[i])
                if tests[i].label not in known:
                    outside.append(r.score)
                elif r.best_label == tests[i].label:
                    correct.append(r.score)
                else:
                    wrong.append(r.score)
    return np.array(correct), np.array(wrong), np.array(outside)


def print_scores(correct, wrong, outside):
    for name, s in (("known, right", correct), ("known, wrong", wrong), ("unknown", outside)):
        if len(s):
            q = np.percentile(s, [1, 5, 25, 50, 75, 95])
            print(f"   {name:>13} (n={len(s):5d}): 1/5/25/50/75/95% = "
                  + " ".join(f"{v:.3f}" for v in q))
    print(f"   {'threshold':>9} {'right kept':>11} {'wrong kept':>11} {'unknown kept':>13}")
    for th in (0.3, 0.4, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75):
        mark = "  <- default" if th == DEFAULT_THRESHOLD else ""
        print(f"   {th:9.2f} {100 * np.mean(correct >= th):10.1f}% "
              f"{100 * np.mean(wrong >= th) if len(wrong) else 0.0:10.1f}% "
              f"{100 * np.mean(outside >= th):12.1f}%{mark}")


def default_letters_on_dollar1(gestures):
    """The authored letter templates against real pen shapes: x and circle
    are letters (x, o); the other 14 shapes are outside the alphabet."""
    rec = default_recognizer(threshold=0.0)
    as_letter = {"x": "x", "circle": "o"}
    inside, outside = defaultdict(list), defaultdict(list)
    for g in gestures[::3]:
        r = rec.recognize(g.ink)
        if g.shape in as_letter:
            inside[g.shape].append((r.best_label == as_letter[g.shape], r.score))
        else:
            outside[g.shape].append(r.score)
    return inside, outside


def time_per_call(fn, items, repeat, clock=time.perf_counter):
    """Median over `repeat` passes of the mean seconds per call."""
    passes = []
    for _ in range(repeat):
        t0 = clock()
        for x in items:
            fn(x)
        passes.append((clock() - t0) / len(items))
    return statistics.median(passes)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--reps", type=int, default=20, help="repetitions per cell")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--timing-only", action="store_true", help="only section 4")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)

    t0 = time.perf_counter()
    gestures = load_dollar1(args.data)
    print(f"read {len(gestures)} gestures from {args.data} in {time.perf_counter() - t0:.1f} s")
    by_cell: dict = defaultdict(lambda: defaultdict(list))
    for g in gestures:
        by_cell[g.subject, g.speed][g.shape].append(g.ink)

    if not args.timing_only:
        accuracy_and_scores(gestures, by_cell, rng, args.reps)
    timing(by_cell)
    if not args.timing_only:
        epsilon_study(gestures, by_cell, rng)


def accuracy_and_scores(gestures, by_cell, rng, reps) -> None:
    """Sections 1 to 3."""
    print(f"\n1. user-dependent accuracy ({reps} repetitions per writer and speed)")
    hits = user_dependent(by_cell, rng, reps)
    print(f"{'templates/class':>16} " + " ".join(f"{s:>8}" for s in DOLLAR1_SPEEDS) + "      all")
    for n_tmpl in (1, 3, 5):
        cells = [np.mean(hits[s, n_tmpl]) for s in DOLLAR1_SPEEDS]
        every = np.mean([h for s in DOLLAR1_SPEEDS for h in hits[s, n_tmpl]])
        row = " ".join(f"{100 * c:7.2f}%" for c in cells)
        print(f"{n_tmpl:>16} {row} {100 * every:7.2f}%")

    print("\n2. user-independent accuracy (templates from the 5 other writers, any speed)")
    for n_tmpl in (1, 5, 10):
        ui = user_independent(gestures, rng, max(1, reps // 4), n_tmpl)
        print(f"   {n_tmpl:>2} templates per class: {100 * np.mean(ui):.2f}% of {len(ui)}")

    print("\n3a. scores, user-dependent: half the shapes known (5 templates each)")
    print_scores(*rejection(by_cell, rng, max(1, reps // 2)))
    print("\n3b. scores, user-independent: half the shapes known (5 templates each)")
    print_scores(*rejection_user_independent(gestures, rng, max(1, reps // 4)))
    print("\n3c. the authored default letters against real pen shapes (every third file)")
    inside, outside = default_letters_on_dollar1(gestures)
    for shape, got in sorted(inside.items()):
        right = np.array([ok for ok, _ in got])
        score = np.array([sc for _, sc in got])
        print(f"   {shape:>17} as a letter: right {100 * right.mean():5.1f}%, kept at the "
              f"default threshold {100 * np.mean(right & (score >= DEFAULT_THRESHOLD)):5.1f}%, "
              f"median score {np.median(score):.3f}")
    every = np.concatenate([np.array(v) for v in outside.values()])
    print(f"   {'14 other shapes':>17}: kept at the default threshold "
          f"{100 * np.mean(every >= DEFAULT_THRESHOLD):5.1f}%, median score "
          f"{np.median(every):.3f}")
    for shape, sc in sorted(outside.items()):
        print(f"   {shape:>17}: kept {100 * np.mean(np.array(sc) >= DEFAULT_THRESHOLD):5.1f}%")



def epsilon_study(gestures, by_cell, rng) -> None:
    """Section 5: $P's start-point parameter, accuracy and time."""
    print("\n5. epsilon (start points): the paper's 0.5 against the default and 0")
    print(f"   {'epsilon':>7} {'starts':>6} {'user-dep. 5/class':>18} {'user-indep. 5/class':>20}"
          f" {'CPU per call':>13}")
    for eps in (0.5, EPSILON, 0.0):
        seed = int(rng.integers(1 << 31))
        dep, cpu = [], []
        sub = np.random.default_rng(seed)
        for by_shape in by_cell.values():
            for _ in range(4):
                templates, tests = [], []
                for shape in sorted(by_shape):
                    order = sub.permutation(len(by_shape[shape]))
                    templates += [by_shape[shape][i] for i in order[:5]]
                    tests += [by_shape[shape][i] for i in order[5:]]
                rec = Recognizer(templates, threshold=0.0, epsilon=eps)
                t0 = time.thread_time()
                dep += [rec.recognize(ink).label == ink.label for ink in tests]
                cpu.append((time.thread_time() - t0) / len(tests))
        ind = user_independent(gestures, np.random.default_rng(seed), 3, 5, epsilon=eps)
        print(f"   {eps:7.2f} {len(start_indices(N_POINTS, eps)):6d} "
              f"{100 * np.mean(dep):17.2f}% {100 * np.mean(ind):19.2f}% "
              f"{1e3 * statistics.median(cpu):10.3f} ms")


def timing(by_cell) -> None:
    """Section 4."""
    print("\n4. time per recognition, 16 classes x 5 templates (writer 2, medium speed)")
    cell = by_cell[min(by_cell)]
    templates = [inks[i] for inks in cell.values() for i in range(5)]
    queries = [inks[i] for inks in cell.values() for i in range(5, 10)]
    rec = Recognizer(templates)
    clouds = [rec.cloud(q) for q in queries]
    tmpl_clouds = [rec.cloud(t) for t in templates]

    def naive(c):
        return min(naive_cloud_distance(c, t) for t in tmpl_clouds)

    # Wall-clock time suffers when other processes share the two cores; the
    # thread's CPU time much less so. Both are printed, with the load.
    print(f"   load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"   {'':32} {'wall':>10} {'CPU':>10} {'ratio (CPU)':>12}")
    rows = {}
    for name, fn, items, repeat in (
        ("Recognizer.recognize", rec.recognize, queries, 7),
        ("  of which resample+normalise", rec.cloud, queries, 7),
        ("vectorised, every lane", rec.distances, queries, 3),
        ("plain-Python loops (naive)", naive, clouds[:3], 1),
    ):
        wall = time_per_call(fn, items, repeat)
        cpu = time_per_call(fn, items, repeat, clock=time.thread_time)
        rows[name] = cpu
        base = rows["Recognizer.recognize"]
        ratio = "" if name.startswith(("Rec", " ")) else f"{cpu / base:10.1f}x"
        print(f"   {name:32} {1e3 * wall:7.3f} ms {1e3 * cpu:7.3f} ms {ratio:>12}")
    print("   (target: < 1 ms per recognition)")
    same = all(
        rec.recognize(q).best_label == rec.template_labels[int(np.argmin(rec.distances(q)))]
        for q in queries[:20]
    )
    print(f"   pruned and exhaustive agree on the best label: {same}")


if __name__ == "__main__":
    main()
