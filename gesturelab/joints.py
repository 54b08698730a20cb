"""From sensor orientations to joint rotations: calibration on a reference pose.

A sensor strapped to a body segment reads ``s = T^-1 * G * M``: the segment's
global orientation ``G`` seen from the transmitter (``T`` is the
transmitter's orientation in the skeleton's world frame), times the unknown
way the sensor sits on the segment, ``M``. Standing in a known reference pose
(known local rotations, hence known ``G0``) gives, per sensor, the
sensor-to-segment offset ``C = s0^-1 * T^-1 * G0`` (which is ``M^-1`` when
``T`` is right), and from then on ``G = T * s * C``.

A single pose cannot tell the transmitter's orientation from the mountings,
so ``T`` is given (default: transmitter axes along the skeleton's world
axes). Joints without a sensor keep their reference-pose local rotation;
a joint rotation is ``G_parent^-1 * G_child``.

Quaternions are ``(..., 4)`` scalar last, as everywhere in gesturelab.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import quat
from .motion import Motion, Skeleton

__all__ = ["SensorCalibration", "mean_rotation"]


def mean_rotation(q: ArrayLike, *, axis: int = 0, iterations: int = 8) -> NDArray[np.float64]:
    """Intrinsic (Karcher) mean of rotations along `axis`.

    Iterates ``m <- m * exp(mean(log(m^-1 q)))``, which stays on the rotation
    group (no normalise-after-averaging).

    Parameters
    ----------
    q : array_like, shape (..., 4)
    axis : int
        The axis averaged over (not the last).
    iterations : int

    Returns
    -------
    ndarray, shape of `q` without `axis`
    """
    arr = quat.as_unit_quaternions(q, name="rotations to average")
    axis = axis % arr.ndim
    if axis == arr.ndim - 1:
        raise ValueError("mean_rotation averages over a leading axis, not the quaternion axis")
    moved = np.moveaxis(arr, axis, 0)
    if moved.shape[0] == 0:
        raise ValueError("cannot average zero rotations")
    m = moved[0]
    for _ in range(iterations):
        step = quat.rotvec_from_quat(quat.multiply(quat.conjugate(m), moved)).mean(axis=0)
        m = quat.normalize(quat.multiply(m, quat.quat_from_rotvec(step)))
        if np.max(np.linalg.norm(step, axis=-1)) < 1e-12:
            break
    return m


@dataclass(frozen=True)
class SensorCalibration:
    """Sensor-to-segment offsets found on a reference pose; converts readings to a Motion.

    Build it with `from_reference_pose`, then call `motion` (or
    `joint_rotations`) on each take.

    Attributes
    ----------
    skeleton : Skeleton
    sensor_joints : tuple of str, length n
        The segment (joint) each sensor is strapped to, in sensor order.
    sensor_to_segment_xyzw : ndarray, shape (n, 4)
        ``C`` per sensor.
    transmitter_xyzw : ndarray, shape (4,)
        ``T``, the transmitter's orientation in the skeleton's world frame.
    reference_rotations : ndarray, shape (J, 4)
        Local rotations of the reference pose; joints without a sensor keep
        theirs.
    """

    skeleton: Skeleton
    sensor_joints: tuple[str, ...]
    sensor_to_segment_xyzw: NDArray[np.float64]
    transmitter_xyzw: NDArray[np.float64]
    reference_rotations: NDArray[np.float64]

    @classmethod
    def from_reference_pose(
        cls,
        skeleton: Skeleton,
        sensor_joints: Sequence[str],
        reference_xyzw: ArrayLike,
        *,
        reference_rotations: ArrayLike | None = None,
        transmitter_xyzw: ArrayLike | None = None,
    ) -> SensorCalibration:
        """Calibrate from sensor readings taken while holding a known pose.

        Parameters
        ----------
        skeleton : Skeleton
        sensor_joints : sequence of str, length n
            Distinct joints of `skeleton`.
        reference_xyzw : array_like, shape (n, 4) or (frames, n, 4)
            Readings in the pose; several frames are averaged with
            `mean_rotation`.
        reference_rotations : array_like, shape (J, 4), optional
            The pose's local rotations; the rest pose (identity) if omitted.
        transmitter_xyzw : array_like, shape (4,), optional
            Identity if omitted.
        """
        joints = tuple(sensor_joints)
        for j in joints:
            skeleton.index(j)
        if len(set(joints)) != len(joints):
            raise ValueError(f"each sensor needs its own segment; got {list(joints)}")
        ref = quat.as_unit_quaternions(reference_xyzw, name="reference readings")
        if ref.ndim == 3:
            ref = mean_rotation(ref, axis=0)
        if ref.shape != (len(joints), 4):
            raise ValueError(
                f"expected reference readings of shape ({len(joints)}, 4) or "
                f"(frames, {len(joints)}, 4) for sensors on {list(joints)}, got "
                f"{np.shape(reference_xyzw)}"
            )
        if reference_rotations is None:
            pose = quat.identity((skeleton.n_joints,))
        else:
            pose = quat.as_unit_quaternions(reference_rotations, name="reference rotations")
            if pose.shape != (skeleton.n_joints, 4):
                raise ValueError(f"expected reference rotations of shape "
                                 f"({skeleton.n_joints}, 4), got {pose.shape}")
        t = quat.identity() if transmitter_xyzw is None else quat.as_unit_quaternions(
            transmitter_xyzw, name="transmitter orientation")
        if t.shape != (4,):
            raise ValueError(f"expected a transmitter orientation of shape (4,), got {t.shape}")
        g0 = skeleton.global_rotations(pose)[[skeleton.index(j) for j in joints]]
        offsets = quat.multiply(quat.conjugate(ref), quat.multiply(quat.conjugate(t), g0))
        for arr in (offsets, t, pose):
            arr.flags.writeable = False
        return cls(skeleton, joints, offsets, t, pose)

    @property
    def n_sensors(self) -> int:
        return len(self.sensor_joints)

    def segment_orientations(self, sensor_xyzw: ArrayLike) -> NDArray[np.float64]:
        """Global segment orientations ``G = T * s * C``, shape (..., n, 4) -> (..., n, 4)."""
        s = self._readings(sensor_xyzw)
        return quat.multiply(self.transmitter_xyzw, quat.multiply(s, self.sensor_to_segment_xyzw))

    def _readings(self, sensor_xyzw: ArrayLike) -> NDArray[np.float64]:
        s = quat.as_unit_quaternions(sensor_xyzw, name="sensor readings")
        if s.ndim < 2 or s.shape[-2] != self.n_sensors:
            raise ValueError(
                f"expected sensor readings of shape (..., {self.n_sensors}, 4) for sensors on "
                f"{list(self.sensor_joints)}, got {s.shape}"
            )
        return s

    def joint_rotations(self, sensor_xyzw: ArrayLike) -> NDArray[np.float64]:
        """Local joint rotations, shape (..., n, 4) readings -> (..., J, 4).

        Sensed joint: ``G_parent^-1 * G``; other joints: the reference pose's
        local rotation.
        """
        seg = self.segment_orientations(sensor_xyzw)
        lead = seg.shape[:-2]
        sk = self.skeleton
        sensed = {sk.index(j): i for i, j in enumerate(self.sensor_joints)}
        glob = np.empty((*lead, sk.n_joints, 4))
        local = np.empty_like(glob)
        for j in range(sk.n_joints):
            p = sk.parents[j]
            if j in sensed:
                glob[..., j, :] = seg[..., sensed[j], :]
                local[..., j, :] = (glob[..., j, :] if p < 0 else
                                    quat.multiply(quat.conjugate(glob[..., p, :]), glob[..., j, :]))
            else:
                local[..., j, :] = self.reference_rotations[j]
                glob[..., j, :] = (local[..., j, :] if p < 0 else
                                   quat.multiply(glob[..., p, :], local[..., j, :]))
        return quat.normalize(local)

    def motion(self, sensor_xyzw: ArrayLike, *, frame_time_s: float) -> Motion:
        """A `Motion` on the calibration's skeleton from readings, shape (frames, n, 4)."""
        s = np.asarray(sensor_xyzw, dtype=np.float64)
        if s.ndim != 3:
            raise ValueError(f"expected sensor readings of shape (frames, {self.n_sensors}, 4), "
                             f"got {s.shape}")
        rot = quat.make_continuous(self.joint_rotations(s), axis=0)
        return Motion(self.skeleton.joint_names, rot, frame_time_s)
