"""Author the shipped gesture library (sample_data/gestures) from keyframes.

These prototypes are authored, not captured: each is a few keyframed poses
(joint angles in degrees, within ordinary human ranges) joined by
minimum-jerk transitions, in three phases: preparation (from the rest pose
with arms hanging), stroke, retraction (back to rest). The expression axes
act as follows, and `gesturelab.checks` verifies the measurable part:

- size: joint excursions grow, so end-effector paths are longer and wider;
- speed: every phase is shorter (the fast prototype has fewer frames);
- force: stroke transitions finish in a fraction of their time and then hold,
  so the same excursion happens with sharper accelerations and stops.

Run from the repository root: ``.venv/bin/python scripts/author_gestures.py``
(``--out FOLDER`` writes elsewhere). It is deterministic.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesturelab import quat
from gesturelab.checks import check_library
from gesturelab.library import Gesture, GestureLibrary, save_library
from gesturelab.motion import Motion, PrototypeSet, vertices
from gesturelab.skeleton import UPPER_BODY_JOINTS, upper_body_skeleton

FRAME_TIME_S = 0.02  # 50 Hz, the trackers' rate
OUT = Path(__file__).resolve().parents[1] / "sample_data" / "gestures"


# -- rotations in the skeleton's conventions (see gesturelab.skeleton) -------


# Accepted ranges in degrees, inside ordinary active ranges of motion
# (shoulder abduction and flexion to 180, humeral rotation about +-90, elbow
# flexion to 145, wrist flexion/extension about +-70, clavicle elevation to
# 40; trunk flexion at the hips to 90, neck and head together about 45 each
# way, lateral head tilt about 40).
RANGES_DEG = {
    "abduct": (0.0, 180.0),
    "flex": (-40.0, 180.0),
    "horizontal": (-30.0, 130.0),
    "twist": (-90.0, 90.0),
    "elbow": (0.0, 145.0),
    "wrist": (-70.0, 70.0),
    "clavicle": (-10.0, 40.0),
    "hips": (-20.0, 90.0),
    "spine": (-20.0, 45.0),
    "chest": (-20.0, 30.0),
    "neck": (-30.0, 40.0),
    "head": (-30.0, 40.0),
    "head_tilt": (-40.0, 40.0),
    "turn": (-60.0, 60.0),
}


def _in_range(part: str, **angles_deg: np.ndarray) -> None:
    for name, value in angles_deg.items():
        lo, hi = RANGES_DEG[name]
        v = np.asarray(value)
        if v.min() < lo or v.max() > hi:
            raise ValueError(
                f"{part} angle {name} reaches {v.min():.1f}..{v.max():.1f} deg, "
                f"outside [{lo}, {hi}]"
            )


def rot(*steps: tuple[str, np.ndarray]) -> np.ndarray:
    """Compose rotations about the parent's x/y/z axes, applied in order.

    Angles in degrees, scalars or arrays of shape (frames,); returns
    quaternions of shape (frames, 4).
    """
    q = None
    for axis, deg in steps:
        a = np.radians(np.atleast_1d(np.asarray(deg, dtype=np.float64)))
        v = np.zeros((a.size, 3))
        v[:, "xyz".index(axis)] = a
        r = quat.quat_from_rotvec(v)
        q = r if q is None else quat.multiply(r, q)
    return q


def mirror(q: np.ndarray) -> np.ndarray:
    """Left-side rotations reflected through the x = 0 plane (for the right side)."""
    return q * np.array([1.0, -1.0, -1.0, 1.0])


def arm(side: str, c: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """One arm's local rotations from anatomical angles in degrees.

    abduct: raise sideways from hanging (0 hanging, 90 horizontal);
    flex: raise forwards from hanging; horizontal: swing a raised arm forwards;
    twist: external (+) / internal (-) rotation of the upper arm about itself;
    elbow: flexion (0 straight); wrist: flexion of the hand towards the
    elbow's bend; clavicle: shoulder elevation.
    """
    _in_range(f"{side} arm", **c)
    upper = rot(
        ("x", -c["twist"]),
        ("z", -90.0 + c["abduct"]),
        ("x", -c["flex"]),
        ("y", -c["horizontal"]),
    )
    poses = {
        "clavicle": rot(("z", c["clavicle"])),
        "upper_arm": upper,
        "forearm": rot(("y", -c["elbow"])),
        "hand": rot(("y", -c["wrist"])),
    }
    if side == "right":
        poses = {k: mirror(q) for k, q in poses.items()}
    return {f"{side}_{k}": q for k, q in poses.items()}


def torso(c: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Forward flexion (degrees, + bends forward) per torso joint, lateral head
    tilt, and a turn about y shared by spine and chest."""
    _in_range("torso", **c)
    return {
        "hips": rot(("x", c["hips"])),
        "spine": rot(("x", c["spine"]), ("y", c["turn"] / 2)),
        "chest": rot(("x", c["chest"]), ("y", c["turn"] / 2)),
        "neck": rot(("x", c["neck"])),
        "head": rot(("x", c["head"]), ("z", c["head_tilt"])),
    }


