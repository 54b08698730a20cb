"""The avatar's upper-body skeleton and its JSON file.

Conventions, shared by every gesture shipped here:

- metres, **y up**, the figure **faces +z**, so its left hand is on **+x**
  (right-handed axes; the same as Mixamo and most BVH files);
- the rest pose (all local rotations identity) is a **T-pose**: arms straight
  out along +x (left) and -x (right), spine and head straight up;
- a joint's local frame at rest is parallel to the world frame, so a local
  rotation is read in world axes at rest: about x pitches forward/back,
  about y turns, about z tilts in the frontal plane;
- a joint is named after the bone that starts at it (``left_upper_arm`` sits
  at the shoulder, ``left_forearm`` at the elbow, ``left_hand`` at the
  wrist); ``*_end`` joints are bone tips (head top, middle fingertip) kept
  so the avatar and the checks can read end-effector paths.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ._files import FileFormatError, read_json, write_json_atomic
from .motion import Skeleton

__all__ = [
    "SKELETON_FORMAT",
    "SKELETON_VERSION",
    "UPPER_BODY_JOINTS",
    "read_skeleton",
    "skeleton_from_dict",
    "skeleton_to_dict",
    "upper_body_skeleton",
    "write_skeleton",
]

SKELETON_FORMAT = "gesturelab.skeleton"
SKELETON_VERSION = 1

# (name, parent, rest offset from the parent in metres). Proportions of an
# adult of about 1.75 m: hip joint 0.95 m high, shoulders 0.36 m apart,
# upper arm 0.29 m, forearm 0.26 m, hand 0.18 m to the middle fingertip.
_UPPER_BODY: tuple[tuple[str, str | None, tuple[float, float, float]], ...] = (
    ("hips", None, (0.0, 0.95, 0.0)),
    ("spine", "hips", (0.0, 0.10, -0.01)),
    ("chest", "spine", (0.0, 0.20, -0.01)),
    ("neck", "chest", (0.0, 0.22, 0.0)),
    ("head", "neck", (0.0, 0.10, 0.01)),
    ("head_end", "head", (0.0, 0.20, 0.02)),
    ("left_clavicle", "chest", (0.02, 0.17, 0.0)),
    ("left_upper_arm", "left_clavicle", (0.16, 0.0, 0.0)),
    ("left_forearm", "left_upper_arm", (0.29, 0.0, 0.0)),
    ("left_hand", "left_forearm", (0.26, 0.0, 0.0)),
    ("left_hand_end", "left_hand", (0.18, 0.0, 0.0)),
    ("right_clavicle", "chest", (-0.02, 0.17, 0.0)),
    ("right_upper_arm", "right_clavicle", (-0.16, 0.0, 0.0)),
    ("right_forearm", "right_upper_arm", (-0.29, 0.0, 0.0)),
    ("right_hand", "right_forearm", (-0.26, 0.0, 0.0)),
    ("right_hand_end", "right_hand", (-0.18, 0.0, 0.0)),
)

#: Joint names of `upper_body_skeleton`, in index order.
UPPER_BODY_JOINTS: tuple[str, ...] = tuple(name for name, _, _ in _UPPER_BODY)


def upper_body_skeleton() -> Skeleton:
    """The 16-joint upper-body skeleton every shipped gesture uses.

    Returns
    -------
    Skeleton
        Root ``hips``; see the module docstring for axes and rest pose.
    """
    index = {name: i for i, name in enumerate(UPPER_BODY_JOINTS)}
    parents = [-1 if parent is None else index[parent] for _, parent, _ in _UPPER_BODY]
    offsets = np.array([offset for _, _, offset in _UPPER_BODY])
    return Skeleton(UPPER_BODY_JOINTS, parents, offsets)


def skeleton_to_dict(skeleton: Skeleton) -> dict:
    """The JSON object of a skeleton file (format ``gesturelab.skeleton`` v1)."""
    return {
        "format": SKELETON_FORMAT,
        "version": SKELETON_VERSION,
        "units": "m",
        "up_axis": "+y",
        "facing": "+z",
        "rest_pose": "T-pose, local frames parallel to the world at rest",
        "joints": [
            {
                "name": name,
                "parent": None if parent < 0 else skeleton.joint_names[parent],
                "offset_m": [float(c) for c in offset],
            }
            for name, parent, offset in zip(
                skeleton.joint_names, skeleton.parents, skeleton.offsets_m, strict=True
            )
        ],
    }


def skeleton_from_dict(obj: dict, *, path: str | os.PathLike = "<skeleton>") -> Skeleton:
    """Build a skeleton from its JSON object, raising `FileFormatError` naming `path`."""
    joints = obj.get("joints")
    if not isinstance(joints, list) or not joints:
        raise FileFormatError(path, f"expected a non-empty list 'joints', got {joints!r:.80}")
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    for i, joint in enumerate(joints):
        if not isinstance(joint, dict):
            raise FileFormatError(path, f"joint {i} is not an object: {joint!r:.80}")
        name, parent, offset = (
            joint.get("name"),
            joint.get("parent", "missing"),
            joint.get("offset_m"),
        )
        if not isinstance(name, str) or not name:
            raise FileFormatError(path, f"joint {i} has no name (got {name!r})")
        if parent is None:
            parents.append(-1)
        elif isinstance(parent, str) and parent in names:
            parents.append(names.index(parent))
        else:
            raise FileFormatError(
                path,
                f"joint {name!r} has parent {parent!r}; expected null for the root or the "
                "name of an earlier joint",
            )
        if not (
            isinstance(offset, list)
            and len(offset) == 3
            and all(isinstance(c, int | float) and not isinstance(c, bool) for c in offset)
        ):
            raise FileFormatError(
                path, f"joint {name!r} needs 'offset_m' [x, y, z], got {offset!r}"
            )
        names.append(name)
        offsets.append([float(c) for c in offset])
    try:
        return Skeleton(tuple(names), tuple(parents), np.array(offsets))
    except ValueError as exc:
        raise FileFormatError(path, str(exc)) from None


def write_skeleton(path: str | os.PathLike, skeleton: Skeleton) -> Path:
    """Write a skeleton file atomically; returns its path."""
    if not isinstance(skeleton, Skeleton):
        raise TypeError(f"expected a Skeleton, got {type(skeleton).__name__}")
    return write_json_atomic(path, skeleton_to_dict(skeleton))


def read_skeleton(path: str | os.PathLike) -> Skeleton:
    """Read and validate a skeleton file.

    Raises
    ------
    FileNotFoundError
        If the file is absent.
    FileFormatError
        If it is not a version-1 ``gesturelab.skeleton`` JSON file with a
        valid hierarchy; the message names the file and the problem.
    """
    obj = read_json(path, kind=SKELETON_FORMAT, version=SKELETON_VERSION)
    return skeleton_from_dict(obj, path=path)
