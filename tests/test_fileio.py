import os
import stat

import pytest

from screwsight import fileio


def test_atomic_write_syncs_file_then_renames_then_syncs_folder(tmp_path, monkeypatch):
    events = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        mode = os.fstat(fd).st_mode
        events.append("fsync-dir" if stat.S_ISDIR(mode) else "fsync-file")
        real_fsync(fd)

    def replace(a, b):
        events.append("rename")
        real_replace(a, b)

    monkeypatch.setattr(fileio.os, "fsync", fsync)
    monkeypatch.setattr(fileio.os, "replace", replace)
    p = fileio.atomic_write_bytes(tmp_path / "sub" / "x.bin", b"abc")
    assert p.read_bytes() == b"abc"
    # The data must be on disk before the name points at it, and the name on disk before we return.
    assert events == ["fsync-file", "rename", "fsync-dir"]


def test_atomic_write_failure_leaves_old_file_and_no_temp(tmp_path, monkeypatch):
    target = tmp_path / "r.json"
    fileio.atomic_write_json(target, {"a": 1})

    def boom(a, b):
        raise OSError("disk full")

    monkeypatch.setattr(fileio.os, "replace", boom)
    with pytest.raises(OSError):
        fileio.atomic_write_json(target, {"a": 2})
    assert fileio.read_json(target) == {"a": 1}
    assert list(tmp_path.iterdir()) == [target]
