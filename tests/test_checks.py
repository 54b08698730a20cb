"""The self-checks: measures against hand-computed values, the shipped library
passes, and each kind of bad prototype is caught with a message saying so."""

from __future__ import annotations

import numpy as np
import pytest

from gesturelab import PrototypeSet, quat
from gesturelab.checks import (
    angular_acceleration_rad_s2,
    check_gesture,
    check_library,
    measure_gesture,
    path_extent_m,
    peak_angular_acceleration_rad_s2,
)
from gesturelab.data import load_library
from gesturelab.library import Gesture
from gesturelab.motion import Motion, Skeleton


@pytest.fixture(scope="module")
def lib():
    return load_library()


def test_the_shipped_library_passes_every_check(lib):
    assert check_library(lib) == []


def test_shipped_axes_change_what_they_claim_on_every_edge(lib):
    # Stated again with the numbers, so a failure shows them.
    for g in lib:
        m = measure_gesture(g, lib.skeleton)
        for i, axis in enumerate(g.axes):
            for v in g.vertices:
                if v[i]:
                    continue
                hi = (*v[:i], 1, *v[i + 1 :])
                if axis == "size":
                    assert m[hi].path_extent_m > 1.05 * m[v].path_extent_m, (g.name, v)
                if axis == "speed":
                    assert m[hi].duration_s < m[v].duration_s / 1.05, (g.name, v)
                    assert m[hi].n_frames < m[v].n_frames
                if axis == "force":
                    a, b = (
                        m[v].peak_angular_acceleration_rad_s2,
                        m[hi].peak_angular_acceleration_rad_s2,
                    )
                    assert b > 1.05 * a, (g.name, v)


def test_shipped_prototypes_start_and_end_at_rest_with_arms_down(lib):
    sk = lib.skeleton
    for g in lib:
        for v in g.vertices:
            m = g[v]
            for f in (0, -1):
                assert (
                    quat.angle_between(m.rotations[f], g[g.vertices[0]].rotations[0]).max() < 1e-6
                )
            pos = sk.positions_m(m.rotations[0])
            assert pos[sk.index("left_hand"), 1] < pos[sk.index("left_upper_arm"), 1] - 0.4


def test_path_extent_is_the_bounding_box_diagonal():
    path = np.array([[0.0, 0, 0], [3, 0, 0], [3, 4, 0], [1, 1, 0]])
    assert path_extent_m(path) == pytest.approx(5.0)
    with pytest.raises(
        ValueError, match=r"expected positions of shape \(frames, 3\), got \(4, 2\)"
    ):
        path_extent_m(path[:, :2])


def test_angular_acceleration_of_uniformly_accelerated_rotation():
    # theta(t) = alpha t^2 / 2 about z: second differences are exact for a
    # quadratic, so every frame measures alpha.
    alpha, dt = 3.0, 0.02
    t = np.arange(20) * dt
    theta = 0.5 * alpha * t**2
    rot = quat.quat_from_rotvec(np.stack([0 * t, 0 * t, theta], axis=-1))
    m = Motion(("a",), rot[:, None], dt)
    np.testing.assert_allclose(angular_acceleration_rad_s2(m)[:, 0], alpha, rtol=1e-9)
    assert peak_angular_acceleration_rad_s2(m) == pytest.approx(alpha)
    still = Motion(("a",), quat.identity((2, 1)), dt)
    assert peak_angular_acceleration_rad_s2(still) == 0.0


def _swap(g: Gesture, a, b) -> Gesture:
    protos = dict(g.prototypes.prototypes)
    protos[a], protos[b] = protos[b], protos[a]
    return Gesture(g.name, g.letter, PrototypeSet(g.axes, protos), end_effectors=g.end_effectors)


def test_a_small_prototype_at_the_large_vertex_is_caught(lib):
    # Swapping along size keeps each speed edge's pair of durations, so only
    # the size edge can fail.
    problems = check_gesture(_swap(lib["bow"], (0, 1), (1, 1)), lib.skeleton)
    assert len(problems) == 1
    assert problems[0].startswith("bow: end-effector path extent should increase along size")
    assert "m at (0, 1) and" in problems[0] and "m at (1, 1)" in problems[0]


def test_a_slow_prototype_at_the_fast_vertex_is_caught(lib):
    problems = check_gesture(_swap(lib["shrug"], (1, 0), (1, 1)), lib.skeleton)
    assert len(problems) == 1
    assert problems[0].startswith("shrug: duration should decrease along speed")
    fast, slow = lib["shrug"][(1, 1)].duration_s, lib["shrug"][(1, 0)].duration_s
    assert f"{fast:.4g} s at (1, 0) and {slow:.4g} s at (1, 1)" in problems[0]


def test_a_gentle_prototype_at_the_forceful_vertex_is_caught(lib):
    problems = check_gesture(_swap(lib["nod"], (0, 1, 0), (0, 1, 1)), lib.skeleton)
    assert len(problems) == 1
    assert "peak angular acceleration should increase along force" in problems[0]


def _unvalidated(like: Gesture, protos: dict) -> Gesture:
    """A gesture built around the value objects' validation, as a buggy
    writer or a hand-edited object might produce, so the checks meet the
    problem themselves."""
    pset = object.__new__(PrototypeSet)
    for k, val in [("axes", like.axes), ("prototypes", protos), ("name", like.name)]:
        object.__setattr__(pset, k, val)
    g = object.__new__(Gesture)
    for k, val in [
        ("name", like.name),
        ("letter", like.letter),
        ("prototypes", pset),
        ("end_effectors", like.end_effectors),
    ]:
        object.__setattr__(g, k, val)
    return g


def test_wrong_joints_non_unit_and_flipped_quaternions_are_caught(lib):
    wave = lib["wave"]
    m = wave[(1, 1, 1)]
    scaled = Motion._from_trusted(m.joint_names, m.rotations * 1.001, m.frame_time_s)
    rot = np.array(m.rotations)
    rot[5:, 7] *= -1
    flipped = Motion._from_trusted(m.joint_names, rot, m.frame_time_s)
    slower = Motion._from_trusted(m.joint_names, m.rotations, 0.04)
    for motion, expected in [
        (slower, "wave (1, 1, 1): frame_time_s 0.04 differs from 0.02 at vertex (0, 0, 0)"),
        (scaled, "wave (1, 1, 1): quaternion norms depart from 1 by up to 0.001"),
        (
            flipped,
            "wave (1, 1, 1): quaternions not sign-aligned: joint 'left_upper_arm' flips "
            "hemisphere between frames 4 and 5",
        ),
    ]:
        protos = dict(wave.prototypes.prototypes)
        protos[(1, 1, 1)] = motion
        assert expected in check_gesture(_unvalidated(wave, protos), lib.skeleton)


def test_a_missing_vertex_and_a_foreign_skeleton_are_caught(lib):
    wave = lib["wave"]
    protos = dict(wave.prototypes.prototypes)
    del protos[(0, 1, 0)]
    g = _unvalidated(wave, protos)
    assert check_gesture(g, lib.skeleton) == ["wave: prototype for vertex (0, 1, 0) is missing"]
    other = Skeleton(("root",), (-1,), [[0, 0, 0]])
    assert all("are not the skeleton's" in p for p in check_gesture(wave, other))
