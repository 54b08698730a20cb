"""The Flock of Birds driver over pyserial: the only module that imports serial.

`FlockOfBirds` sends commands built by `gesturelab.tracker.protocol`, reads
answers with a timeout, and records streams through `RecordParser` and
`FrameAssembler`. Problems are reported as `TrackerError` subclasses with a
message that says what was asked and what happened:

* `TrackerTimeout`: the device did not answer in time (wrong baud rate,
  switched off, asleep, or stopped answering);
* `TrackerDisconnected`: the port itself failed (cable or adapter unplugged);
* `RecordingInterrupted`: either of those during `record`; its `recording`
  attribute holds every frame received before the fault.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Sequence

import serial

from .protocol import (
    EXAMINE_REPLY_BYTES,
    FULL_SCALE_INCH,
    MAX_FBB_ADDRESS,
    BirdStatus,
    Command,
    Hemisphere,
    OutputFormat,
    Parameter,
    RecordBatch,
    RecordParser,
    change_value_command,
    examine_value_command,
    hemisphere_command,
    to_bird,
)
from .recording import FrameAssembler, Recording

try:  # POSIX ports raise termios.error, which is not an OSError, on a dead line
    import termios

    _PORT_ERRORS: tuple[type[BaseException], ...] = (serial.SerialException, OSError,
                                                     termios.error)
except ImportError:  # pragma: no cover - Windows
    _PORT_ERRORS = (serial.SerialException, OSError)

__all__ = [
    "FlockOfBirds",
    "RecordingInterrupted",
    "TrackerDisconnected",
    "TrackerError",
    "TrackerTimeout",
]


class TrackerError(RuntimeError):
    """Something went wrong talking to the tracker."""


class TrackerTimeout(TrackerError):
    """The tracker did not answer within the timeout."""


class TrackerDisconnected(TrackerError):
    """The serial port failed (unplugged cable or adapter, port closed)."""


class RecordingInterrupted(TrackerError):
    """A recording stopped on a fault; `recording` keeps what arrived before it."""

    def __init__(self, message: str, recording: Recording, cause: TrackerError) -> None:
        super().__init__(message)
        self.recording = recording
        self.cause = cause


class FlockOfBirds:
    """One standalone bird, or a flock on the Fast Bird Bus, behind one serial port.

    Parameters
    ----------
    port : serial.Serial
        An open port (see `open` to make one from a device path or URL).
    addresses : sequence of int, optional
        FBB addresses of the birds to use, master first. Omit for a single
        standalone bird (commands are then sent without an address prefix).
    timeout_s : float
        How long to wait for an answer before `TrackerTimeout`.
    """

    def __init__(
        self,
        port: serial.SerialBase,
        *,
        addresses: Sequence[int] | None = None,
        timeout_s: float = 0.5,
    ) -> None:
        if addresses is not None:
            addresses = tuple(int(a) for a in addresses)
            bad = [a for a in addresses if not 1 <= a <= MAX_FBB_ADDRESS]
            if not addresses or bad or len(set(addresses)) != len(addresses):
                raise ValueError(
                    f"expected distinct FBB addresses in 1..{MAX_FBB_ADDRESS}, "
                    f"got {list(addresses)}"
                )
        if not timeout_s > 0:
            raise ValueError(f"expected a positive timeout_s, got {timeout_s!r}")
        self.port = port
        self.addresses = addresses
        self.timeout_s = float(timeout_s)
        self._set_timeout(self.timeout_s)
        self.output_format = OutputFormat.POSITION_ANGLES  # the device's power-on format
        self.full_scale_inch = 36.0
        self.group_mode = False

    @classmethod
    def open(
        cls,
        url: str,
        *,
        baudrate: int = 115200,
        addresses: Sequence[int] | None = None,
        timeout_s: float = 0.5,
    ) -> FlockOfBirds:
        """Open a device path (``/dev/ttyUSB0``, ``COM3``) or pyserial URL (``loop://``).

        RTS is held low: on the Flock, RTS high holds the bird in reset.
        """
        try:
            port = serial.serial_for_url(
                url, baudrate=baudrate, timeout=timeout_s, do_not_open=True
            )
            port.rts = False
            port.open()
        except (serial.SerialException, OSError, ValueError) as exc:
            raise TrackerDisconnected(f"cannot open tracker port {url!r}: {exc}") from exc
        return cls(port, addresses=addresses, timeout_s=timeout_s)

    def close(self) -> None:
        self.port.close()

    def __enter__(self) -> FlockOfBirds:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def birds(self) -> tuple[int, ...]:
        """Addresses of the birds in use (``(1,)`` for a standalone bird)."""
        return self.addresses if self.addresses is not None else (1,)

    # -- raw I/O ---------------------------------------------------------------

    def _prefix(self, address: int | None, command: bytes) -> bytes:
        if address is None or self.addresses is None:
            if address not in (None, 1) and self.addresses is None:
                raise ValueError(
                    f"a standalone bird has no FBB address {address}; pass "
                    "addresses= to FlockOfBirds for a flock"
                )
            return command
        if address not in self.addresses:
            raise ValueError(f"bird {address} is not among this flock's {list(self.addresses)}")
        return to_bird(address, command)

    def send(self, command: bytes, *, address: int | None = None) -> None:
        """Write a command, prefixed for `address` on a flock."""
        data = self._prefix(address, command)
        try:
            self.port.write(data)
            self.port.flush()
        except _PORT_ERRORS as exc:
            raise TrackerDisconnected(
                f"tracker port {self.port.port!r} failed while sending {data!r}: {exc}"
            ) from exc

    def _set_timeout(self, timeout_s: float) -> None:
        # pyserial reconfigures the port on every change; a dead port shows
        # up on the next read instead, with a clearer message.
        if self.port.timeout != timeout_s:
            with contextlib.suppress(*_PORT_ERRORS):
                self.port.timeout = timeout_s

    def _read_exactly(self, n: int, what: str) -> bytes:
        got = b""
        deadline = time.monotonic() + self.timeout_s
        self._set_timeout(self.timeout_s)
        try:
            while len(got) < n and time.monotonic() < deadline:
                got += self.port.read(n - len(got))
        except _PORT_ERRORS as exc:
            raise TrackerDisconnected(
                f"tracker port {self.port.port!r} failed while reading {what}: {exc}") from exc
        if len(got) < n:
            raise TrackerTimeout(
                f"no answer to {what} within {self.timeout_s} s: expected {n} byte(s), got "
                f"{len(got)} ({got!r}); is the bird on, awake, at this baud rate?")
        return got

    def _discard_input(self) -> None:
        try:
            self.port.reset_input_buffer()
        except _PORT_ERRORS as exc:
            raise TrackerDisconnected(f"tracker port {self.port.port!r} failed: {exc}") from exc

    # -- EXAMINE / CHANGE VALUE --------------------------------------------------

    def examine(self, parameter: int, *, address: int | None = None) -> bytes:
        """EXAMINE VALUE: the parameter's raw bytes."""
        self._discard_input()
        self.send(examine_value_command(parameter), address=address)
        who = "" if address is None else f" of bird {address}"
        return self._read_exactly(
            EXAMINE_REPLY_BYTES[parameter], f"EXAMINE VALUE parameter {parameter}{who}"
        )

    def change(self, parameter: int, value: int, *, address: int | None = None) -> None:
        """CHANGE VALUE (no answer is sent)."""
        self.send(change_value_command(parameter, value), address=address)

    def status(self, *, address: int | None = None) -> BirdStatus:
        return BirdStatus(int.from_bytes(self.examine(Parameter.STATUS, address=address), "little"))

    def model_id(self, *, address: int | None = None) -> str:
        return self.examine(Parameter.MODEL_ID, address=address).decode("ascii", "replace").strip()

    def software_revision(self, *, address: int | None = None) -> tuple[int, int]:
        raw = self.examine(Parameter.SOFTWARE_REVISION, address=address)
        return raw[0], raw[1]

    def error_code(self, *, address: int | None = None) -> int:
        return self.examine(Parameter.ERROR_CODE, address=address)[0]

    def position_scale_inch(self, *, address: int | None = None) -> float:
        word = int.from_bytes(self.examine(Parameter.POSITION_SCALING, address=address), "little")
        if word not in FULL_SCALE_INCH:
            raise TrackerError(f"position scaling word {word} is neither 0 (36 in) nor 1 (72 in)")
        self.full_scale_inch = FULL_SCALE_INCH[word]
        return self.full_scale_inch

    def set_position_scale_inch(
        self, full_scale_inch: float, *, address: int | None = None
    ) -> None:
        words = {v: k for k, v in FULL_SCALE_INCH.items()}
        if float(full_scale_inch) not in words:
            raise ValueError(
                f"expected a position full scale of 36 or 72 inches, got {full_scale_inch!r}"
            )
        targets = (
            [address]
            if address is not None
            else ([None] if self.addresses is None else list(self.addresses))
        )
        for a in targets:
            self.change(Parameter.POSITION_SCALING, words[float(full_scale_inch)], address=a)
        self.full_scale_inch = float(full_scale_inch)

    def measurement_rate_hz(self, *, address: int | None = None) -> float:
        raw = self.examine(Parameter.MEASUREMENT_RATE, address=address)
        return int.from_bytes(raw, "little") / 256.0

    def set_measurement_rate_hz(self, rate_hz: float) -> None:
        if not 0 < rate_hz < 256:
            raise ValueError(f"expected a measurement rate in (0, 256) Hz, got {rate_hz!r}")
        self.change(Parameter.MEASUREMENT_RATE, round(rate_hz * 256))

    def group_mode_enabled(self) -> bool:
        self.group_mode = bool(self.examine(Parameter.GROUP_MODE)[0])
        return self.group_mode

    def flock_status(self) -> dict[int, dict[str, bool]]:
        """FLOCK SYSTEM STATUS: for each address that answers, whether it runs and has a sensor."""
        raw = self.examine(Parameter.FLOCK_STATUS)
        return {
            a: {"running": bool(b & 0x40), "sensor": bool(b & 0x20)}
            for a, b in enumerate(raw, start=1)
            if b & 0x80
        }

    def auto_configure(self, n_birds: int, *, wait_s: float = 0.35) -> None:
        """FBB AUTO-CONFIGURATION for one transmitter and `n_birds` sensors (sent to the master).

        A flock needs it after power-on before its birds act together. The
        device wants quiet of about 300 ms before and after; `wait_s` is
        spent on each side (0 is fine for the emulator).
        """
        if not 1 <= int(n_birds) <= MAX_FBB_ADDRESS:
            raise ValueError(f"expected 1..{MAX_FBB_ADDRESS} birds, got {n_birds!r}")
        time.sleep(wait_s)
        self.change(Parameter.FBB_AUTOCONFIG, int(n_birds))
        time.sleep(wait_s)

    def set_group_mode(self, enabled: bool) -> None:
        """Group mode (sent to the master): one POINT or STREAM gets every bird's record."""
        self.change(Parameter.GROUP_MODE, int(bool(enabled)))
        self.group_mode = bool(enabled)

    # -- other commands -----------------------------------------------------------

    def set_output_format(
        self, output_format: OutputFormat | str, *, address: int | None = None
    ) -> None:
        """Select the record format, for one bird or (by default) all of them."""
        fmt = (
            OutputFormat.from_name(output_format)
            if isinstance(output_format, str)
            else output_format
        )
        targets = (
            [address]
            if address is not None
            else ([None] if self.addresses is None else list(self.addresses))
        )
        for a in targets:
            self.send(fmt.command, address=a)
        self.output_format = fmt

    def set_hemisphere(self, hemisphere: Hemisphere | str, *, address: int | None = None) -> None:
        targets = (
            [address]
            if address is not None
            else ([None] if self.addresses is None else list(self.addresses))
        )
        for a in targets:
            self.send(hemisphere_command(hemisphere), address=a)

    def run(self) -> None:
        self.send(Command.RUN)

    def sleep(self) -> None:
        self.send(Command.SLEEP)

    def configure(
        self,
        *,
        output_format: OutputFormat | str = OutputFormat.QUATERNION,
        full_scale_inch: float = 36.0,
        rate_hz: float | None = 50.0,
        hemisphere: Hemisphere | str | None = Hemisphere.FORWARD,
        autoconfig_wait_s: float = 0.35,
    ) -> None:
        """Typical set-up: run, format, scaling, hemisphere, rate; for a flock first
        auto-configuration (see `auto_configure`, `autoconfig_wait_s`), then group mode."""
        if self.addresses is not None and len(self.addresses) > 1:
            self.auto_configure(max(self.addresses), wait_s=autoconfig_wait_s)
        self.run()
        self.set_output_format(output_format)
        self.set_position_scale_inch(full_scale_inch)
        if hemisphere is not None:
            self.set_hemisphere(hemisphere)
        if rate_hz is not None:
            self.set_measurement_rate_hz(rate_hz)
        self.set_group_mode(self.addresses is not None and len(self.addresses) > 1)
        # Read something back so a dead line shows up here, not mid-recording.
        self.status()

    # -- records ------------------------------------------------------------------

    def _parser(self) -> RecordParser:
        return RecordParser(
            self.output_format, full_scale_inch=self.full_scale_inch, group_mode=self.group_mode
        )

    def point(self, *, address: int | None = None) -> RecordBatch:
        """POINT: one record, waiting at most the timeout.

        In group mode every bird answers (`address` is then not allowed);
        otherwise the master, or the bird at `address` on a flock.
        """
        if self.group_mode and address is not None:
            raise ValueError("in group mode POINT reads every bird; do not pass an address")
        self._discard_input()
        parser = self._parser()
        want = len(self.birds) if self.group_mode else 1
        self.send(Command.POINT, address=address)
        need = parser.record_length * want
        raw = self._read_exactly(need, "POINT")
        batch = parser.feed(raw)
        if len(batch) != want:
            raise TrackerError(
                f"POINT answer {raw!r} held {len(batch)} valid record(s), expected {want}"
            )
        return batch

    def record(
        self,
        *,
        duration_s: float,
        rate_hz: float | None = None,
        stall_timeout_s: float | None = None,
        on_records: Callable[[RecordBatch], None] | None = None,
    ) -> Recording:
        """Stream for `duration_s` of device time and return the recording.

        Parameters
        ----------
        duration_s : float
            Device time to record (frames / rate), not host time.
        rate_hz : float, optional
            The measurement rate; asked of the device if omitted.
        stall_timeout_s : float, optional
            Longest silence accepted mid-stream (the driver's `timeout_s` if
            omitted).
        on_records : callable, optional
            Called with each non-empty `RecordBatch` as it arrives (for a live
            view); it should return quickly.

        Raises
        ------
        RecordingInterrupted
            On a stall, bytes without valid records, a port failure or
            Ctrl-C, with the frames received so far.
        """
        if not duration_s > 0:
            raise ValueError(f"expected a positive duration_s, got {duration_s!r}")
        rate = self.measurement_rate_hz() if rate_hz is None else float(rate_hz)
        stall = self.timeout_s if stall_timeout_s is None else float(stall_timeout_s)
        parser = self._parser()
        assembler = FrameAssembler(
            self.birds if self.group_mode else self.birds[:1],
            record_length=parser.record_length,
            group_mode=self.group_mode,
        )
        want_cycles = round(duration_s * rate) + 1

        def result() -> Recording:
            return assembler.recording(
                rate_hz=rate,
                has_position=self.output_format.has_position,
                dropped_bytes=parser.dropped_bytes,
                rejected_records=parser.rejected_records,
            )

        self._discard_input()
        self.send(Command.STREAM)
        last_byte = last_record = time.monotonic()
        self._set_timeout(min(stall, 0.05))
        try:
            while assembler.n_frames == 0 or assembler.last_cycle < want_cycles - 1:
                try:
                    data = self.port.read(max(1, self.port.in_waiting))
                except _PORT_ERRORS as exc:
                    raise TrackerDisconnected(
                        f"tracker port {self.port.port!r} failed mid-recording: {exc}"
                    ) from exc
                now = time.monotonic()
                if data:
                    last_byte = now
                    batch = parser.feed(data)
                    if assembler.add(batch):
                        last_record = now
                        if on_records is not None:
                            on_records(batch)
                if now - last_byte > stall:
                    raise TrackerTimeout(f"the tracker stopped sending: no byte for {stall} s")
                if now - last_record > stall:
                    raise TrackerTimeout(
                        f"bytes arrive but no valid {self.output_format.name.lower()} record "
                        f"for {stall} s ({parser.dropped_bytes} bytes dropped): wrong baud "
                        "rate, output format or group mode?"
                    )
        except (TrackerError, KeyboardInterrupt) as exc:
            if isinstance(exc, TrackerError):
                cause = exc
            else:
                cause = TrackerError("interrupted by the user")
                self._stop_stream()
            rec = result()
            raise RecordingInterrupted(
                f"recording stopped after {rec.duration_s:.2f} s of {duration_s} s "
                f"({rec.n_frames} frames kept): {cause}",
                rec,
                cause,
            ) from exc
        finally:
            self._set_timeout(self.timeout_s)
        self._stop_stream()
        rec = result()
        keep = rec.frame_index <= rec.frame_index[0] + want_cycles - 1
        return rec.select(0, int(keep.sum()))

    def _stop_stream(self) -> None:
        """POINT ends stream mode; its answer and any tail are discarded."""
        try:
            self.send(Command.POINT)
            time.sleep(0.01)
            while self.port.in_waiting:
                self.port.read(self.port.in_waiting)
                time.sleep(0.005)
        except (*_PORT_ERRORS, TrackerError):
            pass
