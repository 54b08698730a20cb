"""A byte-at-a-time transcription of the record parser's contract.

Plain Python, one byte per step, no numpy until a record is complete. It is the
independent implementation the tests check `RecordParser` against and the
baseline the benchmark measures it against; nothing else should call it.
"""

from __future__ import annotations

import numpy as np

from .protocol import MAX_FBB_ADDRESS, QUATERNION_NORM_SLACK, OutputFormat

__all__ = ["BytewiseParser"]


def _word(lsb: int, msb: int) -> int:
    u = ((msb & 0x7F) << 9) | ((lsb & 0x7F) << 2)
    return u - 65536 if u >= 32768 else u


class BytewiseParser:
    """Same contract as `RecordParser`; `feed` returns a list of (words, address, gap)."""

    def __init__(self, output_format: OutputFormat, *, group_mode: bool = False) -> None:
        self.output_format = output_format
        self.group_mode = group_mode
        self.record_length = output_format.n_bytes + (1 if group_mode else 0)
        self.records = 0
        self.dropped_bytes = 0
        self.rejected_records = 0
        self._partial: list[int] = []
        self._gap = 0

    def _plausible(self, rec: list[int]) -> bool:
        fmt = self.output_format
        if fmt.has_quaternion:
            off = 6 if fmt.has_position else 0
            q = [_word(rec[off + 2 * i], rec[off + 2 * i + 1]) / 32768.0 for i in range(4)]
            norm = sum(c * c for c in q) ** 0.5
            if abs(norm - 1.0) > QUATERNION_NORM_SLACK:
                return False
        return not (self.group_mode and not 1 <= rec[-1] <= MAX_FBB_ADDRESS)

    def feed(self, data: bytes) -> list[tuple[list[int], int | None, int]]:
        out = []
        for b in data:
            if b & 0x80:
                if self._partial:
                    self.dropped_bytes += len(self._partial)
                    self._gap += len(self._partial)
                self._partial = [b]
            elif not self._partial:
                self.dropped_bytes += 1
                self._gap += 1
                continue
            else:
                self._partial.append(b)
            if len(self._partial) == self.record_length:
                rec = self._partial
                self._partial = []
                if self._plausible(rec):
                    n = self.output_format.n_bytes
                    words = [_word(rec[i], rec[i + 1]) for i in range(0, n, 2)]
                    address = rec[n] if self.group_mode else None
                    out.append((words, address, self._gap))
                    self._gap = 0
                    self.records += 1
                else:
                    self.rejected_records += 1
                    self.dropped_bytes += len(rec)
                    self._gap += len(rec)
        return out

    def words_array(self, parsed: list[tuple[list[int], int | None, int]]) -> np.ndarray:
        return np.array([p[0] for p in parsed], dtype=np.int16).reshape(
            -1, self.output_format.n_words)
