"""``screwsight locate`` and ``screwsight experiment table1`` end to end on simulated recordings."""

import json

import numpy as np
import pytest

from screwsight.cli import EXIT_BAD_INPUT, EXIT_NOT_FOUND, EXIT_OK, main


@pytest.fixture(scope="session")
def sim_rec(tmp_path_factory):
    out = tmp_path_factory.mktemp("lgs") / "rec"
    assert main(["simulate", "--scene", "default", "--lighting", "A", "--teach-only", "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_locate_writes_result_and_overlay(sim_rec, tmp_path, capsys):
    js, png = tmp_path / "r.json", tmp_path / "o.png"
    rc = main(["locate", str(sim_rec), "--horizontal", "--json", str(js), "--overlay", str(png)])
    out = capsys.readouterr().out
    assert rc == EXIT_OK
    r = json.loads(js.read_text())
    assert r["status"] == "ok" and r["frame"] == 0
    assert len(r["member"]["point"]) == 3 and abs(np.linalg.norm(r["member"]["direction"]) - 1) < 1e-9
    assert np.asarray(r["segment_px"]).shape == (2, 2)
    # The default scene: joist along base x, face at z 1.5 m (ground truth).
    g = r["ground_truth"]
    assert g["angle_deg"] < 1.0 and g["lateral_m"] < 0.005 and abs(g["height_m"]) < 0.01
    assert "vs ground truth" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_locate_saturated_frame_exits_3(sim_rec, tmp_path, capsys):
    import shutil

    import cv2

    rec = tmp_path / "sat"
    shutil.copytree(sim_rec, rec)
    for side in ("left", "right"):
        for f in (rec / side).glob("*.png"):
            cv2.imwrite(str(f), np.full((480, 640, 3), 255, np.uint8))
    js = tmp_path / "r.json"
    rc = main(["locate", str(rec), "--json", str(js)])
    err = capsys.readouterr().err
    assert rc == EXIT_NOT_FOUND
    r = json.loads(js.read_text())
    assert r["status"] == "not_found" and r["member"] is None and "saturated" in r["reason"]
    assert "saturated" in err


def test_locate_bad_recording_exits_2(tmp_path, capsys):
    assert main(["locate", str(tmp_path / "nope")]) == EXIT_BAD_INPUT
    assert "nope" in capsys.readouterr().err


@pytest.mark.slow
def test_locate_bad_frame_exits_2(sim_rec, capsys):
    assert main(["locate", str(sim_rec), "--frame", "99"]) == EXIT_BAD_INPUT
    assert "99" in capsys.readouterr().err


@pytest.mark.slow
def test_table1_smoke(tmp_path, capsys):
    out = tmp_path / "t1"
    rc = main(["experiment", "table1", "--cases", "C", "--runs-scale", "0.1", "--out", str(out)])
    assert rc == 0
    csv = (out / "table1.csv").read_text().splitlines()
    assert csv[0].startswith("case,run,scene_seed") and len(csv) == 3  # one run, two methods
    md = (out / "table1.md").read_text()
    assert "| C | robust |" in md and "| C | paper |" in md and "1.8 / 0.4" in md


@pytest.mark.slow
def test_the_papers_method_hands_on_no_made_up_line(tmp_path, capsys):
    """Default scene, morning: the paper's nearest group is one edge (width 0) and its PCA line through the
    SGBM depths stands 84 deg off, nearly vertical; that is `not_found` (exit 3, reason), and ours finds the
    joist on the same pair."""
    rec = tmp_path / "rec"
    assert main(["simulate", "--scene", "default", "--lighting", "morning", "--teach-only", "--out", str(rec)]) == 0
    js = tmp_path / "p.json"
    capsys.readouterr()
    assert main(["locate", str(rec), "--method", "paper", "--json", str(js)]) == EXIT_NOT_FOUND
    r = json.loads(js.read_text())
    assert r["status"] == "not_found" and r["member"] is None and "vertical" in r["reason"]
    assert "not_found" in capsys.readouterr().err
    assert main(["locate", str(rec), "--json", str(js)]) == EXIT_OK
