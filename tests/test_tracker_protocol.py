"""Flock of Birds wire format: command bytes, word packing, the resynchronising parser."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from gesturelab import quat
from gesturelab.tracker._reference import BytewiseParser
from gesturelab.tracker.protocol import (
    INCH_M,
    BirdStatus,
    Hemisphere,
    OutputFormat,
    Parameter,
    RecordParser,
    angles_deg_from_quaternion,
    change_value_command,
    decode_words,
    encode_record,
    encode_words,
    examine_value_command,
    hemisphere_command,
    quaternion_from_angles_deg,
    to_bird,
)


def random_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


# -- commands ------------------------------------------------------------------


def test_command_bytes_by_hand():
    assert examine_value_command(Parameter.STATUS) == b"O\x00"
    assert examine_value_command(Parameter.MODEL_ID) == b"O\x0f"
    assert change_value_command(Parameter.POSITION_SCALING, 1) == b"P\x03\x01\x00"
    assert change_value_command(Parameter.GROUP_MODE, 1) == b"P\x23\x01"
    assert change_value_command(Parameter.MEASUREMENT_RATE, 50 * 256) == b"P\x07\x00\x32"
    assert hemisphere_command("upper") == b"L\x0c\x01"
    assert hemisphere_command(Hemisphere.AFT) == b"L\x00\x01"
    assert to_bird(2, b"B") == b"\xf2B"
    assert to_bird(None, b"@") == b"@"
    assert OutputFormat.QUATERNION.command == b"\x5c"
    assert OutputFormat.POSITION_QUATERNION.command == b"\x5d"
    assert OutputFormat.ANGLES.command == b"W"
    assert OutputFormat.POSITION_ANGLES.command == b"Y"


def test_bad_commands_are_refused_with_a_message():
    with pytest.raises(ValueError, match=r"FBB address in 1\.\.14, got 15"):
        to_bird(15, b"B")
    with pytest.raises(ValueError, match="parameter 99 is not supported"):
        examine_value_command(99)
    with pytest.raises(ValueError, match="must fit 1 byte"):
        change_value_command(Parameter.GROUP_MODE, 256)
    with pytest.raises(ValueError, match="unknown hemisphere 'up'"):
        hemisphere_command("up")
    with pytest.raises(ValueError, match="unknown output format 'matrix'"):
        OutputFormat.from_name("matrix")


def test_format_names_and_sizes():
    assert OutputFormat.from_name("position/quaternion") is OutputFormat.POSITION_QUATERNION
    assert OutputFormat.from_name("POSITION-ANGLES") is OutputFormat.POSITION_ANGLES
    assert [f.n_bytes for f in OutputFormat] == [6, 6, 12, 8, 14]


def test_status_word_bits():
    s = BirdStatus.build(output_format=OutputFormat.QUATERNION, stream=True)
    # master, initialized, running, format 7 in bits 1-4, stream bit 0
    assert s.word == 0x8000 | 0x4000 | 0x1000 | (7 << 1) | 1
    assert s.master and s.running and s.stream and not s.sleeping and not s.error
    assert s.output_format is OutputFormat.QUATERNION
    assert BirdStatus(0x0020 | (8 << 1)).sleeping
    assert BirdStatus(8 << 1).output_format is OutputFormat.POSITION_QUATERNION


# -- words and records ----------------------------------------------------------


def test_word_packing_by_hand():
    # 0x1234: low byte carries bits 2..8 (0x0D) with the phasing bit, high byte bits 9..15.
    assert encode_words([0x1234]) == bytes([0x8D, 0x09])
    assert encode_words([-4]) == bytes([0xFF, 0x7F])
    assert encode_words([4, 0]) == bytes([0x81, 0x00, 0x00, 0x00])
    raw = np.frombuffer(bytes([0x8D, 0x09, 0x7F, 0x7F]), dtype=np.uint8)[None]
    assert decode_words(raw).tolist() == [[0x1234, -4]]


@given(st.lists(st.integers(-8192, 8191), min_size=1, max_size=12))
@settings(max_examples=60)
def test_words_round_trip_in_multiples_of_four(counts):
    words = np.array(counts, dtype=np.int16) * 4
    data = encode_words(words)
    b = np.frombuffer(data, dtype=np.uint8)
    assert b[0] & 0x80 and not np.any(b[1:] & 0x80)
    assert decode_words(b[None]).tolist() == [words.tolist()]


def test_quaternion_arrives_w_first_and_leaves_scalar_last():
    q_xyzw = np.array([0.0, 0.0, 0.6, 0.8])
    data = encode_record(OutputFormat.QUATERNION, quaternion_xyzw=q_xyzw)
    words = decode_words(np.frombuffer(data, dtype=np.uint8)[None])
    # w = 0.8 * 32768 = 26214.4 -> nearest multiple of 4 is 26216; z = 19660.8 -> 19660
    assert words.tolist() == [[26216, 0, 0, 19660]]
    batch = RecordParser(OutputFormat.QUATERNION).feed(data)
    np.testing.assert_allclose(batch.quaternion_xyzw[0], q_xyzw, atol=2e-4)


def test_scaling_of_positions_and_angles():
    pos = np.array([0.5, -0.25, 0.9])
    for scale in (36.0, 72.0):
        data = encode_record(OutputFormat.POSITION, position_m=pos, full_scale_inch=scale)
        batch = RecordParser(OutputFormat.POSITION, full_scale_inch=scale).feed(data)
        # one wire step is 4 counts of full scale / 32768 inches
        np.testing.assert_allclose(batch.position_m[0], pos, atol=2 * scale / 32768 * INCH_M)
    q = quaternion_from_angles_deg([90.0, 0.0, 0.0])
    np.testing.assert_allclose(q, [0, 0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-12)
    data = encode_record(OutputFormat.ANGLES, quaternion_xyzw=q)
    batch = RecordParser(OutputFormat.ANGLES).feed(data)
    np.testing.assert_allclose(batch.angles_deg[0], [90.0, 0.0, 0.0], atol=2 * 180 / 32768)
    assert decode_words(np.frombuffer(data, dtype=np.uint8)[None])[0, 0] == 16384


def test_angles_match_scipy_zyx_and_round_trip():
    rng = np.random.default_rng(3)
    q = random_quats(rng, 50)
    ang = angles_deg_from_quaternion(q)
    ref = Rotation.from_quat(q).as_euler("ZYX", degrees=True)
    np.testing.assert_allclose(ang, ref, atol=1e-9)
    back = quaternion_from_angles_deg(ang)
    assert np.max(quat.angle_between(back, q)) < 1e-9


@pytest.mark.parametrize("fmt", list(OutputFormat))
@pytest.mark.parametrize("group", [False, True])
def test_every_format_round_trips(fmt, group):
    rng = np.random.default_rng(7)
    q = random_quats(rng, 20)
    p = rng.uniform(-0.8, 0.8, (20, 3))
    data = encode_record(fmt, quaternion_xyzw=q, position_m=p, address=5 if group else None)
    assert len(data) == 20 * (fmt.n_bytes + group)
    batch = RecordParser(fmt, group_mode=group).feed(data)
    assert len(batch) == 20
    if fmt.has_orientation:
        # 14-bit words: quaternion components to 1/8192, angles to 0.022 degrees
        assert np.degrees(np.max(quat.angle_between(batch.quaternion_xyzw, q))) < 0.1
    else:
        assert batch.quaternion_xyzw is None
    if fmt.has_position:
        np.testing.assert_allclose(batch.position_m, p, atol=36 / 8192 * INCH_M)
    if group:
        assert batch.address.tolist() == [5] * 20
    assert batch.gap_bytes.tolist() == [0] * 20


# -- the parser under line noise -------------------------------------------------


def clean_stream(n=12, fmt=OutputFormat.POSITION_QUATERNION, seed=0, address=None):
    rng = np.random.default_rng(seed)
    return encode_record(fmt, quaternion_xyzw=random_quats(rng, n),
                         position_m=rng.uniform(-0.5, 0.5, (n, 3)), address=address)


def test_chunked_feed_equals_one_shot():
    data = clean_stream(30)
    whole = RecordParser(OutputFormat.POSITION_QUATERNION).feed(data)
    parser = RecordParser(OutputFormat.POSITION_QUATERNION)
    parts = [parser.feed(data[i:i + 5]) for i in range(0, len(data), 5)]
    np.testing.assert_array_equal(np.concatenate([b.words for b in parts]), whole.words)
    assert parser.records == 30 and parser.dropped_bytes == 0 and parser.pending_bytes == 0


def test_resynchronises_after_garbage_and_a_dropped_byte():
    fmt = OutputFormat.POSITION_QUATERNION
    data = clean_stream(10, fmt)
    rl = fmt.n_bytes
    garbage = bytes([0x01, 0x02, 0x03])  # no phasing bit: skipped while hunting
    # record 3 loses its 5th byte; garbage after record 6
    noisy = data[:3 * rl] + data[3 * rl:4 * rl][:4] + data[3 * rl:4 * rl][5:] + data[4 * rl:7 * rl]
    noisy += garbage + data[7 * rl:]
    parser = RecordParser(fmt)
    batch = parser.feed(noisy)
    whole = RecordParser(fmt).feed(data)
    keep = [0, 1, 2, 4, 5, 6, 7, 8, 9]
    np.testing.assert_array_equal(batch.words, whole.words[keep])
    assert parser.dropped_bytes == (rl - 1) + len(garbage)
    # the broken record shows as a gap before record 4, the garbage before record 7
    assert batch.gap_bytes.tolist() == [0, 0, 0, rl - 1, 0, 0, 3, 0, 0]


def test_impostor_records_fail_the_plausibility_checks():
    fmt = OutputFormat.QUATERNION
    impostor = bytes([0x80, 0, 0, 0, 0, 0, 0, 0])  # all-zero quaternion: norm 0
    parser = RecordParser(fmt)
    batch = parser.feed(impostor + clean_stream(2, fmt))
    assert len(batch) == 2 and parser.rejected_records == 1
    assert parser.dropped_bytes == 8 and batch.gap_bytes.tolist() == [8, 0]
    grp = RecordParser(fmt, group_mode=True)
    bad_address = encode_record(fmt, quaternion_xyzw=[0, 0, 0, 1]) + b"\x00"  # address 0
    assert len(grp.feed(bad_address)) == 0 and grp.rejected_records == 1


@given(st.binary(max_size=400), st.integers(1, 40))
@settings(max_examples=80, deadline=None)
def test_line_noise_never_raises_and_matches_the_bytewise_parser(noise, chunk):
    fmt = OutputFormat.POSITION_QUATERNION
    data = clean_stream(6, fmt, address=2)
    stream = noise[: len(noise) // 2] + data + noise[len(noise) // 2:] + data
    fast = RecordParser(fmt, group_mode=True)
    slow = BytewiseParser(fmt, group_mode=True)
    batches, ref = [], []
    for i in range(0, len(stream), chunk):
        batches.append(fast.feed(stream[i:i + chunk]))
        ref += slow.feed(stream[i:i + chunk])
    words = np.concatenate([b.words for b in batches])
    np.testing.assert_array_equal(words, slow.words_array(ref))
    assert np.concatenate([b.gap_bytes for b in batches]).tolist() == [r[2] for r in ref]
    assert np.concatenate([b.address for b in batches]).tolist() == [r[1] for r in ref]
    assert (fast.records, fast.dropped_bytes, fast.rejected_records) == (
        slow.records, slow.dropped_bytes, slow.rejected_records)
    # every byte is accounted for: accepted, dropped, or pending
    assert fast.records * fast.record_length + fast.dropped_bytes + fast.pending_bytes == len(
        stream)
    # the clean records at the end always come through
    assert fast.records >= 6


def test_parser_refuses_a_bad_full_scale():
    with pytest.raises(ValueError, match="full_scale_inch 36 or 72, got 48"):
        RecordParser(OutputFormat.POSITION, full_scale_inch=48)


def test_batches_are_read_only():
    batch = RecordParser(OutputFormat.POSITION_QUATERNION).feed(clean_stream(3))
    for arr in (batch.words, batch.quaternion_xyzw, batch.position_m, batch.gap_bytes):
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 0


def test_the_pure_modules_do_not_import_serial():
    import subprocess
    import sys

    code = ("import sys, gesturelab.tracker, gesturelab.joints, gesturelab.capture; "
            "sys.exit(1 if 'serial' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_status_repr_reads_the_bits():
    s = BirdStatus.build(output_format=OutputFormat.QUATERNION, stream=True)
    assert repr(s) == "BirdStatus(0xD00F: quaternion, master, running, stream)"
