"""Placing records on the device's timeline, and the recording file."""

from __future__ import annotations

import numpy as np
import pytest

from gesturelab import quat
from gesturelab._files import FileFormatError, write_npz_atomic
from gesturelab.tracker.protocol import OutputFormat, RecordParser, encode_record
from gesturelab.tracker.recording import FrameAssembler, Recording, read_recording

FMT = OutputFormat.QUATERNION


def cycle_bytes(k, addresses=(1, 2, 3)):
    """One group-mode cycle; bird a at cycle k is turned (k + a/10) rad about z."""
    return b"".join(
        encode_record(FMT, quaternion_xyzw=quat.quat_from_rotvec([0, 0, 0.05 * k + a / 10]),
                      address=a)
        for a in addresses)


def test_a_lost_record_leaves_a_hole_in_the_right_bird():
    rl = FMT.n_bytes + 1
    cycles = [cycle_bytes(k) for k in range(6)]
    # cycle 2 loses bird 2's record to a dropped byte; cycle 4 is lost entirely
    broken = cycles[2][:rl] + cycles[2][rl:2 * rl - 1] + cycles[2][2 * rl:]
    stream = cycles[0] + cycles[1] + broken + cycles[3] + cycles[5]
    parser = RecordParser(FMT, group_mode=True)
    asm = FrameAssembler((1, 2, 3), record_length=rl, group_mode=True)
    for i in range(0, len(stream), 7):
        asm.add(parser.feed(stream[i:i + 7]))
    rec = asm.recording(rate_hz=50.0, has_position=False)
    # a cycle that never left the device leaves no trace in the bytes, so cycle 5
    # lands in frame 4: times come from the count of what arrived (see docs)
    assert rec.frame_index.tolist() == [0, 1, 2, 3, 4]
    missing = np.isnan(rec.quaternion_xyzw[..., 0])
    assert missing.tolist() == [[False] * 3, [False] * 3, [False, True, False], [False] * 3,
                                [False] * 3]
    angle = 2 * np.arctan2(rec.quaternion_xyzw[2, 2, 2], rec.quaternion_xyzw[2, 2, 3])
    assert angle == pytest.approx(0.05 * 2 + 0.3, abs=1e-3)


def test_lost_standalone_records_leave_holes_by_their_bytes():
    rl = FMT.n_bytes
    recs = [encode_record(FMT, quaternion_xyzw=quat.quat_from_rotvec([0, 0, 0.1 * k]))
            for k in range(8)]
    # record 3 broken (one byte short), records 5 and 6 garbled beyond recognition
    stream = b"".join(recs[:3]) + recs[3][:-1] + recs[4] + bytes(2 * rl) + recs[7]
    parser = RecordParser(FMT)
    asm = FrameAssembler((1,), record_length=rl, group_mode=False)
    asm.add(parser.feed(stream))
    rec = asm.recording(rate_hz=50.0, has_position=False)
    assert rec.frame_index.tolist() == [0, 1, 2, 4, 7]
    assert rec.lost_frames == 3
    np.testing.assert_allclose(rec.times_s, np.array([0, 1, 2, 4, 7]) / 50.0)


def test_recording_file_round_trip_and_validation(tmp_path):
    rng = np.random.default_rng(0)
    q = quat.quat_from_rotvec(rng.normal(size=(4, 2, 3)))
    q[1, 0] = np.nan
    rec = Recording((1, 2), 50.0, np.array([0, 1, 3, 4]), q, rng.normal(size=(4, 2, 3)), 7, 1)
    path = rec.save(tmp_path / "r.npz")
    back = read_recording(path)
    assert back.addresses == (1, 2) and back.rate_hz == 50.0 and back.lost_frames == 1
    np.testing.assert_array_equal(back.quaternion_xyzw, q)
    assert (back.dropped_bytes, back.rejected_records) == (7, 1)
    write_npz_atomic(tmp_path / "bad.npz", {
        "addresses": np.array([1]), "rate_hz": np.array(50.0), "frame_index": np.array([1, 0]),
        "quaternion_xyzw": np.zeros((2, 1, 4)), "counts": np.array([0, 0])})
    with pytest.raises(FileFormatError, match="frame_index must increase strictly"):
        read_recording(tmp_path / "bad.npz")
    with pytest.raises(ValueError, match=r"expected quaternion_xyzw of shape \(2, 1, 4\)"):
        Recording((1,), 50.0, np.array([0, 1]), np.zeros((3, 1, 4)))
