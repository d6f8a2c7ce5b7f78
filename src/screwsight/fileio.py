"""Atomic writes: a result file is either the old one or the whole new one."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

from .errors import OutputError, ScrewsightError

import numpy as np

__all__ = ["atomic_write_bytes", "atomic_write_text", "atomic_write_json", "to_jsonable", "read_bytes", "read_json",
           "check_output_file", "check_output_dir"]

# The process umask, read once (os.umask can only be read by setting it).
_UMASK = os.umask(0)
os.umask(_UMASK)


def _fsync_dir(folder: Path) -> None:
    """Persist a rename: the new directory entry survives a power cut only once the folder is synced."""
    fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _why(exc: OSError) -> str:
    return exc.strerror or str(exc)


def check_output_dir(path: str | os.PathLike[str]) -> Path:
    """Make sure results can be written into folder ``path``, before the work that makes them (nothing is created).

    Raises
    ------
    OutputError
        ``PATH: cannot write here (...)``: a file in the way, no permission, a read-only file system.
    """
    path = Path(path)
    _probe(path, path)
    return path


def _probe(folder: Path, named: Path) -> None:
    """Whether files can be made in ``folder`` (or in the folders a write would create); one line naming ``named``.

    Nothing is left behind: an existing folder gets a temporary file written
    and removed (a real write: ``os.access`` misses read-only mounts and
    ACLs); a missing one is not created, its nearest existing parent must be
    a folder one can create entries in.
    """
    existing = next((p for p in (folder, *folder.parents) if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise OutputError(f"{named}: cannot write here ({existing} is a file, not a folder)")
    try:
        if existing == folder:
            fd, tmp = tempfile.mkstemp(prefix=".screwsight-check.", dir=folder)
            os.close(fd)
            os.unlink(tmp)
        elif existing is not None and not os.access(existing, os.W_OK | os.X_OK):
            raise PermissionError(13, "Permission denied", str(existing))
    except OSError as exc:
        raise OutputError(f"{named}: cannot write here ({_why(exc)})") from None


def check_output_file(path: str | os.PathLike[str]) -> Path:
    """Make sure a result file can be written at ``path``, before the work (nothing is created).

    Raises
    ------
    OutputError
        ``PATH: is a folder`` or ``PATH: cannot write here (...)``.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path}: is a folder, expected a file name")
    _probe(path.parent, path)
    return path


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` via a temp file in the same folder, fsync, rename, fsync the folder.

    Raises
    ------
    OutputError
        ``PATH: cannot write (...)``, one line naming the file (the old file, if any, is untouched).
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path}: cannot write (is a folder)")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write ({_why(exc)})") from None
    try:
        # mkstemp makes the file 0600; a result file gets the usual 0666 & ~umask.
        os.fchmod(fd, 0o666 & ~_UMASK)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError):
            raise OutputError(f"{path}: cannot write ({_why(exc)})") from None
        raise
    return path


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Atomic UTF-8 text write (see :func:`atomic_write_bytes`)."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars and arrays (recursively) into plain JSON types; NaN and infinities become ``None``.

    JSON has no NaN (RFC 8259): Python's ``json`` would write the bare token
    ``NaN``, which strict readers (JavaScript, jq, Go, Rust's serde) refuse. A
    figure that is undefined (a recall with no true screw, a median of no
    value) is ``null`` in every result file.
    """
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, Path):
        return str(obj)
    return obj


def atomic_write_json(path: str | os.PathLike[str], obj: Any, indent: int | None = 2) -> Path:
    """Atomic JSON write; numpy values are converted."""
    # allow_nan=False: to_jsonable has replaced every non-finite float; any left is a bug, not a file.
    return atomic_write_text(path, json.dumps(to_jsonable(obj), indent=indent, allow_nan=False) + "\n")


def read_bytes(path: str | os.PathLike[str], error: type[ScrewsightError] = ScrewsightError) -> bytes:
    """A file's bytes; a missing or unreadable file is one ``error`` line naming it.

    Raises
    ------
    error
        ``PATH: no such file`` or ``PATH: cannot read (...)``.
    """
    path = Path(path)
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None


def read_json(path: str | os.PathLike[str], error: type[ScrewsightError] = ScrewsightError) -> Any:
    """Parse a JSON file; any failure is one ``error`` line naming the file (and the line).

    Raises
    ------
    error
        ``PATH: no such file``, ``PATH: cannot read (...)`` or
        ``PATH: not JSON (MSG at line L column C)``.
    """
    path = Path(path)
    try:
        text = read_bytes(path, error).decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"{path}: cannot read (not UTF-8)") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{path}: not JSON ({exc.msg} at line {exc.lineno} column {exc.colno})") from None
