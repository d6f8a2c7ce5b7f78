"""``screwsight info REC``: the numbers it prints, and one line + exit 2 on a broken recording."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from screwsight.camera import StereoRig
from screwsight.cli import main
from screwsight.groundtruth import GroundTruth, Member, Screw
from screwsight.recording import RecordingWriter
from screwsight.transforms import make_transform

W, H, F, BASELINE = 64, 48, 50.0, 0.12


def _rig() -> StereoRig:
    K = np.array([[F, 0, 31.5], [0, F, 23.5], [0, 0, 1]])
    D = np.array([-0.05, 0.01, 0.001, -0.002, 0.0])
    return StereoRig.from_extrinsics(K, D, K, D, make_transform(np.eye(3), [-BASELINE, 0, 0]), size=(W, H))


@pytest.fixture(scope="module")
def rec(tmp_path_factory):
    """6 mono frames: a teach frame, then a pass of 5 steps of 0.05 m along y after a 1 m climb."""
    path = tmp_path_factory.mktemp("info") / "REC"
    rng = np.random.default_rng(3)
    centres = [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]] + [[0.0, 0.05 * k, 1.0] for k in range(1, 5)]
    with RecordingWriter(path, _rig()) as w:
        for i, c in enumerate(centres):
            img = rng.integers(0, 256, (H, W), dtype=np.uint8)
            w.write(img, img, make_transform(np.eye(3), c), stamp=10.0 + 0.25 * i,
                    role="teach" if i == 0 else "pass", joints=[0.0] * 7 if i else None)
        w.write_ground_truth(GroundTruth(
            [Screw(0, [0, 0, 1.3], 0.008, member_id=1), Screw(1, [0, 0.1, 1.3], 0.008, member_id=1, visible=False)],
            [Member(1, "joist", [0, -1, 1.31], [0, 1, 1.31], 0.025, 0.019)],
            {"lighting": "night", "seed": 42},
        ))
    return path


def test_info_text(rec, capsys):
    assert main(["info", str(rec)]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    lines = {ln[:13].strip(): ln[13:] for ln in out.splitlines()}
    assert lines["frames"] == "6 (teach: frame 0, pass: 5)"
    assert lines["images"] == "64x48 px, mono"
    assert lines["left"] == "fx 50.00  fy 50.00  cx 31.50  cy 23.50 px; plumb_bob [-0.05, 0.01, 0.001, -0.002, 0]"
    assert lines["rectified"].endswith("baseline 120.00 mm")
    assert lines["camera path"] == "1.200 m"  # 1 m up, then 4 steps of 0.05 m
    assert lines["stamps"] == "10.000 .. 11.250 s (span 1.250 s)"
    assert lines["joints"] == "5 of 6 frames, 7 joints"
    assert lines["ground truth"] == "2 screws (1 visible), 1 member; scene lighting=night seed=42"


def test_info_json(rec, capsys):
    assert main(["info", str(rec), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["frames"] == 6 and s["teach_index"] == 0 and s["passes"] == 5
    assert s["roles"] == {"teach": 1, "pass": 5, "none": 0}
    assert s["image_size"] == [64, 48] and s["color"] == "mono"
    assert s["calibration"]["baseline_mm"] == pytest.approx(120.0, abs=1e-9)
    assert s["calibration"]["left"]["fx"] == 50.0 and s["calibration"]["right"]["cy"] == 23.5
    assert s["path_length_m"] == pytest.approx(1.2, abs=1e-12)
    assert s["stamps"]["span_s"] == pytest.approx(1.25, abs=1e-12)
    assert s["ground_truth"]["scene"] == {"lighting": "night", "seed": 42}
    assert s["warnings"] == []


def test_info_lists_skipped_lines(rec, tmp_path, capsys):
    """B1: a bad frames.jsonl line is skipped and listed (text and JSON), one warning each; not exit 2."""
    bad = shutil.copytree(rec, tmp_path / "R")
    lines = (bad / "frames.jsonl").read_text().splitlines()
    obj = json.loads(lines[2])
    obj["T_base_camera"][3] = [0, 0, 0, 2]
    lines[2] = json.dumps(obj)
    lines[4] = "{not json"
    (bad / "frames.jsonl").write_text("\n".join(lines) + "\n")
    assert main(["info", str(bad)]) == 0
    out, err = capsys.readouterr()
    reason = f"{bad}/frames.jsonl line 3 (frame 2): T_base_camera: last row"
    assert err.count("\n") == 2
    assert err.startswith(f"screwsight info: warning: {reason}") and "; frame skipped" in err
    assert "frames       4 (teach: frame 0, pass: 3)" in out
    skipped = [o for o in out.splitlines() if o.startswith("skipped")]
    assert len(skipped) == 2 and skipped[0].startswith(f"skipped      {reason}")
    assert skipped[1].startswith(f"skipped      {bad}/frames.jsonl line 5: not JSON")
    assert main(["info", str(bad), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert [(k["line"], k["index"]) for k in s["skipped"]] == [(3, 2), (5, None)]


def test_info_missing_recording(tmp_path, capsys):
    assert main(["info", str(tmp_path / "nothing")]) == 2
    assert capsys.readouterr().err == f"screwsight info: error: {tmp_path}/nothing: no such recording folder\n"


def test_info_truncated_last_line_warns_and_reports(rec, tmp_path, capsys):
    bad = shutil.copytree(rec, tmp_path / "R")
    data = (bad / "frames.jsonl").read_bytes()
    (bad / "frames.jsonl").write_bytes(data[:-30])
    assert main(["info", str(bad), "--json"]) == 0
    out, err = capsys.readouterr()
    s = json.loads(out)
    assert s["frames"] == 5 and len(s["warnings"]) == 1
    assert err.startswith("screwsight info: warning: ") and "line 6: last line is truncated" in err
    assert err.count("\n") == 1


def test_info_check_names_unreadable_images(rec, tmp_path, capsys):
    bad = shutil.copytree(rec, tmp_path / "R")
    png = bad / "left" / "000000.png"
    png.write_bytes(png.read_bytes()[:50])
    (bad / "right" / "000004.png").unlink()
    assert main(["info", str(bad), "--check"]) == 2
    out, err = capsys.readouterr()
    assert "checked      10 of 12 images readable" in out
    assert "images       64x48 px, mono" in out  # colour taken from a readable image
    errs = err.splitlines()
    assert len(errs) == 2
    assert errs[0].startswith(f"screwsight info: error: frame 0: {png}: corrupt PNG")
    assert errs[1] == f"screwsight info: error: frame 4: {bad}/right/000004.png: no such file"
    # Without --check only the first image is read, for the colour: its defect is a warning, the summary stands.
    assert main(["info", str(bad)]) == 0
    out, err = capsys.readouterr()
    assert "frames       6 (teach: frame 0" in out and "images       64x48 px, colour unknown" in out
    assert err.count("\n") == 1 and err.startswith(f"screwsight info: warning: frame 0: {png}: corrupt PNG")
    assert err.endswith(" (colour unknown; --check reads every image)\n")


def test_info_broken_calibration_one_line_exit_2(rec, tmp_path, capsys):
    bad = shutil.copytree(rec, tmp_path / "R")
    text = (bad / "left.yaml").read_text()
    start = text.index("camera_matrix:")
    end = text.index("distortion_model:")
    (bad / "left.yaml").write_text(text[:start] + text[end:])  # no K
    assert main(["info", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "left.yaml" in err and "camera_matrix" in err
