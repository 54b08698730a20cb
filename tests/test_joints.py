"""Sensor-to-segment calibration and the conversion to joint rotations."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from gesturelab import quat
from gesturelab.joints import SensorCalibration, mean_rotation
from gesturelab.motion import Motion
from gesturelab.skeleton import upper_body_skeleton

SK = upper_body_skeleton()


def rand_rot(rng, shape, scale=1.0):
    return quat.quat_from_rotvec(rng.normal(0.0, scale, (*shape, 3)))


def readings(local, joints, mounting, transmitter):
    """What the sensors read: T^-1 * G_segment * M."""
    glob = SK.global_rotations(local)[..., [SK.index(j) for j in joints], :]
    return quat.multiply(quat.conjugate(transmitter), quat.multiply(glob, mounting))


def test_mean_rotation_agrees_with_scipy_on_a_tight_cluster():
    rng = np.random.default_rng(0)
    centre = rand_rot(rng, ())
    q = quat.multiply(centre, rand_rot(rng, (40,), 0.05))
    q[::3] *= -1  # signs must not matter
    m = mean_rotation(q)
    ref = Rotation.from_quat(q).mean().as_quat()
    assert quat.angle_between(m, ref) < 1e-4
    assert quat.angle_between(m, centre) < 0.03


@given(st.integers(0, 2**32 - 1))
@settings(max_examples=20)
def test_mean_rotation_commutes_with_a_common_rotation(seed):
    rng = np.random.default_rng(seed)
    q = rand_rot(rng, (10, 2), 0.4)
    a = rand_rot(rng, ())
    left = mean_rotation(quat.multiply(a, q))
    assert np.max(quat.angle_between(left, quat.multiply(a, mean_rotation(q)))) < 1e-7


def test_mean_rotation_refuses_the_quaternion_axis():
    with pytest.raises(ValueError, match="leading axis"):
        mean_rotation(quat.identity((3,)), axis=-1)


@pytest.mark.parametrize("pose", ["rest", "random"])
def test_calibration_recovers_joint_rotations_exactly(pose):
    rng = np.random.default_rng(1)
    joints = SK.joint_names  # a sensor on every segment
    mounting = rand_rot(rng, (len(joints),))
    tx = rand_rot(rng, ())
    ref_local = quat.identity((SK.n_joints,)) if pose == "rest" else rand_rot(rng, (SK.n_joints,),
                                                                           0.3)
    cal = SensorCalibration.from_reference_pose(
        SK, joints, readings(ref_local, joints, mounting, tx),
        reference_rotations=None if pose == "rest" else ref_local, transmitter_xyzw=tx)
    # C is the inverse mounting when T is known
    assert np.max(quat.angle_between(cal.sensor_to_segment_xyzw, quat.conjugate(mounting))) < 1e-9
    local = rand_rot(rng, (30, SK.n_joints), 0.6)
    got = cal.joint_rotations(readings(local, joints, mounting, tx))
    assert np.max(quat.angle_between(got, local)) < 1e-9


def test_joints_without_a_sensor_keep_the_reference_pose():
    rng = np.random.default_rng(2)
    joints = ("right_upper_arm", "right_forearm", "right_hand")
    mounting = rand_rot(rng, (3,))
    ref_local = rand_rot(rng, (SK.n_joints,), 0.2)
    cal = SensorCalibration.from_reference_pose(
        SK, joints, np.repeat(readings(ref_local, joints, mounting, quat.identity())[None], 5, 0),
        reference_rotations=ref_local)
    # the arm moves; everything else stays in the reference pose
    local = np.repeat(ref_local[None], 20, 0)
    idx = [SK.index(j) for j in joints]
    local[:, idx] = rand_rot(rng, (20, 3), 0.7)
    got = cal.joint_rotations(readings(local, joints, mounting, quat.identity()))
    assert np.max(quat.angle_between(got, local)) < 1e-9
    motion = cal.motion(readings(local, joints, mounting, quat.identity()), frame_time_s=0.02)
    assert isinstance(motion, Motion) and motion.joint_names == SK.joint_names


def test_a_wrong_transmitter_orientation_bends_the_joints():
    # One pose cannot separate T from the mountings; a wrong T is a real error.
    rng = np.random.default_rng(3)
    joints = SK.joint_names
    mounting = rand_rot(rng, (len(joints),))
    tx = quat.quat_from_rotvec([0.0, 0.5, 0.0])
    ref = readings(quat.identity((SK.n_joints,)), joints, mounting, tx)
    wrong = SensorCalibration.from_reference_pose(SK, joints, ref)
    local = rand_rot(rng, (10, SK.n_joints), 0.6)
    got = wrong.joint_rotations(readings(local, joints, mounting, tx))
    assert np.degrees(np.max(quat.angle_between(got, local))) > 5.0


def test_batch_equals_the_loop():
    rng = np.random.default_rng(4)
    joints = ("chest", "head", "left_forearm")
    cal = SensorCalibration.from_reference_pose(SK, joints, rand_rot(rng, (3,)))
    s = rand_rot(rng, (7, 3))
    batch = cal.joint_rotations(s)
    loop = np.stack([cal.joint_rotations(s[i]) for i in range(7)])
    np.testing.assert_allclose(batch, loop, atol=1e-12)


def test_bad_calibration_input_is_refused_with_a_message():
    ref = quat.identity((2,))
    with pytest.raises(KeyError, match="no joint named 'tail'"):
        SensorCalibration.from_reference_pose(SK, ("chest", "tail"), ref)
    with pytest.raises(ValueError, match="each sensor needs its own segment"):
        SensorCalibration.from_reference_pose(SK, ("chest", "chest"), ref)
    with pytest.raises(ValueError, match=r"reference readings of shape \(3, 4\)"):
        SensorCalibration.from_reference_pose(SK, ("chest", "head", "neck"), ref)
    cal = SensorCalibration.from_reference_pose(SK, ("chest", "head"), ref)
    with pytest.raises(ValueError, match=r"expected sensor readings of shape \(\.\.\., 2, 4\)"):
        cal.joint_rotations(quat.identity((5, 3)))
    with pytest.raises(ValueError, match=r"reference rotations of shape \(16, 4\)"):
        SensorCalibration.from_reference_pose(SK, ("chest", "head"), ref,
                                              reference_rotations=quat.identity((3,)))