# A keyframe is a value for every angle channel ("right.elbow", "torso.hips",
# ...). Transitions interpolate these angles, not quaternions, so each
# anatomical degree of freedom moves monotonically from key to key, the way
# a person lowers an arm (a quaternion slerp between two distant arm poses
# can swing the arm through the front instead).
ARM_REST = {
    "abduct": 12.0,
    "flex": 0.0,
    "horizontal": 0.0,
    "twist": 0.0,
    "elbow": 10.0,
    "wrist": 0.0,
    "clavicle": 0.0,
}
TORSO_REST = {
    "hips": 0.0,
    "spine": 0.0,
    "chest": 0.0,
    "neck": 0.0,
    "head": 0.0,
    "head_tilt": 0.0,
    "turn": 0.0,
}
Key = dict[str, float]


def key(*, left: dict | None = None, right: dict | None = None, torso: dict | None = None) -> Key:
    """A full keyframe: the rest pose (arms hanging, trunk upright) with changes."""
    out: Key = {}
    for part, rest, given in (
        ("left", ARM_REST, left),
        ("right", ARM_REST, right),
        ("torso", TORSO_REST, torso),
    ):
        extra = set(given or {}) - set(rest)
        if extra:
            raise ValueError(f"unknown {part} channels {sorted(extra)}")
        for name, value in rest.items():
            out[f"{part}.{name}"] = float((given or {}).get(name, value))
    return out


REST = key()


def rotations_from_channels(ch: dict[str, np.ndarray]) -> np.ndarray:
    """Local rotations, shape (frames, joints, 4), from angle channels (frames,)."""

    def part(name: str) -> dict[str, np.ndarray]:
        return {k.split(".", 1)[1]: v for k, v in ch.items() if k.startswith(name + ".")}

    n = len(next(iter(ch.values())))
    joints = {name: quat.identity((n,)) for name in UPPER_BODY_JOINTS}
    joints.update(torso(part("torso")))
    joints.update(arm("left", part("left")))
    joints.update(arm("right", part("right")))
    return np.stack([joints[name] for name in UPPER_BODY_JOINTS], axis=1)


# -- timing -------------------------------------------------------------------


@dataclass(frozen=True)
class Segment:
    """A transition to `target` over `duration_s`; `finish` is the fraction
    of the segment in which the transition completes (then it holds)."""

    target: Key
    duration_s: float
    finish: float = 1.0


