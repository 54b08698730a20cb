"""Atomic writes and validating reads shared by every file format here.

A write goes to a temporary file in the target's folder, is flushed to disk
and then renamed over the target, so a crash or a bad value never leaves a
half-written file in place of a good one. Nothing is pickled.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "FileFormatError",
    "read_json",
    "read_npz",
    "write_bytes_atomic",
    "write_json_atomic",
    "write_npz_atomic",
    "write_text_atomic",
]


class FileFormatError(ValueError):
    """A file that exists but is not what its reader expects."""

    def __init__(self, path: str | os.PathLike, problem: str) -> None:
        super().__init__(f"{os.fspath(path)}: {problem}")
        self.path = Path(path)
        self.problem = problem


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write `data` to `path` atomically; returns the path."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp makes the file private (0600); keep a replaced file's mode,
        # give a new one the usual 0644.
        mode = target.stat().st_mode & 0o777 if target.exists() else 0o644
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 text atomically."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: str | os.PathLike, obj: Any) -> Path:
    """Serialise `obj` to JSON first, then write it atomically.

    Serialising before touching the disk means a value JSON cannot encode
    raises without harming an existing file.
    """
    text = json.dumps(obj, indent=2, allow_nan=False) + "\n"
    return write_text_atomic(path, text)


def write_npz_atomic(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> Path:
    """Write named arrays as an uncompressed ``.npz``, atomically, no pickle."""
    for key, arr in arrays.items():
        if np.asarray(arr).dtype == object:
            raise TypeError(f"array {key!r} has dtype object; only numeric arrays are written")
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return write_bytes_atomic(path, buf.getvalue())


def read_json(path: str | os.PathLike, *, kind: str, version: int | None = None) -> dict:
    """Read a JSON object written by gesturelab, checking its kind and version.

    Parameters
    ----------
    path : path-like
    kind : str
        The expected value of the top-level ``"format"`` key.
    version : int, optional
        The newest version this reader understands; newer files are refused.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    FileFormatError
        If the file is not JSON, not an object, or of another kind or a
        newer version.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise FileFormatError(p, f"not UTF-8 text ({exc.reason})") from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FileFormatError(p, f"not valid JSON: {exc.msg} at line {exc.lineno}") from None
    if not isinstance(obj, dict):
        raise FileFormatError(p, f"expected a JSON object, got {type(obj).__name__}")
    if obj.get("format") != kind:
        raise FileFormatError(p, f"expected format {kind!r}, got {obj.get('format')!r}")
    if version is not None:
        got = obj.get("version")
        if not isinstance(got, int) or got < 1:
            raise FileFormatError(p, f"expected an integer 'version' >= 1, got {got!r}")
        if got > version:
            raise FileFormatError(
                p, f"version {got} is newer than this gesturelab reads (up to {version})"
            )
    return obj


def read_npz(path: str | os.PathLike, *, required: dict[str, int] | None = None) -> dict:
    """Read a ``.npz`` without pickle, checking required arrays and their ranks.

    Parameters
    ----------
    path : path-like
    required : dict of str to int, optional
        Array names that must be present, with their number of dimensions.

    Returns
    -------
    dict of str to ndarray
    """
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise
    except ValueError as exc:
        raise FileFormatError(p, f"not a readable .npz without pickle ({exc})") from None
    except (OSError, EOFError, zipfile.BadZipFile) as exc:
        raise FileFormatError(p, f"not a readable .npz ({exc})") from None
    for key, ndim in (required or {}).items():
        if key not in arrays:
            raise FileFormatError(p, f"array {key!r} is missing; found {sorted(arrays)}")
        if arrays[key].ndim != ndim:
            raise FileFormatError(
                p, f"array {key!r} should have {ndim} dimensions, got shape {arrays[key].shape}"
            )
    return arrays
