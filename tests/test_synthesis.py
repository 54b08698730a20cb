"""The synthesis contract: hand-worked values, two implementations, properties, errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from synthetic import prototype_set

from gesturelab import Motion, PrototypeSet, Synthesizer, quat, synthesize, vertex_weights, vertices
from gesturelab.reference import naive_synthesize_rotations
from gesturelab.synthesis import frame_count

seeds = st.integers(min_value=0, max_value=2**31 - 1)


def about_z(deg):
    return Rotation.from_euler("z", np.reshape(deg, (-1, 1)), degrees=True).as_quat()[:, None, :]


def z_angles_deg(motion):
    return np.degrees(Rotation.from_quat(motion.rotations[:, 0]).as_euler("zyx")[:, 0])


def test_hand_worked_one_axis_example():
    # Slow prototype: 5 frames turning 0..40 degrees about z (0.08 s).
    # Fast prototype: 3 frames turning 0..90 degrees about z (0.04 s).
    slow = Motion(("arm",), about_z([0, 10, 20, 30, 40]), 0.02)
    fast = Motion(("arm",), about_z([0, 45, 90]), 0.02)
    ps = PrototypeSet(("speed",), {(0,): slow, (1,): fast})
    out = synthesize(ps, [0.5])
    # D = 0.5 * 0.08 + 0.5 * 0.04 = 0.06 s -> N = floor(3 + 0.5) + 1 = 4 frames,
    # phases 0, 1/3, 2/3, 1. Slow read at frames 0, 4/3, 8/3, 4 -> 0, 13.33, 26.67, 40;
    # fast at frames 0, 2/3, 4/3, 2 -> 0, 30, 60, 90; half way (same axis): the means.
    assert out.n_frames == 4
    assert out.duration_s == pytest.approx(0.06)
    np.testing.assert_allclose(z_angles_deg(out), [0, 65 / 3, 130 / 3, 65], atol=1e-9)


def test_vertex_weights_hand_values():
    np.testing.assert_allclose(vertex_weights(np.array([0.25])), [0.75, 0.25])
    # (0,0) (0,1) (1,0) (1,1): first axis slowest.
    np.testing.assert_allclose(
        vertex_weights(np.array([0.2, 0.7])), [0.8 * 0.3, 0.8 * 0.7, 0.2 * 0.3, 0.2 * 0.7]
    )
    np.testing.assert_allclose(vertex_weights(np.zeros(0)), [1.0])


def test_vertex_weights_batch_equals_loop():
    p = np.random.default_rng(0).random((7, 3))
    batch = vertex_weights(p)
    assert batch.shape == (7, 8)
    for row, pi in zip(batch, p, strict=True):
        np.testing.assert_array_equal(row, vertex_weights(pi))
    np.testing.assert_allclose(batch.sum(axis=-1), 1.0)


@pytest.mark.parametrize("n_axes", [1, 2, 3])
def test_synthesis_at_a_vertex_returns_that_prototype(n_axes):
    ps = prototype_set(10 + n_axes, n_axes)
    synth = Synthesizer(ps)
    for v in ps.vertices:
        out = synth(list(map(float, v)))
        proto = ps[v]
        assert out.n_frames == proto.n_frames
        assert np.max(quat.angle_between(out.rotations, proto.rotations)) < 1e-12


@settings(max_examples=25, deadline=None)
@given(seeds, st.integers(min_value=1, max_value=3), st.data())
def test_exact_mode_matches_the_loop_transcription(seed, n_axes, data):
    ps = prototype_set(seed, n_axes, spread_rad=1.2)
    p = np.array(data.draw(st.lists(st.floats(0, 1), min_size=n_axes, max_size=n_axes)))
    out = Synthesizer(ps)(p)
    ref = naive_synthesize_rotations(ps, p)
    assert out.rotations.shape == ref.shape
    assert np.max(quat.angle_between(out.rotations, ref)) < 1e-9


@settings(max_examples=25, deadline=None)
@given(seeds, st.integers(min_value=1, max_value=3), st.data())
def test_duration_and_frame_count_follow_the_contract(seed, n_axes, data):
    ps = prototype_set(seed, n_axes)
    p = np.array(data.draw(st.lists(st.floats(0, 1), min_size=n_axes, max_size=n_axes)))
    synth = Synthesizer(ps)
    w = vertex_weights(p)
    d = sum(wv * ps[v].duration_s for wv, v in zip(w, ps.vertices, strict=True))
    assert synth.duration_s(p) == pytest.approx(d, rel=1e-12)
    out = synth(p)
    assert out.n_frames == int(np.floor(d / ps.frame_time_s + 0.5)) + 1
    assert out.frame_time_s == ps.frame_time_s


def test_frame_count_hand_values():
    assert frame_count(1.0, 0.02) == 51
    assert frame_count(0.029, 0.02) == 2  # 1.45 frames rounds to 1 interval
    assert frame_count(0.031, 0.02) == 3  # 1.55 rounds to 2


@settings(max_examples=20, deadline=None)
@given(seeds, st.floats(0, 1), st.floats(0, 1))
def test_invariant_under_a_common_root_rotation(seed, a, b):
    ps = prototype_set(seed, 2)
    g = Rotation.random(rng=seed).as_quat()
    turned = PrototypeSet(
        ps.axes,
        {
            v: m.with_rotations(
                np.concatenate([quat.multiply(g, m.rotations[:, :1]), m.rotations[:, 1:]], axis=1)
            )
            for v, m in ps.prototypes.items()
        },
    )
    out = synthesize(ps, [a, b])
    out_turned = synthesize(turned, [a, b])
    np.testing.assert_allclose(
        quat.angle_between(out_turned.rotations[:, 0], quat.multiply(g, out.rotations[:, 0])),
        0.0,
        atol=1e-7,
    )
    np.testing.assert_allclose(
        quat.angle_between(out_turned.rotations[:, 1:], out.rotations[:, 1:]), 0.0, atol=1e-7
    )


def test_signs_in_the_data_do_not_change_the_result():
    ps = prototype_set(3, 2)
    rng = np.random.default_rng(3)
    flipped = PrototypeSet(
        ps.axes,
        {
            v: m.with_rotations(
                m.rotations * rng.choice([-1.0, 1.0], size=(*m.rotations.shape[:2], 1))
            )
            for v, m in ps.prototypes.items()
        },
    )
    a = synthesize(ps, [0.3, 0.8])
    b = synthesize(flipped, [0.3, 0.8])
    assert np.max(quat.angle_between(a.rotations, b.rotations)) < 1e-9


def test_prototype_sets_are_sign_aligned_when_built():
    ps = prototype_set(4, 2)
    for v in ps.vertices:
        rot = ps[v].rotations
        assert np.all(np.sum(rot[1:] * rot[:-1], axis=-1) >= 0)
        assert np.all(np.sum(rot[0] * ps[(0, 0)].rotations[0], axis=-1) >= 0)


def test_mapping_and_sequence_parameters_agree():
    ps = prototype_set(5, 2)
    synth = Synthesizer(ps)
    a = synth({"axis1": 0.9, "axis0": 0.2})
    b = synth((0.2, 0.9))
    np.testing.assert_array_equal(a.rotations, b.rotations)


def test_interpolation_order_is_first_axis_first():
    # The contract slerps along axis 0 first; with rotations about different
    # axes the other order gives a measurably different rotation.
    def one(deg_axis):
        axis, deg = deg_axis
        r = Rotation.from_euler(axis, [[0], [deg]], degrees=True).as_quat()[:, None, :]
        return Motion(("j",), r, 0.02)

    protos = {
        (0, 0): one(("x", 0)),
        (0, 1): one(("x", 120)),
        (1, 0): one(("y", 120)),
        (1, 1): one(("z", 120)),
    }
    ps = PrototypeSet(("a", "b"), protos)
    out = synthesize(ps, [0.5, 0.5]).rotations[-1, 0]
    q = {v: m.rotations[-1, 0] for v, m in ps.prototypes.items()}
    first_a = quat.slerp(
        quat.slerp(q[(0, 0)], q[(1, 0)], 0.5), quat.slerp(q[(0, 1)], q[(1, 1)], 0.5), 0.5
    )
    first_b = quat.slerp(
        quat.slerp(q[(0, 0)], q[(0, 1)], 0.5), quat.slerp(q[(1, 0)], q[(1, 1)], 0.5), 0.5
    )
    assert quat.angle_between(out, first_a) < 1e-12
    assert quat.angle_between(first_a, first_b) > 1e-3


def test_root_translation_is_interpolated_with_the_same_weights():
    ps = prototype_set(6, 1, with_translation=True)
    out = synthesize(ps, [0.0])
    np.testing.assert_allclose(out.root_translation_m, ps[(0,)].root_translation_m, atol=1e-12)
    mid = synthesize(ps, [0.5])
    assert mid.root_translation_m.shape == (mid.n_frames, 3)
    # First and last frames are plain averages of the prototypes' first and last.
    for i in (0, -1):
        expected = 0.5 * (ps[(0,)].root_translation_m[i] + ps[(1,)].root_translation_m[i])
        np.testing.assert_allclose(mid.root_translation_m[i], expected, atol=1e-12)


def test_zero_axes_is_one_fixed_performance():
    ps = prototype_set(7, 0)
    out = synthesize(ps, [])
    assert np.max(quat.angle_between(out.rotations, ps[()].rotations)) < 1e-12
    assert ps.vertices == [()]


def test_output_is_read_only_and_unit():
    out = synthesize(prototype_set(8, 2), [0.4, 0.6])
    assert not out.rotations.flags.writeable
    np.testing.assert_allclose(np.linalg.norm(out.rotations, axis=-1), 1.0, atol=1e-12)


@pytest.mark.parametrize("n_axes", [1, 2, 3])
def test_fast_mode_stays_close_to_exact_on_gesture_like_sets(n_axes):
    # Prototypes within about 70 degrees of each other, as variants of one
    # gesture are; docs/synthesis.md reports the measured deviation.
    worst = 0.0
    for seed in range(5):
        ps = prototype_set(100 + seed, n_axes, spread_rad=0.6)
        synth = Synthesizer(ps)
        for p in np.random.default_rng(seed).random((10, n_axes)):
            exact = synth(p).rotations
            fast = synth(p, method="fast").rotations
            assert fast.shape == exact.shape
            worst = max(worst, float(np.max(quat.angle_between(exact, fast))))
    assert worst < np.radians(3.0)
    # and it is a different computation, not the exact one again
    assert worst > 1e-6


def test_fast_mode_on_the_shipped_gestures_is_within_half_a_degree():
    from gesturelab import load_library

    for gesture in load_library():
        synth = Synthesizer(gesture.prototypes)
        for p in np.random.default_rng(1).random((8, len(gesture.axes))):
            dev = quat.angle_between(synth(p).rotations, synth(p, method="fast").rotations)
            assert np.max(dev) < np.radians(0.5), gesture.name


def test_fast_mode_is_exact_at_vertices():
    ps = prototype_set(9, 2)
    synth = Synthesizer(ps)
    for v in ps.vertices:
        out = synth(list(map(float, v)), method="fast")
        assert np.max(quat.angle_between(out.rotations, ps[v].rotations)) < 1e-9


# ---------------------------------------------------------------- bad input


def motion(n_frames=5, n_joints=2, names=None, frame_time_s=0.02):
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (n_frames, n_joints, 1))
    return Motion(names or tuple(f"j{i}" for i in range(n_joints)), rot, frame_time_s)


def test_missing_vertex_is_named():
    with pytest.raises(ValueError, match=r"prototype for vertex \(1, 0\) is missing"):
        PrototypeSet(("size", "speed"), {(0, 0): motion(), (0, 1): motion(), (1, 1): motion()})


def test_extra_vertex_is_named():
    protos = {v: motion() for v in vertices(1)}
    protos[(0, 1)] = motion()
    with pytest.raises(ValueError, match=r"unexpected vertex \(0, 1\)"):
        PrototypeSet(("speed",), protos)


def test_mismatched_joint_names():
    with pytest.raises(ValueError, match=r"vertex \(1,\) has joints \['a', 'b'\], expected"):
        PrototypeSet(("speed",), {(0,): motion(), (1,): motion(names=("a", "b"))})


def test_mismatched_frame_times():
    with pytest.raises(ValueError, match=r"vertex \(1,\) has frame_time_s 0.01, expected 0.02"):
        PrototypeSet(("speed",), {(0,): motion(), (1,): motion(frame_time_s=0.01)})


def test_one_frame_prototype():
    with pytest.raises(ValueError, match=r"vertex \(0,\) has 1 frame; .* at least 2 frames"):
        PrototypeSet(("speed",), {(0,): motion(n_frames=1), (1,): motion()})


def test_not_a_motion():
    with pytest.raises(TypeError, match=r"vertex \(1,\) is a ndarray, not a Motion"):
        PrototypeSet(("speed",), {(0,): motion(), (1,): np.zeros((5, 2, 4))})


def test_wrong_rotation_shape_names_expected_and_got():
    with pytest.raises(
        ValueError, match=r"expected rotations of shape \(frames, 17, 4\), got \(120, 17, 3\)"
    ):
        Motion(tuple(f"j{i}" for i in range(17)), np.zeros((120, 17, 3)), 0.02)


@pytest.mark.parametrize(
    ("value", "message"),
    [(np.nan, "NaN or inf"), (0.0, "zero-norm"), (3.0, "not unit quaternions: norm 3")],
)
def test_bad_rotation_values(value, message):
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (4, 2, 1))
    rot[2, 1] = [0, 0, 0, value]
    with pytest.raises(ValueError, match=message):
        Motion(("a", "b"), rot, 0.02)


def test_nearly_unit_rotations_are_normalised():
    rot = np.tile([0.0, 0.0, 0.0, 1.002], (4, 2, 1))
    m = Motion(("a", "b"), rot, 0.02)
    np.testing.assert_allclose(np.linalg.norm(m.rotations, axis=-1), 1.0)


def test_bad_frame_time():
    with pytest.raises(ValueError, match="positive frame_time_s, got 0"):
        motion(frame_time_s=0)


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ([0.5], r"expected 2 parameters for axes \['size', 'speed'\], got shape \(1,\)"),
        ([0.5, 0.5, 0.5], r"expected 2 parameters .* got shape \(3,\)"),
        (0.5, r"expected 2 parameters .* got shape \(\)"),
        ([0.5, 1.2], r"must lie in \[0, 1\], got \{'size': 0.5, 'speed': 1.2\}"),
        ([-0.1, 0.5], r"must lie in \[0, 1\]"),
        ([np.nan, 0.5], "must be finite"),
        ({"size": 0.5}, r"unknown \[\], missing \['speed'\]"),
        ({"size": 0.5, "speed": 0.5, "force": 1}, r"unknown \['force'\]"),
    ],
)
def test_bad_parameters(params, message):
    ps = PrototypeSet(("size", "speed"), {v: motion() for v in vertices(2)})
    with pytest.raises(ValueError, match=message):
        Synthesizer(ps)(params)


def test_unknown_method():
    ps = PrototypeSet(("speed",), {v: motion() for v in vertices(1)})
    with pytest.raises(ValueError, match="method must be 'exact' or 'fast', got 'cubic'"):
        Synthesizer(ps)([0.5], method="cubic")


def test_synthesizer_needs_a_prototype_set():
    with pytest.raises(TypeError, match="expected a PrototypeSet, got dict"):
        Synthesizer({})
