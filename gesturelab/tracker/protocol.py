"""Ascension Flock of Birds RS-232 protocol: command encoding and the record parser.

Pure bytes in, arrays out: nothing here knows about a serial port (the port
lives in `gesturelab.tracker.port`), so the parser is tested on plain byte
strings and the emulator speaks through the same encoders.

Facts of the wire format used here
----------------------------------
* Commands are single bytes (``'B'`` point, ``'@'`` stream, ``'V'`` ...),
  some followed by arguments (``'O' param``, ``'P' param data``, ``'L' axis
  sign``). Prefixing a command with ``0xF0 + address`` sends it to that bird on
  the Fast Bird Bus (FBB).
* A data record is a run of 16-bit words. Each word is two bytes, least
  significant first, carrying 7 data bits each: the 14 high bits of the word.
  The top bit of a byte is the *phasing bit*: set on the first byte of a
  record and on no other byte. In group mode one more byte, the bird's
  address, follows each record (top bit clear).
* Positions scale by ``full_scale_inch / 32768``, angles by ``180 / 32768``
  degrees, quaternion components by ``1 / 32768``. Angles arrive as
  (azimuth about z, elevation about y, roll about x).
* Quaternions arrive **w first**: ``(q0, q1, q2, q3) = (w, x, y, z)``. This
  module is the edge: every quaternion it returns or accepts is scalar last,
  ``(x, y, z, w)``, as everywhere else in gesturelab. They are read as the
  sensor's orientation in the transmitter's frame.
* EXAMINE VALUE answers are plain bytes (no phasing bit); words among them are
  little endian.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

__all__ = [
    "ANGLE_DEG_PER_COUNT",
    "EXAMINE_REPLY_BYTES",
    "INCH_M",
    "QUATERNION_PER_COUNT",
    "BirdStatus",
    "Command",
    "Hemisphere",
    "OutputFormat",
    "Parameter",
    "RecordBatch",
    "RecordParser",
    "angles_deg_from_quaternion",
    "change_value_command",
    "decode_words",
    "encode_record",
    "encode_words",
    "examine_value_command",
    "hemisphere_command",
    "quaternion_from_angles_deg",
    "to_bird",
]

INCH_M = 0.0254
ANGLE_DEG_PER_COUNT = 180.0 / 32768.0
QUATERNION_PER_COUNT = 1.0 / 32768.0
#: Full-scale position ranges in inches, by the POSITION SCALING word.
FULL_SCALE_INCH = {0: 36.0, 1: 72.0}
#: Highest FBB address in normal addressing mode.
MAX_FBB_ADDRESS = 14
#: Quaternions whose decoded norm is further than this from 1 are rejected
#: as corrupt: 14-bit components put honest records within about 3e-4.
QUATERNION_NORM_SLACK = 0.05


class Command:
    """Single-byte commands (the byte values, as ``bytes``)."""

    POINT = b"B"
    STREAM = b"@"
    EXAMINE_VALUE = b"O"
    CHANGE_VALUE = b"P"
    HEMISPHERE = b"L"
    RUN = b"F"
    SLEEP = b"G"
    RS232_TO_FBB = 0xF0  # plus the address, 1..14


class Parameter:
    """EXAMINE/CHANGE VALUE parameter numbers used here."""

    STATUS = 0
    SOFTWARE_REVISION = 1
    POSITION_SCALING = 3
    MEASUREMENT_RATE = 7
    ERROR_CODE = 10
    MODEL_ID = 15
    FBB_ADDRESS = 21
    HEMISPHERE = 22
    GROUP_MODE = 35
    FLOCK_STATUS = 36
    FBB_AUTOCONFIG = 50


#: Reply length in bytes of EXAMINE VALUE for the parameters above.
EXAMINE_REPLY_BYTES = {
    Parameter.STATUS: 2,
    Parameter.SOFTWARE_REVISION: 2,
    Parameter.POSITION_SCALING: 2,
    Parameter.MEASUREMENT_RATE: 2,
    Parameter.ERROR_CODE: 1,
    Parameter.MODEL_ID: 10,
    Parameter.FBB_ADDRESS: 1,
    Parameter.HEMISPHERE: 2,
    Parameter.GROUP_MODE: 1,
    Parameter.FLOCK_STATUS: 14,
}

#: Data length in bytes of CHANGE VALUE for the parameters that can be changed.
CHANGE_DATA_BYTES = {
    Parameter.POSITION_SCALING: 2,
    Parameter.MEASUREMENT_RATE: 2,
    Parameter.GROUP_MODE: 1,
    Parameter.FBB_AUTOCONFIG: 1,
}


class OutputFormat(Enum):
    """Record formats: (command byte, words, position?, angles?, quaternion?, status code)."""

    POSITION = (0x56, 3, True, False, False, 1)
    ANGLES = (0x57, 3, False, True, False, 2)
    POSITION_ANGLES = (0x59, 6, True, True, False, 4)
    QUATERNION = (0x5C, 4, False, False, True, 7)
    POSITION_QUATERNION = (0x5D, 7, True, False, True, 8)

    def __init__(self, command: int, n_words: int, position: bool, angles: bool, quaternion: bool,
                 status_code: int) -> None:
        self.command_byte = command
        self.n_words = n_words
        self.has_position = position
        self.has_angles = angles
        self.has_quaternion = quaternion
        self.status_code = status_code

    @property
    def command(self) -> bytes:
        return bytes([self.command_byte])

    @property
    def n_bytes(self) -> int:
        """Bytes in one record, without a group-mode address byte."""
        return 2 * self.n_words

    @property
    def has_orientation(self) -> bool:
        return self.has_angles or self.has_quaternion

    @classmethod
    def from_name(cls, name: str) -> OutputFormat:
        """``"position/quaternion"``, ``"QUATERNION"``, ``"position-angles"`` ..."""
        key = name.strip().upper().replace("/", "_").replace("-", "_")
        try:
            return cls[key]
        except KeyError:
            names = [f.name.lower().replace("_", "/") for f in cls]
            raise ValueError(f"unknown output format {name!r}; expected one of {names}") from None

    @classmethod
    def from_command(cls, byte: int) -> OutputFormat:
        for f in cls:
            if f.command_byte == byte:
                return f
        raise ValueError(f"byte 0x{byte:02X} is not an output format command")

    @classmethod
    def from_status_code(cls, code: int) -> OutputFormat:
        for f in cls:
            if f.status_code == code:
                return f
        raise ValueError(f"status output-mode code {code} is not a supported format")


class Hemisphere(Enum):
    """HEMISPHERE command arguments (axis byte, sign byte)."""

    FORWARD = (0x00, 0x00)
    AFT = (0x00, 0x01)
    UPPER = (0x0C, 0x01)
    LOWER = (0x0C, 0x00)
    LEFT = (0x06, 0x01)
    RIGHT = (0x06, 0x00)

    @classmethod
    def from_name(cls, name: str) -> Hemisphere:
        try:
            return cls[name.strip().upper()]
        except KeyError:
            names = [h.name.lower() for h in cls]
            raise ValueError(f"unknown hemisphere {name!r}; expected one of {names}") from None

    @classmethod
    def from_bytes(cls, axis: int, sign: int) -> Hemisphere:
        for h in cls:
            if h.value == (axis, sign):
                return h
        raise ValueError(f"hemisphere bytes (0x{axis:02X}, 0x{sign:02X}) name no hemisphere")


@dataclass(frozen=True)
class BirdStatus:
    """The BIRD STATUS word (EXAMINE VALUE parameter 0), bit by bit."""

    word: int

    def __repr__(self) -> str:
        fmt = self.output_format
        flags = [name for name, on in (("master", self.master), ("running", self.running),
                                       ("sleeping", self.sleeping), ("stream", self.stream),
                                       ("error", self.error)) if on]
        what = fmt.name.lower() if fmt is not None else "unknown format"
        return f"BirdStatus(0x{self.word:04X}: {what}, {', '.join(flags) or 'idle'})"

    @property
    def stream(self) -> bool:
        return bool(self.word & 0x0001)

    @property
    def output_format(self) -> OutputFormat | None:
        try:
            return OutputFormat.from_status_code((self.word >> 1) & 0x0F)
        except ValueError:
            return None

    @property
    def sleeping(self) -> bool:
        return bool(self.word & 0x0020)

    @property
    def running(self) -> bool:
        return bool(self.word & 0x1000)

    @property
    def error(self) -> bool:
        return bool(self.word & 0x2000)

    @property
    def initialized(self) -> bool:
        return bool(self.word & 0x4000)

    @property
    def master(self) -> bool:
        return bool(self.word & 0x8000)

    @classmethod
    def build(cls, *, output_format: OutputFormat, stream: bool = False, sleeping: bool = False,
              running: bool = True, error: bool = False, initialized: bool = True,
              master: bool = True) -> BirdStatus:
        word = (
            int(stream)
            | output_format.status_code << 1
            | int(sleeping) << 5
            | int(running) << 12
            | int(error) << 13
            | int(initialized) << 14
            | int(master) << 15
        )
        return cls(word)


# --------------------------------------------------------------------------- commands


def _check_address(address: int) -> int:
    if not isinstance(address, int | np.integer) or not 1 <= address <= MAX_FBB_ADDRESS:
        raise ValueError(f"expected an FBB address in 1..{MAX_FBB_ADDRESS}, got {address!r}")
    return int(address)


def to_bird(address: int | None, command: bytes) -> bytes:
    """Prefix `command` with RS232 TO FBB (``0xF0 + address``); ``None`` sends it as is."""
    if address is None:
        return bytes(command)
    return bytes([Command.RS232_TO_FBB + _check_address(address)]) + bytes(command)


def examine_value_command(parameter: int) -> bytes:
    """``'O' parameter``."""
    if parameter not in EXAMINE_REPLY_BYTES:
        raise ValueError(
            f"EXAMINE VALUE parameter {parameter} is not supported; expected one of "
            f"{sorted(EXAMINE_REPLY_BYTES)}"
        )
    return Command.EXAMINE_VALUE + bytes([parameter])


def change_value_command(parameter: int, value: int) -> bytes:
    """``'P' parameter data``, with a word parameter sent little endian."""
    n = CHANGE_DATA_BYTES.get(parameter)
    if n is None:
        raise ValueError(
            f"CHANGE VALUE parameter {parameter} is not supported; expected one of "
            f"{sorted(CHANGE_DATA_BYTES)}"
        )
    if not 0 <= int(value) < 256**n:
        raise ValueError(f"CHANGE VALUE data for parameter {parameter} must fit {n} byte(s), "
                         f"got {value}")
    return Command.CHANGE_VALUE + bytes([parameter]) + int(value).to_bytes(n, "little")


def hemisphere_command(hemisphere: Hemisphere | str) -> bytes:
    """``'L' axis sign``."""
    h = Hemisphere.from_name(hemisphere) if isinstance(hemisphere, str) else hemisphere
    return Command.HEMISPHERE + bytes(h.value)


# --------------------------------------------------------------------------- words


def encode_words(words: ArrayLike) -> bytes:
    """Records of 16-bit words as the bird sends them.

    Parameters
    ----------
    words : array_like of int16, shape (records, n_words) or (n_words,)
        The two low bits of each word are not sent (the wire carries 14 bits).

    Returns
    -------
    bytes
        ``records * n_words * 2`` bytes, phasing bit on each record's first.
    """
    w = np.atleast_2d(np.asarray(words, dtype=np.int16)).view(np.uint16)
    out = np.empty((*w.shape[:-1], 2 * w.shape[-1]), dtype=np.uint8)
    out[..., 0::2] = (w >> 2) & 0x7F
    out[..., 1::2] = (w >> 9) & 0x7F
    out[..., 0] |= 0x80
    return out.tobytes()


def decode_words(record_bytes: NDArray[np.uint8]) -> NDArray[np.int16]:
    """Words from records' bytes, shape (records, 2 * n_words) -> (records, n_words)."""
    b = np.asarray(record_bytes, dtype=np.uint16)
    lsb = b[..., 0::2] & 0x7F
    msb = b[..., 1::2] & 0x7F
    return ((msb << 9) | (lsb << 2)).astype(np.uint16).view(np.int16)