def min_jerk(t: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile on [0, 1]: zero velocity and acceleration at both ends."""
    t = np.clip(t, 0.0, 1.0)
    return t**3 * (10.0 - 15.0 * t + 6.0 * t * t)


def render(segments: list[Segment], *, start: Key = REST) -> Motion:
    """Sample keyframe transitions at 50 Hz into a Motion.

    Segment durations are rounded to whole frames, so every keyframe, the
    last (the rest pose) included, falls exactly on a frame.
    """
    frames = [max(1, round(s.duration_s / FRAME_TIME_S)) for s in segments]
    n = sum(frames) + 1
    t = np.arange(n, dtype=np.float64)
    starts = np.concatenate([[0], np.cumsum(frames)]).astype(np.float64)
    channels = {name: np.empty(n) for name in start}
    prev = start
    for i, seg in enumerate(segments):
        last = i == len(segments) - 1
        sel = (t >= starts[i]) & ((t < starts[i + 1]) | last)
        frac = min_jerk((t[sel] - starts[i]) / (frames[i] * seg.finish))
        for name in channels:
            channels[name][sel] = prev[name] + (seg.target[name] - prev[name]) * frac
        prev = seg.target
    return Motion(UPPER_BODY_JOINTS, rotations_from_channels(channels), FRAME_TIME_S)


def lerp(a: float, b: float, u: float) -> float:
    return a + (b - a) * u


# Per-axis factors shared by all gestures.
SPEED_SCALE = {0: 1.0, 1: 0.55}  # the fast prototype takes 55% of the slow one's time
STROKE_FINISH = {0: 1.0, 1: 0.55}  # forceful strokes complete in 55% of their time
PREP_FINISH = {0: 1.0, 1: 0.8}
DEFAULT_FORCE = 0.5  # for gestures without a force axis


def finish(table: dict[int, float], force: float) -> float:
    return lerp(table[0], table[1], force)


# -- the gestures -------------------------------------------------------------


def wave(size: int, speed: int, force: int) -> Motion:
    """Right hand raised beside the head, forearm swinging in the frontal plane."""
    k = SPEED_SCALE[speed]
    abduct = lerp(60.0, 105.0, size)  # elbow below / above shoulder height
    swing = lerp(12.0, 25.0, size)  # elbow flexion either side of the mean
    tilt = -3.0 * size

    def at(delta: float) -> Key:
        return key(
            right={
                "abduct": abduct,
                "twist": 80.0,
                "horizontal": 15.0,
                "elbow": 80.0 + delta,
                "wrist": -0.4 * delta,
            },
            torso={"head_tilt": tilt},
        )

    # The swings are short already; snapping them in 55% of their time would
    # drive the elbow past 1300 deg/s in the fast large wave, so a forceful
    # wave finishes each swing in 70% (peak elbow speed about 1000 deg/s).
    stroke_finish = lerp(1.0, 0.7, force)
    segs = [Segment(at(0.0), 0.55 * k, finish(PREP_FINISH, force))]
    for _ in range(3):
        segs.append(Segment(at(-swing), 0.24 * k, stroke_finish))
        segs.append(Segment(at(+swing), 0.24 * k, stroke_finish))
    segs.append(Segment(at(0.0), 0.14 * k, stroke_finish))
    segs.append(Segment(REST, 0.65 * k))
    return render(segs)


def bow(size: int, speed: int) -> Motion:
    """Bend forward at the hips and spine, hold, rise; the head follows."""
    k = SPEED_SCALE[speed]
    depth = lerp(14.0, 42.0, size)  # total trunk flexion in degrees
    # The arms swing forward a little less than the trunk bends, so they
    # hang nearly plumb, hands just in front of the thighs.
    hang = {"abduct": 8.0, "flex": 0.7 * depth, "elbow": 15.0}
    down = key(
        torso={
            "hips": 0.6 * depth,
            "spine": 0.25 * depth,
            "chest": 0.15 * depth,
            "head": 0.3 * depth,
        },
        left=hang,
        right=hang,
    )
    f = DEFAULT_FORCE
    return render(
        [
            Segment(down, 0.9 * k, finish(STROKE_FINISH, f)),
            Segment(down, 0.4 * k),
            Segment(REST, 1.0 * k),
        ]
    )


def shrug(size: int, speed: int) -> Motion:
    """Shoulders up, forearms forward and out with palms up, head tilted; then relax."""
    k = SPEED_SCALE[speed]
    arms = {
        "clavicle": lerp(10.0, 24.0, size),  # shoulder elevation
        "abduct": 6.0,
        "twist": lerp(15.0, 50.0, size),  # external rotation: forearms turn out
        "elbow": lerp(50.0, 80.0, size),  # forearms forward, near horizontal at 80
        "wrist": -10.0,
    }
    up = key(left=arms, right=arms, torso={"head_tilt": lerp(4.0, 12.0, size), "neck": -3.0})
    f = DEFAULT_FORCE
    return render(
        [
            Segment(up, 0.5 * k, finish(STROKE_FINISH, f)),
            Segment(up, 0.35 * k),
            Segment(REST, 0.7 * k),
        ]
    )


def point(size: int, speed: int, force: int) -> Motion:
    """Right arm raised forwards to point ahead, a short thrust, hold, return."""
    k = SPEED_SCALE[speed]
    flex = lerp(35.0, 88.0, size)  # shoulder flexion: hand at waist / shoulder height
    elbow = lerp(50.0, 5.0, size)
    aim = key(
        right={"flex": flex, "abduct": 10.0, "elbow": elbow, "wrist": -5.0},
        torso={"chest": lerp(0.0, 6.0, size), "turn": -lerp(3.0, 10.0, size)},
    )
    # Preparation: the hand draws up and back, elbow bent, before the thrust.
    ready = key(right={"flex": 0.6 * flex, "abduct": 12.0, "elbow": elbow + 35.0, "wrist": 5.0})
    return render(
        [
            Segment(ready, 0.45 * k, finish(PREP_FINISH, force)),
            Segment(aim, 0.3 * k, finish(STROKE_FINISH, force)),
            Segment(aim, 0.45 * k),
            Segment(REST, 0.7 * k),
        ]
    )


def nod(size: int, speed: int, force: int) -> Motion:
    """Two downward head nods from the neck, back to upright."""
    k = SPEED_SCALE[speed]
    depth = lerp(9.0, 24.0, size)
    down = key(torso={"neck": 0.45 * depth, "head": 0.55 * depth})
    up = key(torso={"neck": -0.1 * depth, "head": -0.1 * depth})
    sf = finish(STROKE_FINISH, force)
    return render(
        [
            Segment(down, 0.28 * k, sf),
            Segment(up, 0.26 * k, sf),
            Segment(down, 0.26 * k, sf),
            Segment(REST, 0.4 * k),
        ]
    )


@dataclass(frozen=True)
class Spec:
    name: str
    letter: str
    axes: tuple[str, ...]
    build: Callable[..., Motion]
    end_effectors: tuple[str, ...]
    description: str


AXIS_TEXT = {
    "size": "0: small excursions; 1: large (longer, wider end-effector path)",
    "speed": "0: slow; 1: fast (about 55% of the slow duration)",
    "force": "0: smooth, even transitions; 1: strokes snap into place and hold "
    "(sharper accelerations)",
}

SPECS = (
    Spec(
        "wave",
        "w",
        ("size", "speed", "force"),
        wave,
        ("right_hand", "right_hand_end"),
        "Right hand raised beside the head; the forearm swings side to side three times.",
    ),
    Spec(
        "bow",
        "b",
        ("size", "speed"),
        bow,
        ("head_end",),
        "A bow from the hips: the trunk bends forward, holds, and straightens.",
    ),
    Spec(
        "shrug",
        "s",
        ("size", "speed"),
        shrug,
        ("left_hand", "right_hand"),
        "Shoulders rise, forearms turn out with open hands, head tilts; then all relax.",
    ),
    Spec(
        "point",
        "p",
        ("size", "speed", "force"),
        point,
        ("right_hand", "right_hand_end"),
        "The right arm rises and thrusts forward to point ahead, holds, and returns.",
    ),
    Spec(
        "nod",
        "n",
        ("size", "speed", "force"),
        nod,
        ("head_end",),
        "Two nods of the head from the neck, ending upright.",
    ),
)


def build_library() -> GestureLibrary:
    gestures = []
    for spec in SPECS:
        protos = {v: spec.build(*v) for v in vertices(len(spec.axes))}
        gestures.append(
            Gesture(
                name=spec.name,
                letter=spec.letter,
                prototypes=PrototypeSet(spec.axes, protos, name=spec.name),
                description=spec.description + " Authored by scripts/author_gestures.py.",
                end_effectors=spec.end_effectors,
                axis_descriptions={a: AXIS_TEXT[a] for a in spec.axes},
            )
        )
    return GestureLibrary(upper_body_skeleton(), {g.name: g for g in gestures})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT, help="library folder to write")
    args = parser.parse_args()
    lib = build_library()
    problems = check_library(lib)
    if problems:
        raise SystemExit(
            "refusing to write a library that fails its checks:\n"
            + "\n".join(f"  {p}" for p in problems)
        )
    save_library(args.out, lib)
    for g in lib:
        durs = ", ".join(f"{''.join(map(str, v))}:{g[v].duration_s:.2f}s" for v in g.vertices)
        print(f"{g.name} ({g.letter}) axes {g.axes}: {durs}")
    print(f"wrote {len(lib)} gestures to {args.out}")


if __name__ == "__main__":
    main()
