"""MCAP files cut short (screwsight.bags.recover): the complete records are imported, the rest is reported.

The test files are written here, record by record, the way a C++ ``ros2 bag
record`` writer lays them out (schemas and channels in the data section,
messages in time order, loose or in chunks), from the records of a bag that
rosbags wrote (which keeps its schemas and channels in the summary only).
"""

from __future__ import annotations

import struct

import pytest

from screwsight.bags import BagError, describe_bag, import_bag
from screwsight.bags.recover import find_mcap_truncation, readable_bag_paths
from screwsight.cli import main
from screwsight.recording import Recording

from test_bags_import import make_bag

MAGIC = b"\x89MCAP0\r\n"


def _records(data: bytes, start: int = 8):
    pos = start
    while pos + 9 <= len(data):
        op, n = struct.unpack_from("<BQ", data, pos)
        yield op, data[pos + 9:pos + 9 + n]
        pos += 9 + n
        if op == 0x02:
            return


def _record(op: int, content: bytes) -> bytes:
    return struct.pack("<BQ", op, len(content)) + content


def _chunk(messages: list[bytes]) -> bytes:
    body = b"".join(_record(0x05, m) for m in messages)
    times = [struct.unpack_from("<Q", m, 6)[0] for m in messages]
    head = struct.pack("<QQQI", min(times), max(times), len(body), 0) + struct.pack("<I", 0)  # no compression
    return _record(0x06, head + struct.pack("<Q", len(body)) + body)


def recorder_mcap(src: bytes, per_chunk: int | None, in_time_order: bool = True) -> tuple[bytes, list[int]]:
    """A whole MCAP file as a recorder writes it, and the end offset of each data record after the header."""
    header = schemas = None
    schemas, channels, messages = [], [], []
    for op, content in _records(src):
        if op == 0x01:
            header = content
        elif op == 0x03:
            schemas.append(content)
        elif op == 0x04:
            channels.append(content)
        elif op == 0x06:  # rosbags' chunks are uncompressed here: their records are the messages
            n = struct.unpack_from("<I", content, 28)[0]
            messages += [c for o, c in _records(content, 28 + 4 + n + 8) if o == 0x05]
    if in_time_order:  # a recorder writes in arrival order
        messages.sort(key=lambda m: struct.unpack_from("<Q", m, 6)[0])
    out = bytearray(MAGIC + _record(0x01, header))
    ends = []
    for rec in [_record(0x03, s) for s in schemas] + [_record(0x04, c) for c in channels]:
        out += rec
        ends.append(len(out))
    groups = [messages] if per_chunk is None else [messages[i:i + per_chunk] for i in range(0, len(messages), per_chunk)]
    for g in groups:
        for rec in ([_record(0x05, m) for m in g] if per_chunk is None else [_chunk(g)]):
            out += rec
            ends.append(len(out))
    out += _record(0x0F, struct.pack("<I", 0)) + _record(0x02, struct.pack("<QQI", 0, 0, 0)) + MAGIC
    return bytes(out), ends


@pytest.fixture(scope="module")
def source_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "src"
    left_ns, _, _ = make_bag(path, n=10, drop_right=())
    return (path / "src.mcap").read_bytes(), left_ns


def _import(path, tmp_path, name="rec"):
    return import_bag(path, tmp_path / name, left_topic="/stereo/left/image_raw",
                      right_topic="/stereo/right/image_raw")


