"""MCAP files that end before their footer: a recorder stopped before it closed the bag.

``ros2 bag record`` killed by an emergency stop, a power cut or a full disk
leaves an MCAP file without its summary and footer, and readers that start at
the footer (``rosbags`` among them) refuse the whole file. Every record
written before the cut is intact, though: an MCAP data section is a sequence
of ``opcode (uint8), length (uint64 LE), content`` records (the MCAP spec,
https://mcap.dev/spec). :func:`find_mcap_truncation` walks those records to
the last one that is complete; :func:`write_recovered_mcap` copies them and
closes the copy with a DataEnd record and a footer without summary
(``summary_start = 0``), which readers then scan from the start: what the
``mcap recover`` tool does, for the framing only (a chunk cut short is dropped
whole; its compressed content cannot be read in part).

:func:`readable_bag_paths` is what :func:`screwsight.bags.import_bag` and
:func:`screwsight.bags.describe_bag` use: bare ``.mcap`` files that are cut
short are replaced by recovered copies in a temporary folder for the time of
the read, each with a note for the report.
"""

from __future__ import annotations

import os
import shutil
import struct
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from ._common import BagError

__all__ = ["McapTruncation", "find_mcap_truncation", "write_recovered_mcap", "readable_bag_paths"]

MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_DATA_END = 0x01, 0x02, 0x0F
#: Opcodes the spec defines (0x01-0x0F); anything else where a record should start is where the data stops.
_KNOWN_OPS = range(0x01, 0x10)


@dataclass(frozen=True)
class McapTruncation:
    """Where an MCAP file's data stops being whole.

    Attributes
    ----------
    path : Path
        The file.
    size : int
        Its size, bytes.
    complete_bytes : int
        The end of the last complete record of the data section (the
        magic and the header included): what a recovered copy keeps.
    records : int
        Complete records after the header (chunks, or messages when the
        recorder wrote no chunks; schemas, channels, indexes).
    """

    path: Path
    size: int
    complete_bytes: int
    records: int

    @property
    def dropped_bytes(self) -> int:
        """Bytes after the last complete record: an unfinished record (or a summary cut short)."""
        return self.size - self.complete_bytes

    def note(self) -> str:
        """One line for the import report."""
        return (f"{self.path}: ends before its footer (the recorder stopped before closing it): read its "
                f"{self.records} complete records ({self.complete_bytes} of {self.size} bytes); "
                f"the last {self.dropped_bytes} bytes, an unfinished record, dropped")


def find_mcap_truncation(path: str | os.PathLike[str]) -> McapTruncation | None:
    """Whether the MCAP file ``path`` ends before its footer, and where its complete records end.

    Returns
    -------
    McapTruncation or None
        None for a whole file (it ends with the footer and the closing
        magic) or a file that is not MCAP (no opening magic): the reader's
        own error names that.

    Raises
    ------
    BagError
        The file starts as MCAP but its first record is not the header:
        nothing in it can be trusted.
    """
    path = Path(path)
    size = path.stat().st_size
    with path.open("rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            return None
        footer = 9 + 20 + len(MAGIC)  # opcode, length, three fields, the closing magic
        if size >= len(MAGIC) + footer:
            f.seek(size - footer)
            tail = f.read()
            if tail[0] == _OP_FOOTER and tail[-len(MAGIC):] == MAGIC:
                return None
        pos, records = len(MAGIC), -1  # the header is not counted
        complete = pos
        while pos + 9 <= size:
            f.seek(pos)
            op, length = struct.unpack("<BQ", f.read(9))
            if records < 0 and op != _OP_HEADER:
                raise BagError(f"{path}: not a readable MCAP file: its first record is not a header (opcode {op:#04x})")
            end = pos + 9 + length
            if op not in _KNOWN_OPS or op in (_OP_FOOTER, _OP_DATA_END) or end > size:
                break  # the data section ends here: garbage, the start of the summary, or a record cut short
            pos, records, complete = end, records + 1, end
        if records < 0:
            raise BagError(f"{path}: not a readable MCAP file: it ends inside its header ({size} bytes)")
    return McapTruncation(path, size, complete, records)


def write_recovered_mcap(trunc: McapTruncation, dst: str | os.PathLike[str]) -> None:
    """Copy the complete records of ``trunc.path`` to ``dst`` and close it as a valid MCAP file.

    The copy ends with a DataEnd record (data CRC 0: not computed, as the
    spec allows) and a footer with no summary, then the closing magic.
    """
    with Path(trunc.path).open("rb") as src, Path(dst).open("wb") as out:
        left = trunc.complete_bytes
        while left > 0:
            block = src.read(min(left, 1 << 20))
            if not block:  # the file shrank since it was measured
                raise BagError(f"{trunc.path}: changed while it was being read")
            out.write(block)
            left -= len(block)
        out.write(struct.pack("<BQI", _OP_DATA_END, 4, 0))
        out.write(struct.pack("<BQQQI", _OP_FOOTER, 20, 0, 0, 0))
        out.write(MAGIC)


@contextmanager
def readable_bag_paths(paths: Sequence[Path]) -> Iterator[tuple[list[Path], list[str]]]:
    """``paths`` with each bare ``.mcap`` file that ends before its footer replaced by a recovered copy.

    Yields
    ------
    paths : list of Path
        To open instead of ``paths``; the copies live in a temporary folder
        (``TMPDIR``) removed on exit.
    notes : list of str
        One :meth:`McapTruncation.note` per recovered file.

    Raises
    ------
    BagError
        A copy cannot be written (the temporary folder full or read-only).
    """
    cut = [(k, t) for k, p in enumerate(paths)
           if p.is_file() and p.suffix == ".mcap" and (t := find_mcap_truncation(p)) is not None]
    if not cut:
        yield list(paths), []
        return
    tmp = Path(tempfile.mkdtemp(prefix="screwsight-recovered-"))
    try:
        out = list(paths)
        for k, t in cut:
            out[k] = tmp / t.path.name
            try:
                write_recovered_mcap(t, out[k])
            except OSError as exc:
                raise BagError(f"{t.path}: ends before its footer, and its recovered copy cannot be written to "
                               f"{tmp} ({exc.strerror or exc}); set TMPDIR to a folder with "
                               f"{t.complete_bytes} bytes free") from None
        yield out, [t.note() for _, t in cut]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
