"""Quality checks a gesture library runs on itself.

For every gesture: every vertex has a prototype; prototypes share the
skeleton's joints and one frame time; quaternions are unit and sign-aligned
(consecutive frames in one hemisphere, first frames in the first vertex's
hemisphere); and along each edge of the expression cube that changes one
known axis, with the others fixed:

- ``size`` -> the end-effector path extent grows,
- ``speed`` -> the duration shrinks,
- ``force`` -> the peak angular acceleration grows,

each by at least a ratio `MIN_RATIO`. Axes with other names are not
measured. `check_library` returns problems as sentences (empty when all is
well); the shipped library's test asserts it is empty.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from . import quat
from .library import Gesture, GestureLibrary
from .motion import Motion, Skeleton, Vertex, vertices

__all__ = [
    "MIN_RATIO",
    "UNIT_TOLERANCE",
    "PrototypeMeasures",
    "angular_acceleration_rad_s2",
    "check_gesture",
    "check_library",
    "format_measures",
    "measure_gesture",
    "path_extent_m",
    "peak_angular_acceleration_rad_s2",
]

#: Smallest accepted ratio between the two ends of a measured axis (5%), so
#: that an axis changes the gesture visibly, not by rounding.
MIN_RATIO = 1.05
#: Largest accepted departure of a stored quaternion's norm from 1.
UNIT_TOLERANCE = 1e-9


def path_extent_m(positions_m: NDArray[np.float64]) -> float:
    """Diagonal of the bounding box of a path.

    Parameters
    ----------
    positions_m : ndarray, shape (frames, 3)

    Returns
    -------
    float
        Metres.
    """
    p = np.asarray(positions_m, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"expected positions of shape (frames, 3), got {p.shape}")
    return float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))


def angular_acceleration_rad_s2(motion: Motion) -> NDArray[np.float64]:
    """Magnitude of each joint's local angular acceleration.

    Angular velocity between frames k and k+1 is the rotation vector of
    ``q_k^-1 q_{k+1}`` over the frame time (in the joint's own frame); the
    acceleration is its finite difference.

    Returns
    -------
    ndarray, shape (frames - 2, joints)
        rad/s^2; empty in the first axis for motions under 3 frames.
    """
    rot = motion.rotations
    omega = quat.rotvec_from_quat(quat.multiply(quat.conjugate(rot[:-1]), rot[1:]))
    omega /= motion.frame_time_s
    alpha = np.diff(omega, axis=0) / motion.frame_time_s
    return np.linalg.norm(alpha, axis=-1)


def peak_angular_acceleration_rad_s2(motion: Motion) -> float:
    """Largest local angular acceleration of any joint at any frame, rad/s^2."""
    acc = angular_acceleration_rad_s2(motion)
    return float(acc.max()) if acc.size else 0.0


@dataclass(frozen=True)
class PrototypeMeasures:
    """What the checks measure on one prototype."""

    vertex: Vertex
    n_frames: int
    duration_s: float
    path_extent_m: float
    peak_angular_acceleration_rad_s2: float


def _effectors(gesture: Gesture, skeleton: Skeleton) -> tuple[str, ...]:
    if gesture.end_effectors:
        return gesture.end_effectors
    hands = tuple(j for j in ("left_hand", "right_hand") if j in skeleton.joint_names)
    return hands or skeleton.joint_names


def measure_gesture(gesture: Gesture, skeleton: Skeleton) -> dict[Vertex, PrototypeMeasures]:
    """Duration, end-effector path extent and peak angular acceleration per vertex.

    The extent is the largest over the gesture's end effectors (both hands
    when it names none).
    """
    idx = [skeleton.index(j) for j in _effectors(gesture, skeleton)]
    out = {}
    for v in gesture.vertices:
        m = gesture[v]
        pos = skeleton.positions_m(m.rotations, m.root_translation_m)
        extent = max(path_extent_m(pos[:, j]) for j in idx)
        out[v] = PrototypeMeasures(
            vertex=v,
            n_frames=m.n_frames,
            duration_s=m.duration_s,
            path_extent_m=extent,
            peak_angular_acceleration_rad_s2=peak_angular_acceleration_rad_s2(m),
        )
    return out


_MEASURED = {
    "size": ("path_extent_m", +1, "end-effector path extent", "m"),
    "speed": ("duration_s", -1, "duration", "s"),
    "force": ("peak_angular_acceleration_rad_s2", +1, "peak angular acceleration", "rad/s^2"),
}


def _edges(n_axes: int, axis: int) -> list[tuple[Vertex, Vertex]]:
    return [(v, (*v[:axis], 1, *v[axis + 1 :])) for v in vertices(n_axes) if v[axis] == 0]


def check_gesture(
    gesture: Gesture, skeleton: Skeleton, *, min_ratio: float = MIN_RATIO
) -> list[str]:
    """Problems with one gesture, as sentences naming gesture and vertex; empty if none."""
    name = gesture.name
    problems: list[str] = []
    present = set(gesture.prototypes.prototypes)
    for v in vertices(len(gesture.axes)):
        if v not in present:
            problems.append(f"{name}: prototype for vertex {v} is missing")
    if problems:
        return problems
    ref = gesture[gesture.vertices[0]]
    for v in gesture.vertices:
        m = gesture[v]
        if m.joint_names != skeleton.joint_names:
            problems.append(
                f"{name} {v}: joints {list(m.joint_names)} are not the skeleton's "
                f"{list(skeleton.joint_names)}"
            )
            continue
        if not np.isclose(m.frame_time_s, ref.frame_time_s, rtol=1e-9, atol=0.0):
            problems.append(
                f"{name} {v}: frame_time_s {m.frame_time_s} differs from {ref.frame_time_s} "
                f"at vertex {gesture.vertices[0]}"
            )
        norms = np.linalg.norm(m.rotations, axis=-1)
        worst = float(np.max(np.abs(norms - 1.0)))
        if worst > UNIT_TOLERANCE:
            problems.append(f"{name} {v}: quaternion norms depart from 1 by up to {worst:.3g}")
        dots = np.sum(m.rotations[1:] * m.rotations[:-1], axis=-1)
        if np.any(dots < 0.0):
            f, j = np.argwhere(dots < 0.0)[0]
            problems.append(
                f"{name} {v}: quaternions not sign-aligned: joint "
                f"{m.joint_names[j]!r} flips hemisphere between frames {f} and {f + 1}"
            )
        first = np.sum(m.rotations[0] * ref.rotations[0], axis=-1)
        if np.any(first < 0.0):
            j = int(np.argmax(first < 0.0))
            problems.append(
                f"{name} {v}: first frame of joint {m.joint_names[j]!r} lies in the opposite "
                f"hemisphere to vertex {gesture.vertices[0]}'s"
            )
    if problems:
        return problems
    measures = measure_gesture(gesture, skeleton)
    for axis_i, axis in enumerate(gesture.axes):
        if axis not in _MEASURED:
            continue
        attr, sign, what, unit = _MEASURED[axis]
        for lo, hi in _edges(len(gesture.axes), axis_i):
            a = getattr(measures[lo], attr)
            b = getattr(measures[hi], attr)
            grows, shrinks = b >= a * min_ratio, a >= b * min_ratio
            if not (grows if sign > 0 else shrinks):
                direction = "increase" if sign > 0 else "decrease"
                problems.append(
                    f"{name}: {what} should {direction} along {axis} by a factor of at least "
                    f"{min_ratio}, but is {a:.4g} {unit} at {lo} and {b:.4g} {unit} at {hi}"
                )
    return problems


def check_library(library: GestureLibrary, *, min_ratio: float = MIN_RATIO) -> list[str]:
    """Problems across a library (every gesture, see `check_gesture`); empty if none."""
    problems: list[str] = []
    for g in library:
        problems.extend(check_gesture(g, library.skeleton, min_ratio=min_ratio))
    return problems


def format_measures(gesture: Gesture, skeleton: Skeleton) -> Sequence[str]:
    """One line per vertex of the measured figures, for reports and docs."""
    lines = []
    for v, m in measure_gesture(gesture, skeleton).items():
        lines.append(
            f"{gesture.name} {''.join(map(str, v)) or '-'}: {m.n_frames} frames, "
            f"{m.duration_s:.2f} s, extent {m.path_extent_m:.3f} m, "
            f"peak ang. acc. {m.peak_angular_acceleration_rad_s2:.1f} rad/s^2"
        )
    return lines