def _counts(values: NDArray[np.float64], per_count: float) -> NDArray[np.int16]:
    # The wire drops the two low bits, so round to the nearest multiple of 4.
    c = np.round(values / per_count / 4.0) * 4.0
    return np.clip(c, -32768, 32764).astype(np.int16)


def quaternion_from_angles_deg(angles_deg: ArrayLike) -> NDArray[np.float64]:
    """Quaternions ``(x, y, z, w)`` from bird angles (azimuth z, elevation y, roll x).

    The rotation is ``Rz(azimuth) Ry(elevation) Rx(roll)``.

    Parameters
    ----------
    angles_deg : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 4)
    """
    a = np.asarray(angles_deg, dtype=np.float64)
    flat = a.reshape(-1, 3)
    q = Rotation.from_euler("ZYX", flat, degrees=True).as_quat()
    return q.reshape(*a.shape[:-1], 4)


def angles_deg_from_quaternion(q_xyzw: ArrayLike) -> NDArray[np.float64]:
    """Inverse of `quaternion_from_angles_deg`, shape (..., 4) -> (..., 3)."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    flat = q.reshape(-1, 4)
    a = Rotation.from_quat(flat).as_euler("ZYX", degrees=True)
    return a.reshape(*q.shape[:-1], 3)


def encode_record(
    output_format: OutputFormat,
    *,
    quaternion_xyzw: ArrayLike | None = None,
    position_m: ArrayLike | None = None,
    full_scale_inch: float = 36.0,
    address: int | None = None,
) -> bytes:
    """One or more records exactly as a bird sends them.

    Parameters
    ----------
    output_format : OutputFormat
    quaternion_xyzw : array_like, shape (..., 4), optional
        Orientation, scalar last; sent w first (or as angles). Identity if
        omitted.
    position_m : array_like, shape (..., 3), optional
        Position in metres; zeros if omitted. Clipped to the full scale.
    full_scale_inch : float
        36 or 72.
    address : int or sequence of int, optional
        Appended after each record, as in group mode (one per record, or one
        for all).

    Returns
    -------
    bytes
    """
    q = np.array([0.0, 0.0, 0.0, 1.0]) if quaternion_xyzw is None else quaternion_xyzw
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    lead = q.shape[:-1]
    p = np.zeros((*lead, 3)) if position_m is None else np.asarray(position_m, dtype=np.float64)
    p = np.broadcast_to(p, (*lead, 3)) if p.ndim < 2 else np.atleast_2d(p)
    parts = []
    if output_format.has_position:
        parts.append(_counts(p / INCH_M, full_scale_inch / 32768.0))
    if output_format.has_angles:
        parts.append(_counts(angles_deg_from_quaternion(q), ANGLE_DEG_PER_COUNT))
    if output_format.has_quaternion:
        # w first on the wire; the sign is free, so send w >= 0 as the bird does.
        wxyz = np.concatenate([q[..., 3:], q[..., :3]], axis=-1)
        wxyz = np.where(wxyz[..., :1] < 0.0, -wxyz, wxyz)
        parts.append(_counts(wxyz, QUATERNION_PER_COUNT))
    words = np.concatenate(parts, axis=-1).reshape(-1, output_format.n_words)
    rec = np.frombuffer(encode_words(words), dtype=np.uint8).reshape(len(words), -1)
    if address is not None:
        addrs = [_check_address(int(a)) for a in np.atleast_1d(address)]
        addr = np.broadcast_to(np.array(addrs, dtype=np.uint8)[:, None], (len(words), 1))
        rec = np.concatenate([rec, addr], axis=1)
    return rec.tobytes()


# --------------------------------------------------------------------------- parser


@dataclass(frozen=True)
class RecordBatch:
    """Records decoded from one chunk of bytes.

    Attributes
    ----------
    output_format : OutputFormat
    words : ndarray of int16, shape (n, n_words)
        The raw words.
    quaternion_xyzw : ndarray, shape (n, 4), or None
        Scalar last (converted from the wire's w-first order); from the
        angles for ANGLES formats; None for POSITION.
    position_m : ndarray, shape (n, 3), or None
    angles_deg : ndarray, shape (n, 3), or None
        (azimuth, elevation, roll).
    address : ndarray of int, shape (n,), or None
        The group-mode address byte after each record.
    gap_bytes : ndarray of int, shape (n,)
        Bytes dropped (garbage, broken or rejected records) just before each
        record since the previous accepted one.
    """

    output_format: OutputFormat
    words: NDArray[np.int16]
    quaternion_xyzw: NDArray[np.float64] | None
    position_m: NDArray[np.float64] | None
    angles_deg: NDArray[np.float64] | None
    address: NDArray[np.int64] | None
    gap_bytes: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.words.shape[0])


def batch_from_record_bytes(
    output_format: OutputFormat,
    records: NDArray[np.uint8],
    *,
    full_scale_inch: float,
    group_mode: bool,
    gap_bytes: NDArray[np.int64],
) -> RecordBatch:
    """Decode complete records, shape (n, record_length), to a `RecordBatch`."""
    n_bytes = output_format.n_bytes
    words = decode_words(records[:, :n_bytes])
    w = words.astype(np.float64)
    i = 0
    position = angles = quaternion = None
    if output_format.has_position:
        position = w[:, 0:3] * (full_scale_inch / 32768.0 * INCH_M)
        i = 3
    if output_format.has_angles:
        angles = w[:, i:i + 3] * ANGLE_DEG_PER_COUNT
        quaternion = quaternion_from_angles_deg(angles) if len(w) else np.zeros((0, 4))
    if output_format.has_quaternion:
        wxyz = w[:, i:i + 4] * QUATERNION_PER_COUNT
        quaternion = np.concatenate([wxyz[:, 1:], wxyz[:, :1]], axis=1)  # w first -> scalar last
        norm = np.linalg.norm(quaternion, axis=1, keepdims=True)
        quaternion = quaternion / np.where(norm == 0.0, 1.0, norm)
    address = records[:, n_bytes].astype(np.int64) if group_mode else None
    gaps = np.array(gap_bytes, dtype=np.int64)
    for arr in (words, quaternion, position, angles, address, gaps):
        if arr is not None:
            arr.flags.writeable = False
    return RecordBatch(output_format, words, quaternion, position, angles, address, gaps)


def plausible(output_format: OutputFormat, records: NDArray[np.uint8], *,
              group_mode: bool) -> NDArray[np.bool_]:
    """Which complete records could be honest: quaternion norm near 1, address valid.

    A garbage byte with its top bit set followed by enough clean bytes looks
    like a record; these checks catch most such impostors.
    """
    ok = np.ones(len(records), dtype=bool)
    n_bytes = output_format.n_bytes
    if output_format.has_quaternion:
        off = 3 if output_format.has_position else 0
        words = decode_words(records[:, 2 * off:2 * off + 8]).astype(np.float64)
        norm = np.linalg.norm(words * QUATERNION_PER_COUNT, axis=1)
        ok &= np.abs(norm - 1.0) <= QUATERNION_NORM_SLACK
    if group_mode:
        addr = records[:, n_bytes]
        ok &= (addr >= 1) & (addr <= MAX_FBB_ADDRESS)
    return ok


class RecordParser:
    """Turns a byte stream into records, resynchronising on the phasing bit.

    Feed it chunks of any size as they arrive (``feed(data)``); it keeps an
    incomplete record for the next chunk. It never raises on line noise: a
    byte with the phasing bit clear where a record should start, a record cut
    short by an early phasing byte (a dropped byte), and a complete record that
    fails the plausibility checks are all dropped and counted.

    Parameters
    ----------
    output_format : OutputFormat
    full_scale_inch : float
        Position full scale, 36 or 72 inches.
    group_mode : bool
        Whether an address byte follows each record.

    Attributes
    ----------
    records : int
        Records accepted so far.
    dropped_bytes : int
        Bytes discarded so far (including those of rejected records).
    rejected_records : int
        Complete records refused by the plausibility checks.
    """

    def __init__(self, output_format: OutputFormat, *, full_scale_inch: float = 36.0,
                 group_mode: bool = False) -> None:
        if full_scale_inch not in (36.0, 72.0):
            raise ValueError(f"expected full_scale_inch 36 or 72, got {full_scale_inch!r}")
        self.output_format = output_format
        self.full_scale_inch = float(full_scale_inch)
        self.group_mode = bool(group_mode)
        self.record_length = output_format.n_bytes + (1 if group_mode else 0)
        self.records = 0
        self.dropped_bytes = 0
        self.rejected_records = 0
        self._carry = b""
        self._gap = 0  # bytes dropped since the last accepted record
        self._empty_batch: RecordBatch | None = None

    def _empty(self) -> RecordBatch:
        if self._empty_batch is None:
            self._empty_batch = batch_from_record_bytes(
                self.output_format, np.zeros((0, self.record_length), dtype=np.uint8),
                full_scale_inch=self.full_scale_inch, group_mode=self.group_mode,
                gap_bytes=np.zeros(0, dtype=np.int64))
        return self._empty_batch

    @property
    def pending_bytes(self) -> int:
        """Bytes of an incomplete record held for the next chunk."""
        return len(self._carry)

    def feed(self, data: bytes) -> RecordBatch:
        """Parse a chunk; returns the records it completed (possibly none)."""
        data = bytes(data)
        if self._carry and len(self._carry) + len(data) < self.record_length and (
                not data or max(data) < 0x80):
            # The common small read in the middle of a record: nothing to decode yet.
            self._carry += data
            return self._empty()
        buf = np.frombuffer(self._carry + data, dtype=np.uint8)
        n = len(buf)
        rl = self.record_length
        starts = np.flatnonzero(buf & 0x80)
        lead = int(starts[0]) if len(starts) else n  # bytes before any phasing byte
        nxt = np.append(starts[1:], n)
        complete = nxt - starts >= rl
        if len(starts) and not complete[-1]:
            # The last record is incomplete only because the chunk ended: keep it.
            self._carry = buf[starts[-1]:].tobytes()
            starts, nxt, complete = starts[:-1], nxt[:-1], complete[:-1]
        else:
            self._carry = b""
        rec_starts = starts[complete]
        records = buf[rec_starts[:, None] + np.arange(rl)]
        ok = np.zeros(len(starts), dtype=bool)
        ok[complete] = plausible(self.output_format, records, group_mode=self.group_mode)
        rejected = complete & ~ok
        # Bytes dropped after each start: a broken record entirely, a rejected one
        # entirely, and whatever lies between a record's end and the next start.
        dropped_after = np.where(complete, nxt - starts - rl, nxt - starts) + rl * rejected
        before = lead + np.concatenate([[0], np.cumsum(dropped_after)])  # drops before start k
        total = int(before[-1])
        accepted = np.flatnonzero(ok)
        marks = np.concatenate([[-self._gap], before[accepted]])
        gaps = np.diff(marks).astype(np.int64)
        self._gap = total - int(before[accepted[-1]]) if len(accepted) else self._gap + total
        self.dropped_bytes += total
        self.rejected_records += int(rejected.sum())
        self.records += len(accepted)
        return batch_from_record_bytes(
            self.output_format, records[ok[complete]], full_scale_inch=self.full_scale_inch,
            group_mode=self.group_mode, gap_bytes=gaps,
        )