@pytest.mark.parametrize("per_chunk", [None, 12], ids=["loose messages", "chunks"])
def test_a_cut_file_imports_the_pairs_whose_records_are_complete(source_bag, tmp_path, per_chunk):
    src, left_ns = source_bag
    whole, ends = recorder_mcap(src, per_chunk)
    (tmp_path / "whole.mcap").write_bytes(whole)
    full = _import(tmp_path / "whole.mcap", tmp_path, "full")
    assert find_mcap_truncation(tmp_path / "whole.mcap") is None and full.warnings == []
    # Cut 100 bytes into the record that holds the 7th left image's message: six or fewer pairs survive.
    cut = ends[len(ends) * 2 // 3] + 100
    (tmp_path / "cut.mcap").write_bytes(whole[:cut])
    t = find_mcap_truncation(tmp_path / "cut.mcap")
    assert t.complete_bytes == ends[len(ends) * 2 // 3] and t.dropped_bytes == 100
    assert t.records == len(ends) * 2 // 3 + 1
    rep = _import(tmp_path / "cut.mcap", tmp_path)
    assert 0 < rep.frames < full.frames
    assert len(rep.warnings) == 1 and "ends before its footer" in rep.warnings[0] and "the last 100 bytes" in rep.warnings[0]
    # The pairs kept are the first ones, bit for bit as in the whole file's import.
    a, b = Recording(tmp_path / "rec"), Recording(tmp_path / "full")
    assert [f.stamp for f in a.frames] == [f.stamp for f in b.frames[:rep.frames]]
    assert (a.frames[-1].load_left() == b.frames[rep.frames - 1].load_left()).all()
    assert (tmp_path / "cut.mcap").read_bytes() == whole[:cut]  # the user's file is left as it was


def test_cut_inside_the_summary_keeps_every_message(source_bag, tmp_path):
    src, _ = source_bag
    whole, ends = recorder_mcap(src, 12)
    data_end = ends[-1]
    summary = _record(0x03, b"x" * 500)  # a summary record the cut falls into
    (tmp_path / "s.mcap").write_bytes(whole[:data_end] + _record(0x0F, struct.pack("<I", 0)) + summary[:200])
    t = find_mcap_truncation(tmp_path / "s.mcap")
    assert t.complete_bytes == data_end
    whole_rep = _import(tmp_path / "s.mcap", tmp_path)
    (tmp_path / "w.mcap").write_bytes(whole)
    assert whole_rep.frames == _import(tmp_path / "w.mcap", tmp_path, "w").frames


def test_the_recovered_copy_is_removed_after_the_read(source_bag, tmp_path):
    src, _ = source_bag
    whole, ends = recorder_mcap(src, 12)
    (tmp_path / "c.mcap").write_bytes(whole[:ends[-2] + 5])
    with readable_bag_paths([tmp_path / "c.mcap"]) as (paths, notes):
        assert paths[0] != tmp_path / "c.mcap" and paths[0].read_bytes().endswith(MAGIC) and len(notes) == 1
    assert not paths[0].exists() and not paths[0].parent.exists()


def test_not_mcap_and_broken_header(tmp_path):
    (tmp_path / "a.mcap").write_bytes(b"hello world, not a bag at all")
    assert find_mcap_truncation(tmp_path / "a.mcap") is None  # the reader names that
    (tmp_path / "b.mcap").write_bytes(MAGIC + _record(0x05, b"\0" * 30))
    with pytest.raises(BagError, match=r"b.mcap: not a readable MCAP file: its first record is not a header"):
        find_mcap_truncation(tmp_path / "b.mcap")
    (tmp_path / "c.mcap").write_bytes(MAGIC + b"\x01\x30")
    with pytest.raises(BagError, match=r"c.mcap: not a readable MCAP file: it ends inside its header"):
        find_mcap_truncation(tmp_path / "c.mcap")


def test_cli_list_and_import_name_the_cut(source_bag, tmp_path, capsys):
    src, _ = source_bag
    whole, ends = recorder_mcap(src, 12)
    (tmp_path / "c.mcap").write_bytes(whole[:ends[-2] + 5])
    assert main(["import-bag", str(tmp_path / "c.mcap"), "--list"]) == 0
    out = capsys.readouterr().out
    assert "note: " in out and "ends before its footer" in out and "/stereo/left/image_raw" in out
    assert describe_bag(tmp_path / "c.mcap").count("ends before its footer") == 1
    assert main(["import-bag", str(tmp_path / "c.mcap"), "--left-topic", "/stereo/left/image_raw",
                 "--right-topic", "/stereo/right/image_raw", "--out", str(tmp_path / "rec")]) == 0
    err = capsys.readouterr().err
    assert "warning: " in err and "c.mcap: ends before its footer" in err


def test_a_cut_file_out_of_time_order_is_one_line(source_bag, tmp_path, capsys):
    # make_bag writes topic by topic: loose and without index, rosbags reads that only in time order
    src, _ = source_bag
    whole, ends = recorder_mcap(src, None, in_time_order=False)
    (tmp_path / "u.mcap").write_bytes(whole[:ends[-3] + 5])
    assert main(["import-bag", str(tmp_path / "u.mcap"), "--left-topic", "/stereo/left/image_raw",
                 "--right-topic", "/stereo/right/image_raw", "--out", str(tmp_path / "rec")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "u.mcap: cannot read its messages: " in err and "written in time order" in err
    assert not (tmp_path / "rec").exists()
