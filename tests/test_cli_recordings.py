"""Every command reads a recording the same lenient way: an unusable frame is skipped and reported, the
command goes on; no usable teach frame is bad input (exit 2) for locate, plan and run alike."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from screwsight.camera import StereoRig
from screwsight.cli import EXIT_BAD_INPUT, EXIT_NOT_FOUND, EXIT_OK, main
from screwsight.recording import RecordingWriter
from screwsight.transforms import look_at_rotation, make_transform

W, H, F, BASELINE = 64, 48, 50.0, 0.12
N = 10
BAD_LINES = (4, 7, 9)  # 1-based lines of frames.jsonl given a pose that is not rigid


def _rig() -> StereoRig:
    K = np.array([[F, 0, 31.5], [0, F, 23.5], [0, 0, 1]])
    D = np.zeros(5)
    return StereoRig.from_extrinsics(K, D, K, D, make_transform(np.eye(3), [-BASELINE, 0, 0]), size=(W, H))


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    """N mono frames of noise, camera looking up 1 m below a member along x: a teach frame, then the pass."""
    path = tmp_path_factory.mktemp("cli_rec") / "good"
    rng = np.random.default_rng(5)
    R = look_at_rotation([0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
    with RecordingWriter(path, _rig()) as w:
        for i in range(N):
            img = rng.integers(0, 256, (H, W), dtype=np.uint8)
            w.write(img, img, make_transform(R, [0.02 * i, 0.0, 0.5]), stamp=float(i),
                    role="teach" if i == 0 else "pass")
    return path


def _copy(good: Path, dst: Path, edits: dict | None = None, roles: bool = True) -> Path:
    """Copy ``good``; line k of frames.jsonl becomes ``edits[k](obj)`` (a dict or a raw string)."""
    path = shutil.copytree(good, dst)
    out = []
    for k, line in enumerate((path / "frames.jsonl").read_text().splitlines(), start=1):
        o = json.loads(line)
        if not roles:
            o.pop("role")
        new = (edits or {}).get(k, lambda o: o)(o)
        out.append(new if isinstance(new, str) else json.dumps(new))
    (path / "frames.jsonl").write_text("\n".join(out) + "\n")
    return path


def _bad_pose(o: dict) -> dict:
    o["T_base_camera"][0][0] = 2.0
    return o


@pytest.fixture()
def rf(good, tmp_path) -> Path:
    """Bad poses on lines 4, 7 and 9 (frames 3, 6, 8)."""
    return _copy(good, tmp_path / "rf", {k: _bad_pose for k in BAD_LINES})


def _member_file(tmp_path: Path) -> Path:
    p = tmp_path / "member.json"
    p.write_text(json.dumps({"member": {"point": [0.0, 0.0, 1.5], "direction": [1.0, 0.0, 0.0], "width": 0.025}}))
    return p


def _skipped_lines(err: str, n: int) -> None:
    lines = [e for e in err.splitlines() if e.endswith("; frame skipped")]
    assert len(lines) == n, err


def test_locate_uses_the_teach_frame_of_a_recording_with_bad_pass_lines(rf, tmp_path, capsys):
    js = tmp_path / "l.json"
    # Noise has no member: exit 3 (not 2: the bad pass lines do not matter to locate).
    assert main(["locate", str(rf), "--json", str(js)]) == EXIT_NOT_FOUND
    _skipped_lines(capsys.readouterr().err, 3)
    r = json.loads(js.read_text())
    assert r["frame"] == 0
    assert [(s["line"], s["index"]) for s in r["skipped"]] == [(4, 3), (7, 6), (9, 8)]
    assert "T_base_camera" in r["skipped"][0]["reason"]
    # Asking for a skipped frame names why it is not there.
    assert main(["locate", str(rf), "--frame", "3"]) == EXIT_BAD_INPUT
    assert "frame 3 (line 4) was skipped" in capsys.readouterr().err


def test_plan_from_a_recording_with_bad_pass_lines(rf, tmp_path, capsys):
    out = tmp_path / "p.json"
    assert main(["plan", str(rf), "--out", str(out)]) == EXIT_NOT_FOUND
    _skipped_lines(capsys.readouterr().err, 3)
    r = json.loads(out.read_text())
    # `skipped` of a plan lists waypoints; the recording's lines are `skipped_frames`.
    assert r["status"] == "not_found" and [s["line"] for s in r["skipped_frames"]] == list(BAD_LINES)


def test_export_bag_skips_bad_lines_and_a_truncated_png(rf, tmp_path, capsys):
    png = rf / "left" / "000001.png"
    png.write_bytes(png.read_bytes()[:40])
    out = tmp_path / "x.mcap"
    assert main(["export-bag", str(rf), str(out)]) == EXIT_OK
    o, err = capsys.readouterr()
    assert o.startswith(f"wrote {N - 4} frames (4 skipped) to {out}")
    _skipped_lines(err, 3)
    assert f"frame 1 skipped: {png}: corrupt PNG" in err
    assert out.stat().st_size > 1000


def test_run_skips_not_json_and_duplicate_lines(good, tmp_path, capsys):
    rec = _copy(good, tmp_path / "r", {5: lambda o: "{oops", 6: lambda o: {**o, "index": 1}})
    out = tmp_path / "run.json"
    assert main(["run", str(rec), "--member", str(_member_file(tmp_path)), "--json", str(out)]) == EXIT_OK
    o = capsys.readouterr().out
    r = json.loads(out.read_text())
    assert [(s["line"], s["index"]) for s in r["skipped"]] == [(5, None), (6, 1)]
    assert len(r["frames"]) == N - 3
    assert "  skipped line 5: " in o and "  skipped frame 1: " in o and "None" not in o


def test_run_lists_the_truncated_last_line(good, tmp_path, capsys):
    rec = _copy(good, tmp_path / "r")
    jl = rec / "frames.jsonl"
    jl.write_bytes(jl.read_bytes()[:-25])
    out = tmp_path / "run.json"
    assert main(["run", str(rec), "--member", str(_member_file(tmp_path)), "--json", str(out)]) == EXIT_OK
    r = json.loads(out.read_text())
    assert [(s["line"], s["index"]) for s in r["skipped"]] == [(N, None)]
    assert "last line is truncated" in r["skipped"][0]["reason"]


@pytest.mark.parametrize("cmd", ["run", "locate", "plan"])
def test_no_teach_frame_is_bad_input_for_every_command(good, tmp_path, capsys, cmd):
    """B3: an empty frames.jsonl is bad input (exit 2) for run, locate and plan, with the same reason."""
    rec = _copy(good, tmp_path / "empty")
    (rec / "frames.jsonl").write_text("")
    argv = [cmd, str(rec)] + (["--out", str(tmp_path / "p.json")] if cmd == "plan" else [])
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.splitlines()
    assert err[-1] == f"screwsight {cmd}: error: {rec}/frames.jsonl: no teach frame (frames.jsonl has no frames)"


def test_run_without_roles_and_frame_0_skipped_has_no_teach_frame(good, tmp_path, capsys):
    """B2: frame 1 does not silently become the teach frame."""
    rec = _copy(good, tmp_path / "rn2", {1: _bad_pose}, roles=False)
    assert main(["run", str(rec)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.splitlines()[-1]
    assert err.startswith(f"screwsight run: error: {rec}/frames.jsonl: no teach frame (frame 0 skipped: "
                          "T_base_camera: rotation not orthonormal")


def test_export_bag_result_errors_name_the_file(good, tmp_path, capsys):
    bad = tmp_path / "bad9.json"
    bad.write_text(json.dumps({"screws": [{"views": 3}]}))
    assert main(["export-bag", str(good), str(tmp_path / "x.mcap"), "--result", str(bad)]) == EXIT_BAD_INPUT
    assert capsys.readouterr().err == f"screwsight export-bag: error: {bad}: screws[0]: screw has no position\n"
