import os
import stat

import pytest

from screwsight import fileio
from screwsight.errors import OutputError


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
    with pytest.raises(OutputError, match="r.json: cannot write \\(disk full\\)"):
        fileio.atomic_write_json(target, {"a": 2})
    assert fileio.read_json(target) == {"a": 1}
    assert list(tmp_path.iterdir()) == [target]


def test_json_has_no_nan_tokens(tmp_path):
    """JSON has no NaN (RFC 8259): undefined figures are null, so strict readers can parse every result file."""
    import json

    import numpy as np

    p = fileio.atomic_write_json(tmp_path / "r.json", {
        "recall": float("nan"), "p95": np.float64("inf"), "errs": np.array([1.5, np.nan, -np.inf]),
        "n": np.int64(3), "ok": 0.25})

    def refuse(token):
        raise ValueError(f"non-standard token {token}")

    data = json.loads(p.read_text(), parse_constant=refuse)
    assert data == {"recall": None, "p95": None, "errs": [1.5, None, None], "n": 3, "ok": 0.25}


def test_write_errors_are_one_line_naming_the_file(tmp_path):
    blocker = tmp_path / "f.json"
    blocker.write_text("{}")
    for bad in (blocker / "x.json", tmp_path):  # under a file; onto a folder
        with pytest.raises(OutputError) as e:
            fileio.atomic_write_json(bad, {"a": 1})
        assert str(bad) in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(OutputError, match="f.json is a file, not a folder"):
        fileio.check_output_file(blocker / "sub" / "x.json")
    with pytest.raises(OutputError, match="is a folder"):
        fileio.check_output_file(tmp_path)
    with pytest.raises(OutputError, match="f.json is a file, not a folder"):
        fileio.check_output_dir(blocker / "out")
    # a good place passes and nothing is left behind
    fileio.check_output_dir(tmp_path / "a" / "b")
    fileio.check_output_dir(tmp_path)
    fileio.check_output_file(tmp_path / "c" / "x.json")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.json"] and blocker.read_text() == "{}"
