"""Author the default letter templates in ``sample_data/templates/letters.json``.

There is no recorded letter data in this repository, so the default templates
are written here: each letter is drawn from a few hand-designed styles (its
strokes as arcs and lines in an x-height unit, y down), then each style is
written several times with a seeded random slant, aspect, size, position and
hand tremor, timed like a pen: every sub-movement follows a minimum-jerk
speed profile (Flash and Hogan) at a plausible handwriting speed, sampled at
60 Hz like browser pointer events, with pen-up pauses between strokes and a
pressure that rises and falls along each stroke.

Usage::

    python scripts/author_templates.py            # writes the default file
    python scripts/author_templates.py --seed 7 --per-style 3 --out other.json

The same seed always gives the same file.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gesturelab.ink import Ink, Stroke
from gesturelab.recognition import DEFAULT_TEMPLATES_PATH, save_templates

#: Pointer-event sampling interval of a typical browser (60 Hz).
SAMPLE_MS = 1000.0 / 60.0

#: Height of the x-height band on the pad, in pixels, before random scaling.
X_HEIGHT_PX = 60.0

#: Pad size the letters are placed on.
PAD_SIZE_PX = (480.0, 360.0)

# A sub-movement is an (m, 2) polyline; a stroke is a list of sub-movements
# written without lifting the pen; a style is a list of strokes.
Path2 = np.ndarray
Style = list[list[Path2]]


def line(x0: float, y0: float, x1: float, y1: float, n: int = 24) -> Path2:
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) * np.array([x0, y0]) + t * np.array([x1, y1])


def arc(cx: float, cy: float, rx: float, ry: float, deg0: float, deg1: float, n: int = 48) -> Path2:
    """Ellipse arc from angle deg0 to deg1 (y down: 90 degrees points down)."""
    a = np.radians(np.linspace(deg0, deg1, n))
    return np.column_stack([cx + rx * np.cos(a), cy + ry * np.sin(a)])


def spline(points: list[tuple[float, float]], n: int = 64) -> Path2:
    """A Catmull-Rom curve through `points` (end points repeated)."""
    p = np.array(points, dtype=float)
    p = np.vstack([p[:1], p, p[-1:]])
    out = []
    per = max(4, n // (len(p) - 3))
    for i in range(1, len(p) - 2):
        p0, p1, p2, p3 = p[i - 1], p[i], p[i + 1], p[i + 2]
        t = np.linspace(0.0, 1.0, per, endpoint=False)[:, None]
        out.append(
            0.5
            * (
                2 * p1
                + (-p0 + p2) * t
                + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t**2
                + (-p0 + 3 * p1 - 3 * p2 + p3) * t**3
            )
        )
    out.append(p[-2:-1])
    return np.vstack(out)


def dot(x: float, y: float) -> Path2:
    return line(x, y, x + 0.03, y + 0.03, n=3)


# Coordinates: x-height band from y = 0 (top) to y = 1 (baseline), ascenders
# up to y = -1, descenders down to y = 2.
STYLES: dict[str, dict[str, Callable[[], Style]]] = {
    "b": {
        "one stroke": lambda: [[line(0.1, -1.0, 0.1, 1.0), line(0.1, 1.0, 0.1, 0.45, 12),
                                arc(0.45, 0.55, 0.35, 0.45, -150, 150)]],
        "stem then bowl": lambda: [[line(0.1, -1.0, 0.1, 1.0)],
                                   [arc(0.45, 0.55, 0.35, 0.45, -160, 170)]],
    },
    "c": {
        "round": lambda: [[arc(0.5, 0.5, 0.45, 0.5, -40, -320)]],
        "flat": lambda: [[arc(0.5, 0.5, 0.4, 0.5, -60, -300)]],
    },
    "h": {
        "one stroke": lambda: [[line(0.1, -1.0, 0.1, 1.0), line(0.1, 1.0, 0.1, 0.4, 12),
                                spline([(0.1, 0.4), (0.35, 0.05), (0.65, 0.0), (0.85, 0.25),
                                        (0.88, 0.6), (0.88, 1.0)])]],
        "stem then arch": lambda: [[line(0.1, -1.0, 0.1, 1.0)],
                                   [spline([(0.1, 0.45), (0.4, 0.05), (0.7, 0.02), (0.88, 0.35),
                                            (0.88, 1.0)])]],
    },
    "i": {
        "stem and dot": lambda: [[line(0.5, 0.0, 0.5, 1.0)], [dot(0.5, -0.45)]],
        "hooked": lambda: [[spline([(0.35, 0.1), (0.5, 0.0), (0.5, 0.7), (0.55, 1.0),
                                    (0.75, 0.9)])], [dot(0.5, -0.45)]],
    },
    "l": {
        "straight": lambda: [[line(0.5, -1.0, 0.5, 1.0)]],
        "looped": lambda: [[spline([(0.15, 0.75), (0.55, -0.2), (0.6, -0.85), (0.45, -1.0),
                                    (0.32, -0.7), (0.35, 0.3), (0.45, 0.95), (0.7, 0.85)])]],
        "footed": lambda: [[spline([(0.45, -1.0), (0.45, 0.6), (0.52, 0.95), (0.75, 0.9)])]],
    },
    "n": {
        "one stroke": lambda: [[line(0.1, 0.0, 0.1, 1.0), line(0.1, 1.0, 0.1, 0.35, 12),
                                spline([(0.1, 0.35), (0.35, 0.02), (0.65, 0.0), (0.88, 0.3),
                                        (0.88, 1.0)])]],
        "entry stroke": lambda: [[line(0.0, 0.15, 0.12, 0.0, 8), line(0.12, 0.0, 0.12, 1.0),
                                  line(0.12, 1.0, 0.12, 0.4, 12),
                                  spline([(0.12, 0.4), (0.4, 0.03), (0.7, 0.02), (0.9, 0.35),
                                          (0.9, 1.0)])]],
        "stem then arch": lambda: [[line(0.1, 0.0, 0.1, 1.0)],
                                   [spline([(0.1, 0.4), (0.4, 0.0), (0.72, 0.02), (0.9, 0.35),
                                            (0.9, 1.0)])]],
    },
    "o": {
        "from the top": lambda: [[arc(0.5, 0.5, 0.45, 0.5, -90, -450)]],
        "closing loop": lambda: [[arc(0.5, 0.5, 0.42, 0.5, -70, -470)]],
    },
    "p": {
        "one stroke": lambda: [[line(0.1, 0.0, 0.1, 2.0), line(0.1, 2.0, 0.1, 0.1, 20),
                                arc(0.45, 0.5, 0.35, 0.45, -150, 150)]],
        "stem then bowl": lambda: [[line(0.1, 0.0, 0.1, 2.0)],
                                   [arc(0.45, 0.5, 0.35, 0.45, -170, 165)]],
    },
    "s": {
        "classic": lambda: [[spline([(0.85, 0.15), (0.5, 0.0), (0.15, 0.2), (0.3, 0.45),
                                     (0.7, 0.55), (0.85, 0.8), (0.5, 1.0), (0.1, 0.85)])]],
        "narrow": lambda: [[spline([(0.75, 0.1), (0.45, 0.0), (0.25, 0.22), (0.5, 0.5),
                                    (0.75, 0.75), (0.55, 1.0), (0.2, 0.9)])]],
    },
    "t": {
        "stem then bar": lambda: [[spline([(0.45, -0.7), (0.45, 0.8), (0.55, 1.0),
                                           (0.75, 0.9)])], [line(0.15, 0.0, 0.8, 0.0)]],
        "bar then stem": lambda: [[line(0.15, 0.0, 0.8, 0.0)], [line(0.48, -0.7, 0.48, 1.0)]],
    },
    "w": {
        "pointed": lambda: [[line(0.0, 0.0, 0.25, 1.0), line(0.25, 1.0, 0.5, 0.25),
                             line(0.5, 0.25, 0.75, 1.0), line(0.75, 1.0, 1.0, 0.0)]],
        "rounded": lambda: [[spline([(0.0, 0.0), (0.08, 0.75), (0.25, 1.0), (0.45, 0.7),
                                     (0.5, 0.3), (0.55, 0.7), (0.75, 1.0), (0.92, 0.75),
                                     (1.0, 0.0)])]],
    },
    "x": {
        "two diagonals": lambda: [[line(0.0, 0.0, 1.0, 1.0)], [line(1.0, 0.0, 0.0, 1.0)]],
        "other order": lambda: [[line(0.95, 0.0, 0.05, 1.0)], [line(0.05, 0.0, 0.95, 1.0)]],
    },
    "y": {
        "two strokes": lambda: [[line(0.0, 0.0, 0.5, 1.0)], [line(1.0, 0.0, 0.25, 2.0)]],
        "cursive": lambda: [[spline([(0.05, 0.0), (0.1, 0.75), (0.45, 1.0), (0.85, 0.7),
                                     (0.88, 0.0)]), line(0.88, 0.0, 0.88, 1.5, 24),
                             spline([(0.88, 1.5), (0.7, 1.95), (0.35, 1.95), (0.2, 1.7)])]],
    },
}


def _min_jerk(tau: np.ndarray) -> np.ndarray:
    """Fraction of a movement done at normalised time tau (minimum jerk)."""
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def _resample_arc(path: Path2, fraction: np.ndarray) -> Path2:
    seg = np.hypot(*np.diff(path, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    at = fraction * arc[-1]
    return np.column_stack([np.interp(at, arc, path[:, 0]), np.interp(at, arc, path[:, 1])])


def write_style(style: Style, rng: np.random.Generator) -> list[Stroke]:
    """One written instance of a style: placed, distorted, timed strokes."""
    slant = rng.normal(0.18, 0.08)  # forward lean, as x += slant * (1 - y)
    aspect = rng.uniform(0.8, 1.2)
    size_px = X_HEIGHT_PX * rng.uniform(0.7, 1.4)
    speed_px_s = rng.uniform(180.0, 420.0)
    origin = np.array(
        [rng.uniform(0.25, 0.6) * PAD_SIZE_PX[0], rng.uniform(0.35, 0.55) * PAD_SIZE_PX[1]]
    )
    wobble = rng.normal(0.0, 0.02, size=(3, 2))

    def place(p: Path2) -> Path2:
        x = (p[:, 0] + slant * (1.0 - p[:, 1])) * aspect
        y = p[:, 1].copy()
        # A slow, smooth deviation (a hand is not a plotter).
        phase = np.linspace(0.0, math.pi, len(p))[:, None]
        drift = wobble[0] * np.sin(phase) + wobble[1] * np.sin(2 * phase)
        return origin + size_px * (np.column_stack([x, y]) + drift)

    strokes = []
    t_ms = rng.uniform(500.0, 2000.0)
    for stroke in style:
        xs, ts = [], []
        for k, sub in enumerate(stroke):
            path = place(sub)
            length = float(np.hypot(*np.diff(path, axis=0).T).sum())
            duration_ms = max(60.0, 1000.0 * length / speed_px_s)
            n = max(2, round(duration_ms / SAMPLE_MS) + 1)
            tau = np.linspace(0.0, 1.0, n)
            pts = _resample_arc(path, _min_jerk(tau))
            times = t_ms + tau * duration_ms
            if k:  # the first sample repeats the previous sub-movement's end
                pts, times = pts[1:], times[1:]
            xs.append(pts)
            ts.append(times)
            t_ms = float(times[-1])
        xy = np.vstack(xs)
        xy = xy + rng.normal(0.0, 0.35, size=xy.shape)  # digitiser jitter, px
        t = np.concatenate(ts)
        u = np.linspace(0.0, 1.0, len(t))
        pressure = np.clip(rng.uniform(0.35, 0.6) + 0.25 * np.sin(math.pi * u) ** 0.5
                           - 0.2 * (1 - u) ** 8, 0.0, 1.0)
        strokes.append(
            Stroke(xy_px=xy, t_ms=np.round(t, 1), pressure=np.round(pressure, 3),
                   pointer_type="pen")
        )
        t_ms += rng.uniform(120.0, 320.0)  # pen up
    return strokes


def author(*, seed: int, per_style: int) -> tuple[list[Ink], list[dict[str, str]]]:
    """Every letter, every style, `per_style` instances each."""
    rng = np.random.default_rng(seed)
    inks, tags = [], []
    for letter in sorted(STYLES):
        for style_name, make in STYLES[letter].items():
            for k in range(per_style):
                strokes = write_style(make(), rng)
                inks.append(Ink(tuple(strokes), label=letter, pad_size_px=PAD_SIZE_PX))
                tags.append({"style": style_name, "instance": str(k + 1), "source": "authored"})
    return inks, tags


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--per-style", type=int, default=3)
    parser.add_argument("--out", type=Path, default=DEFAULT_TEMPLATES_PATH)
    args = parser.parse_args(argv)
    inks, tags = author(seed=args.seed, per_style=args.per_style)
    meta = {
        "source": "authored by scripts/author_templates.py (synthetic, not recorded)",
        "seed": args.seed,
        "per_style": args.per_style,
        "letters": sorted(STYLES),
        "sample_ms": SAMPLE_MS,
    }
    path = save_templates(args.out, inks, tags=tags, meta=meta)
    print(f"wrote {len(inks)} templates of {len(STYLES)} letters to {path}")
    return path


if __name__ == "__main__":
    main()
