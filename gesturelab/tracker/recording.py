"""A recording: records from one or more birds placed on a common timeline.

Pure bookkeeping, no port. `FrameAssembler` takes the parser's batches and
puts each record in its measurement slot: a bird streams one record per
cycle, so a record's slot is the previous one's plus one, plus the whole
records' worth of bytes the parser dropped in between (a record destroyed by
line noise leaves a hole, not a shift). In group mode the address byte
after each record says which bird of the cycle it is.

Times come from the device's own count (slot / measurement rate), not from
when bytes reached the host, so a take recorded from an emulator running
faster than real time has the same timeline as one recorded live.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .._files import FileFormatError, read_npz, write_npz_atomic
from .protocol import RecordBatch

__all__ = ["FrameAssembler", "Recording", "read_recording"]


@dataclass(frozen=True)
class Recording:
    """Sensor samples on the device's timeline.

    Attributes
    ----------
    addresses : tuple of int
        FBB address of each bird (``(1,)`` for a standalone bird).
    rate_hz : float
        Measurement cycles per second.
    frame_index : ndarray of int, shape (frames,)
        Cycle number of each frame, increasing; gaps are lost cycles.
    quaternion_xyzw : ndarray, shape (frames, birds, 4)
        Orientations, scalar last; NaN where a bird's record was lost.
    position_m : ndarray, shape (frames, birds, 3), or None
    dropped_bytes, rejected_records : int
        The parser's counts over the recording.
    """

    addresses: tuple[int, ...]
    rate_hz: float
    frame_index: NDArray[np.int64]
    quaternion_xyzw: NDArray[np.float64]
    position_m: NDArray[np.float64] | None = None
    dropped_bytes: int = 0
    rejected_records: int = 0

    def __post_init__(self) -> None:
        n, b = len(self.frame_index), len(self.addresses)
        if np.shape(self.quaternion_xyzw) != (n, b, 4):
            raise ValueError(f"expected quaternion_xyzw of shape ({n}, {b}, 4), "
                             f"got {np.shape(self.quaternion_xyzw)}")
        if self.position_m is not None and np.shape(self.position_m) != (n, b, 3):
            raise ValueError(f"expected position_m of shape ({n}, {b}, 3), "
                             f"got {np.shape(self.position_m)}")
        if n > 1 and np.any(np.diff(self.frame_index) <= 0):
            raise ValueError("frame_index must increase strictly")
        if not self.rate_hz > 0:
            raise ValueError(f"expected a positive rate_hz, got {self.rate_hz!r}")
        for arr in (self.frame_index, self.quaternion_xyzw, self.position_m):
            if arr is not None:
                arr.flags.writeable = False

    @property
    def n_frames(self) -> int:
        return len(self.frame_index)

    @property
    def times_s(self) -> NDArray[np.float64]:
        """Seconds since the first frame, shape (frames,)."""
        if not len(self.frame_index):
            return np.zeros(0)
        return (self.frame_index - self.frame_index[0]) / self.rate_hz

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1]) if self.n_frames else 0.0

    @property
    def lost_frames(self) -> int:
        """Cycles missing entirely between the first and last frame."""
        if not self.n_frames:
            return 0
        return int(self.frame_index[-1] - self.frame_index[0] + 1 - self.n_frames)

    def select(self, start: int, stop: int) -> Recording:
        """Frames ``start:stop`` (indices into the frames)."""
        pos = None if self.position_m is None else self.position_m[start:stop].copy()
        return Recording(self.addresses, self.rate_hz, self.frame_index[start:stop].copy(),
                         self.quaternion_xyzw[start:stop].copy(), pos, self.dropped_bytes,
                         self.rejected_records)

    def save(self, path: str | os.PathLike) -> Path:
        """Write as an ``.npz`` (atomically, no pickle)."""
        arrays = {
            "addresses": np.asarray(self.addresses, dtype=np.int64),
            "rate_hz": np.asarray(self.rate_hz),
            "frame_index": self.frame_index,
            "quaternion_xyzw": self.quaternion_xyzw,
            "counts": np.asarray([self.dropped_bytes, self.rejected_records], dtype=np.int64),
        }
        if self.position_m is not None:
            arrays["position_m"] = self.position_m
        return write_npz_atomic(path, arrays)


def read_recording(path: str | os.PathLike) -> Recording:
    """Read a file written by `Recording.save`, with validation."""
    a = read_npz(path, required={"addresses": 1, "rate_hz": 0, "frame_index": 1,
                                 "quaternion_xyzw": 3, "counts": 1})
    try:
        return Recording(tuple(int(x) for x in a["addresses"]), float(a["rate_hz"]),
                         a["frame_index"].astype(np.int64), a["quaternion_xyzw"],
                         a.get("position_m"), int(a["counts"][0]), int(a["counts"][1]))
    except ValueError as exc:
        raise FileFormatError(path, f"not a consistent recording ({exc})") from None


class FrameAssembler:
    """Collects parser batches into frames, one slot per bird per cycle.

    Parameters
    ----------
    addresses : sequence of int
        Birds in the order the device sends them in one cycle.
    record_length : int
        Bytes of one record on the wire (with the address byte in group mode).
    group_mode : bool
        Whether batches carry addresses.
    """

    def __init__(self, addresses: Sequence[int], *, record_length: int, group_mode: bool) -> None:
        self.addresses = tuple(int(a) for a in addresses)
        if group_mode is False and len(self.addresses) != 1:
            raise ValueError(f"without group mode one bird streams; got {self.addresses}")
        self.record_length = int(record_length)
        self.group_mode = group_mode
        self._slot = -1
        self._frames: dict[int, list] = {}
        self.unknown_addresses = 0

    def add(self, batch: RecordBatch) -> int:
        """Place a batch's records; returns how many were placed."""
        n = len(self.addresses)
        q = batch.quaternion_xyzw
        p = batch.position_m
        placed = 0
        for k in range(len(batch)):
            lost = int(np.rint(batch.gap_bytes[k] / self.record_length))
            estimate = self._slot + 1 + lost
            if self.group_mode:
                a = int(batch.address[k])
                if a not in self.addresses:
                    self.unknown_addresses += 1
                    continue
                i = self.addresses.index(a)
                first = self._slot + 1 + (i - (self._slot + 1)) % n
                slot = first + n * max(0, int(np.rint((estimate - first) / n)))
            else:
                i, slot = 0, estimate
            frame = self._frames.setdefault(slot // n, [np.full((n, 4), np.nan),
                                                        np.full((n, 3), np.nan)])
            frame[0][i] = q[k] if q is not None else np.nan
            if p is not None:
                frame[1][i] = p[k]
            self._slot = slot
            placed += 1
        return placed

    @property
    def n_frames(self) -> int:
        return len(self._frames)

    @property
    def last_cycle(self) -> int:
        """Cycle number of the latest record placed (-1 before any)."""
        return self._slot // len(self.addresses) if self._slot >= 0 else -1

    def recording(self, *, rate_hz: float, has_position: bool, dropped_bytes: int = 0,
                  rejected_records: int = 0) -> Recording:
        """Everything collected so far as a `Recording`."""
        idx = np.array(sorted(self._frames), dtype=np.int64)
        n = len(self.addresses)
        q = np.stack([self._frames[i][0] for i in idx]) if len(idx) else np.zeros((0, n, 4))
        pos = None
        if has_position:
            pos = np.stack([self._frames[i][1] for i in idx]) if len(idx) else np.zeros((0, n, 3))
        return Recording(self.addresses, float(rate_hz), idx, q, pos, dropped_bytes,
                         rejected_records)
