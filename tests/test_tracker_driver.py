"""The real pyserial driver against the emulator on a pseudo-terminal (no mocks)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from gesturelab import quat
from gesturelab.tracker.emulator import Fault, FlockEmulator, PtyEmulator, ScriptedSource
from gesturelab.tracker.port import (
    FlockOfBirds,
    RecordingInterrupted,
    TrackerDisconnected,
    TrackerTimeout,
)
from gesturelab.tracker.protocol import Hemisphere, OutputFormat

SPEED = 10.0  # emulator seconds per real second

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a POSIX pseudo-terminal")


def synthetic(n=1):
    return ScriptedSource.synthetic(n, duration_s=6.0, noise_deg=0.0, seed=4)


def truth_at(source, recording):
    t = (recording.frame_index - 0) / recording.rate_hz
    return np.stack([source.sample(ti)[0] for ti in t])


def test_identity_and_configuration_of_a_flock():
    emu = FlockEmulator(synthetic(3), addresses=(1, 2, 3), model_id="6DFOB")
    with PtyEmulator(emu, speed=SPEED) as pty, FlockOfBirds.open(pty.port,
                                                                 addresses=(1, 2, 3)) as fob:
        assert fob.model_id() == "6DFOB"
        assert fob.software_revision() == (3, 67)
        fob.configure(output_format="position/quaternion", full_scale_inch=72, rate_hz=60,
                      hemisphere="upper", autoconfig_wait_s=0.0)
        for a in (1, 2, 3):
            st = fob.status(address=a)
            assert st.output_format is OutputFormat.POSITION_QUATERNION
            assert st.master == (a == 1)
        assert fob.position_scale_inch() == 72.0
        assert fob.measurement_rate_hz() == 60.0
        assert fob.group_mode_enabled() is True
        assert emu.autoconfigured
        assert fob.flock_status() == {a: {"running": True, "sensor": True} for a in (1, 2, 3)}
        assert emu.birds[3].hemisphere is Hemisphere.UPPER
        fob.sleep()
        assert fob.status().sleeping
        fob.run()
        assert not fob.status().sleeping


def test_point_in_group_mode_reads_every_bird():
    src = synthetic(3)
    emu = FlockEmulator(src, addresses=(1, 2, 3))
    with PtyEmulator(emu, speed=SPEED) as pty, FlockOfBirds.open(pty.port,
                                                                 addresses=(1, 2, 3)) as fob:
        fob.configure(output_format=OutputFormat.QUATERNION, autoconfig_wait_s=0.0)
        batch = fob.point()
    assert batch.address.tolist() == [1, 2, 3]
    want = src.sample(0.0)[0]  # the first data request is the script's t = 0
    assert np.degrees(quat.angle_between(batch.quaternion_xyzw, want)).max() < 0.05


@pytest.mark.parametrize("fmt", ["quaternion", "position/angles"])
def test_stream_recording_follows_the_device_timeline(fmt):
    src = synthetic(2)
    emu = FlockEmulator(src, addresses=(1, 2))
    with PtyEmulator(emu, speed=SPEED) as pty, FlockOfBirds.open(pty.port,
                                                                 addresses=(1, 2)) as fob:
        fob.configure(output_format=fmt, rate_hz=50, autoconfig_wait_s=0.0)
        seen = []
        rec = fob.record(duration_s=2.0, on_records=lambda b: seen.append(len(b)))
    assert sum(seen) >= 2 * 101  # a live view sees every record as it comes
    assert rec.n_frames == 101 and rec.lost_frames == 0 and rec.dropped_bytes == 0
    assert rec.duration_s == pytest.approx(2.0)
    assert rec.frame_index[0] == 0
    err = np.degrees(quat.angle_between(rec.quaternion_xyzw, truth_at(src, rec)))
    assert err.max() < 0.1  # 14-bit words
    assert (rec.position_m is not None) == ("position" in fmt)


def test_garbage_a_dropped_byte_and_a_stall_are_survived():
    src = synthetic(1)
    faults = [Fault.garbage(10, b"\x05\xff\x13\x11"), Fault.drop_byte(20, index=4),
              Fault.stall(30, 0.15)]
    emu = FlockEmulator(src, faults=faults)
    with PtyEmulator(emu, speed=SPEED) as pty, FlockOfBirds.open(pty.port,
                                                                 timeout_s=0.5) as fob:
        fob.configure(output_format="quaternion")
        rec = fob.record(duration_s=1.5, stall_timeout_s=1.0)  # slack for a busy machine
    # record 20 is destroyed: one hole; the garbage (0xff starts a false record
    # that the next phasing byte cuts short) and the broken record are counted
    assert rec.lost_frames == 1
    assert 20 not in rec.frame_index.tolist() and 21 in rec.frame_index.tolist()
    assert rec.dropped_bytes == 4 + 7
    assert rec.frame_index[-1] == 75
    # everything after the faults is on the right time
    err = np.degrees(quat.angle_between(rec.quaternion_xyzw[:, 0], truth_at(src, rec)[:, 0]))
    assert err.max() < 0.1


def test_a_long_stall_interrupts_the_recording_but_keeps_it():
    emu = FlockEmulator(synthetic(1), faults=[Fault.stall(25, 3.0)])
    with PtyEmulator(emu, speed=SPEED) as pty, FlockOfBirds.open(pty.port,
                                                                 timeout_s=0.5) as fob:
        fob.configure(output_format="quaternion")
        with pytest.raises(RecordingInterrupted, match=r"26 frames kept\).*no byte for 0.5 s") as e:
            fob.record(duration_s=2.0)
    assert isinstance(e.value.cause, TrackerTimeout)
    assert e.value.recording.n_frames == 26
    assert e.value.recording.frame_index.tolist() == list(range(26))


def test_a_stream_of_the_wrong_format_is_reported_not_waited_on():
    emu = FlockEmulator(synthetic(1))
    with PtyEmulator(emu, speed=SPEED) as pty, FlockOfBirds.open(pty.port,
                                                                 timeout_s=0.3) as fob:
        fob.set_output_format("quaternion")
        fob.send(OutputFormat.ANGLES.command)  # the device now sends 6-byte records
        with pytest.raises(RecordingInterrupted,
                           match=r"0 frames kept\): bytes arrive but no valid quaternion "
                                 r"record for 0.3 s \(\d+ bytes dropped\): wrong baud rate"):
            fob.record(duration_s=5.0)


def test_a_device_that_stops_answering_is_reported():
    emu = FlockEmulator(synthetic(1), faults=[Fault.silence(0)])
    with PtyEmulator(emu, speed=SPEED) as pty, FlockOfBirds.open(pty.port,
                                                                 timeout_s=0.2) as fob:
        fob.configure(output_format="quaternion")
        fob.point()  # record 0 comes, then the device goes quiet
        with pytest.raises(TrackerTimeout, match=r"no answer to EXAMINE VALUE parameter 0 "
                                                 r"within 0.2 s: expected 2 byte\(s\), got 0"):
            fob.status()


def test_an_unplugged_port_interrupts_the_recording_but_keeps_it():
    emu = FlockEmulator(synthetic(1), faults=[Fault.unplug(40)])
    with PtyEmulator(emu, speed=SPEED) as pty, FlockOfBirds.open(pty.port,
                                                                 timeout_s=0.5) as fob:
        fob.configure(output_format="quaternion")
        with pytest.raises(RecordingInterrupted, match="failed mid-recording") as e:
            fob.record(duration_s=3.0)
        assert isinstance(e.value.cause, TrackerDisconnected)
        # the cable comes out after record 40 reached the host: all 41 are kept
        assert e.value.recording.n_frames == 41
        assert e.value.recording.frame_index.tolist() == list(range(41))
        with pytest.raises(TrackerDisconnected):
            fob.status()


def test_point_to_one_bird_of_a_flock_without_group_mode():
    src = synthetic(2)
    emu = FlockEmulator(src, addresses=(1, 2))
    with PtyEmulator(emu, speed=SPEED) as pty, FlockOfBirds.open(pty.port,
                                                                 addresses=(1, 2)) as fob:
        fob.set_output_format("quaternion")
        batch = fob.point(address=2)
    assert batch.address is None and len(batch) == 1
    assert np.degrees(quat.angle_between(batch.quaternion_xyzw[0], src.sample(0.0)[0][1])) < 0.05


def test_a_pyserial_url_without_a_bird_times_out_clearly():
    # loop:// echoes what is sent: the command bytes carry no phasing bit, so the
    # parser drops them and the driver reports that no record came.
    with FlockOfBirds.open("loop://", timeout_s=0.1) as fob:
        fob.set_output_format("quaternion")
        with pytest.raises(TrackerTimeout, match=r"no answer to POINT within 0.1 s: expected "
                                                 r"8 byte\(s\), got 1 \(b'B'\)"):
            fob.point()


def test_opening_a_missing_port_is_reported():
    with pytest.raises(TrackerDisconnected, match="cannot open tracker port '/dev/no-such-tty'"):
        FlockOfBirds.open("/dev/no-such-tty")


def test_driver_checks_its_arguments():
    emu = FlockEmulator(synthetic(1))
    with PtyEmulator(emu, speed=SPEED) as pty, FlockOfBirds.open(pty.port) as fob:
        with pytest.raises(ValueError, match="standalone bird has no FBB address 3"):
            fob.status(address=3)
        with pytest.raises(ValueError, match="full scale of 36 or 72 inches, got 50"):
            fob.set_position_scale_inch(50)
        with pytest.raises(ValueError, match="positive duration_s"):
            fob.record(duration_s=0)
    with pytest.raises(ValueError, match=r"distinct FBB addresses in 1..14, got \[1, 1\]"):
        FlockOfBirds(None, addresses=(1, 1))
