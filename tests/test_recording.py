"""Recording format 1: writer -> reader round trips, lazy images, every bad input, a killed recorder."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from screwsight.camera import StereoRig
from screwsight.errors import ImageError, RecordingError, ScrewsightError
from screwsight.groundtruth import GroundTruth, Member, Screw
from screwsight.recording import REQUIRED_KEYS, Frame, Recording, RecordingWriter
from screwsight.transforms import look_at_rotation, make_transform, rotation_about

W, H = 64, 48
BASELINE = 0.12


def tiny_rig() -> StereoRig:
    """64x48 px, f = 50 px, 120 mm baseline, mild plumb_bob distortion."""
    K = np.array([[50.0, 0, 31.5], [0, 50.0, 23.5], [0, 0, 1]])
    D = np.array([-0.05, 0.01, 0.0, 0.0, 0.0])
    T_right_left = make_transform(np.eye(3), [-BASELINE, 0.0, 0.0])
    return StereoRig.from_extrinsics(K, D, K, D, T_right_left, size=(W, H))


def poses(n: int) -> list[np.ndarray]:
    """Camera looking up (+z of base), moving 0.3 m along x and 0.4 m along y per frame: 0.5 m steps."""
    R = look_at_rotation([0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
    return [make_transform(rotation_about([0, 0, 1], 0.1 * i) @ R, [0.3 * i, 0.4 * i, 1.0]) for i in range(n)]


def images(n: int, rgb: bool = True, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    shape = (H, W, 3) if rgb else (H, W)
    return [tuple(rng.integers(0, 256, (2, *shape), dtype=np.uint8)) for _ in range(n)]


def ground_truth() -> GroundTruth:
    m = Member(3, "joist", [0.0, -1.0, 2.0], [0.0, 1.0, 2.0], 0.025, 0.019)
    s = [Screw(i, [0.0, -0.9 + 0.11 * i, 1.9905], 0.008, member_id=3, axis=[0, 0, -1.0], finish="zinc")
         for i in range(5)]
    return GroundTruth(s, [m], {"lighting": "morning", "seed": 11})


N = 5


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """A recording of N RGB frames (teach + passes, joints, ground truth) and what was written."""
    path = tmp_path_factory.mktemp("rec") / "REC"
    rig = tiny_rig()
    imgs, Ts = images(N), poses(N)
    with RecordingWriter(path, rig) as w:
        for i in range(N):
            w.write(imgs[i][0], imgs[i][1], Ts[i], stamp=100.0 + 0.5 * i,
                    role="teach" if i == 0 else "pass", joints=[0.1 * i, -0.2, 0.3, 0.0, 1.0, 0.5, -1.5])
        w.write_ground_truth(ground_truth())
    return path, rig, imgs, Ts


def copy_rec(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


# ---------------------------------------------------------------- round trip


def test_round_trip(written):
    path, rig, imgs, Ts = written
    rec = Recording(path)
    assert rec.warnings == []
    assert len(rec) == N and [f.index for f in rec] == list(range(N))
    # The calibration files are exact; T_right_left is re-derived from R and P, so to rounding.
    assert rec.rig.left == rig.left and rec.rig.right == rig.right
    np.testing.assert_allclose(rec.rig.T_right_left, rig.T_right_left, atol=1e-12)
    assert rec.rig.baseline_m == pytest.approx(BASELINE, abs=1e-12)
    assert rec.image_size == (W, H)
    for i, f in enumerate(rec):
        assert f is rec[i]
        left, right = f.load_left(), f.load_right()
        assert left.dtype == np.uint8 and left.shape == (H, W, 3)
        np.testing.assert_array_equal(left, imgs[i][0])  # RGB order and every value kept
        np.testing.assert_array_equal(right, imgs[i][1])
        np.testing.assert_array_equal(f.T_base_camera, Ts[i])  # bit for bit
        assert f.stamp == 100.0 + 0.5 * i
        assert f.left == f"left/{i:06d}.png" and f.right == f"right/{i:06d}.png"
        assert f.joints == [0.1 * i, -0.2, 0.3, 0.0, 1.0, 0.5, -1.5]
    assert rec.teach is rec[0] and rec.teach.role == "teach"
    assert rec.passes == rec[1:] and all(f.role == "pass" for f in rec.passes)
    assert rec.ground_truth == ground_truth()
    assert rec.path_length_m() == pytest.approx(0.5 * (N - 1), abs=1e-12)
    np.testing.assert_allclose(rec.camera_centres()[:, :2], [[0.3 * i, 0.4 * i] for i in range(N)], atol=1e-15)
    assert rec.by_index(3) is rec[3]
    with pytest.raises(RecordingError, match="no frame with index 9"):
        rec.by_index(9)


def test_pngs_are_standard_rgb(written):
    """Other tools read the PNGs as the same picture (cv2 gives BGR)."""
    path, _, imgs, _ = written
    bgr = cv2.imread(str(path / "left" / "000002.png"), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(bgr[:, :, ::-1], imgs[2][0])


def test_mono_and_no_roles(tmp_path):
    imgs, Ts = images(3, rgb=False, seed=1), poses(3)
    with RecordingWriter(tmp_path / "R", tiny_rig()) as w:
        frames = [w.write(l, r, T, stamp=float(i)) for i, ((l, r), T) in enumerate(zip(imgs, Ts, strict=True))]
    # The writer's frames read their own images back.
    np.testing.assert_array_equal(frames[1].load_right(), imgs[1][1])
    rec = Recording(tmp_path / "R")
    assert rec.ground_truth is None
    assert all(f.role is None and f.joints is None for f in rec)
    assert rec.teach is rec[0] and rec.passes == rec[1:]  # spec: frame 0 teaches without roles
    left = rec[2].load_left()
    assert left.shape == (H, W) and left.dtype == np.uint8
    np.testing.assert_array_equal(left, imgs[2][0])
    assert "role" not in json.loads((tmp_path / "R" / "frames.jsonl").read_text().splitlines()[0])


def test_writer_default_stamp_is_wall_clock(tmp_path):
    (l, r), T = images(1)[0], poses(1)[0]
    t0 = time.time()
    with RecordingWriter(tmp_path / "R", tiny_rig()) as w:
        f = w.write(l, r, T)
    assert t0 <= f.stamp <= time.time()


def test_frame_equality_and_dict():
    T = poses(2)[1]
    a = Frame(4, 1.5, "left/a.png", "right/a.png", T, "pass", [0.0], extra={"exposure_s": 0.01})
    b = Frame(4, 1.5, "left/a.png", "right/a.png", T.copy(), "pass", [0.0], extra={"exposure_s": 0.01})
    assert a == b
    assert a.to_dict()["exposure_s"] == 0.01
    b.T_base_camera[0, 3] += 1e-9
    assert a != b
    with pytest.raises(RecordingError, match="frame 4: not attached"):
        a.load_left()


# ---------------------------------------------------------------- lazy images


def test_images_read_only_on_demand(written, tmp_path, monkeypatch):
    path = copy_rec(written[0], tmp_path / "R")
    calls = []
    real = cv2.imdecode
    monkeypatch.setattr(cv2, "imdecode", lambda *a, **k: calls.append(1) or real(*a, **k))
    rec = Recording(path)
    assert calls == []  # opening reads no image
    (path / "right" / "000002.png").unlink()  # deleted after opening
    with pytest.raises(ImageError) as exc:
        rec[2].load_right()
    assert f"{path}/right/000002.png: no such file" == str(exc.value)
    for f in rec:  # every other image still reads
        f.load_left()
        if f.index != 2:
            f.load_right()
    assert len(calls) == 2 * N - 1


# ---------------------------------------------------------------- bad input: folder and images


def test_missing_folder_and_files(written, tmp_path):
    with pytest.raises(RecordingError, match=rf"^{tmp_path}/nope: no such recording folder$"):
        Recording(tmp_path / "nope")
    (tmp_path / "afile").write_text("x")
    with pytest.raises(RecordingError, match=r"afile: not a folder"):
        Recording(tmp_path / "afile")
    for name in ("frames.jsonl", "left.yaml", "right.yaml"):
        path = copy_rec(written[0], tmp_path / f"R_{name}")
        (path / name).unlink()
        with pytest.raises(RecordingError, match=rf"^{path}/{name}: no such file"):
            Recording(path)


def _png_bytes(img: np.ndarray) -> bytes:
    return cv2.imencode(".png", img)[1].tobytes()


@pytest.mark.parametrize(
    "damage, expected",
    [
        (lambda b: b[: len(b) // 2], r"corrupt PNG \(truncated at byte \d+ inside the 'IDAT' chunk"),
        (lambda b: b[:-12], r"corrupt PNG \(truncated at byte \d+, no IEND chunk\)"),
        (lambda b: b[:60] + bytes([b[60] ^ 0xFF]) + b[61:], r"corrupt PNG \(CRC mismatch in the 'IDAT' chunk"),
        (lambda b: b"", r"corrupt PNG \(empty file\)"),
        (lambda b: b"GIF89a" + b[6:], r"corrupt PNG \(no PNG signature\)"),
    ],
)
def test_corrupt_png_named(written, tmp_path, capfd, damage, expected):
    path = copy_rec(written[0], tmp_path / "R")
    png = path / "left" / "000003.png"
    png.write_bytes(damage(png.read_bytes()))
    rec = Recording(path)
    with pytest.raises(ImageError, match=rf"^{png}: {expected}"):
        rec[3].load_left()
    rec[3].load_right()  # the pair's other image is fine
    rec[2].load_left()
    assert capfd.readouterr().err == ""  # libpng printed nothing behind our one line


def test_image_size_differs_from_calibration(written, tmp_path):
    path = copy_rec(written[0], tmp_path / "R")
    cv2.imwrite(str(path / "left" / "000001.png"), np.zeros((60, 80, 3), np.uint8))
    with pytest.raises(ImageError) as exc:
        Recording(path)[1].load_left()
    assert str(exc.value) == f"{path}/left/000001.png: is 80x60, expected 64x48 (the calibration's size)"


def test_not_8bit_or_odd_channels(written, tmp_path):
    path = copy_rec(written[0], tmp_path / "R")
    cv2.imwrite(str(path / "left" / "000001.png"), np.zeros((H, W), np.uint16))
    cv2.imwrite(str(path / "left" / "000002.png"), np.zeros((H, W, 4), np.uint8))
    rec = Recording(path)
    with pytest.raises(ImageError, match=r"left/000001\.png: uint16 pixels, expected 8-bit"):
        rec[1].load_left()
    with pytest.raises(ImageError, match=r"left/000002\.png: 4 channels, expected mono or RGB"):
        rec[2].load_left()


# ---------------------------------------------------------------- bad input: frames.jsonl


def _with_line(written, tmp_path, lineno: int, edit) -> Path:
    """Copy the recording and replace line ``lineno`` (1-based) of frames.jsonl by ``edit(obj)``."""
    path = copy_rec(written[0], tmp_path / "R")
    jl = path / "frames.jsonl"
    lines = jl.read_text().splitlines()
    obj = json.loads(lines[lineno - 1])
    new = edit(obj)
    lines[lineno - 1] = new if isinstance(new, str) else json.dumps(new)
    jl.write_text("\n".join(lines) + "\n")
    return path


def _error(path: Path) -> str:
    """The strict reader's one-line error; the default reader skips that line and says the same."""
    with pytest.raises(RecordingError) as exc:
        Recording(path, skip_bad_frames=False)
    msg = str(exc.value)
    assert "\n" not in msg
    if (path / "frames.jsonl").exists() and not msg.startswith(f"{path}/ground_truth.json"):
        lenient = Recording(path)
        assert [s[2] for s in lenient.skipped_frames] == [msg]
        assert f"{msg}; frame skipped" in lenient.warnings
    return msg


def test_line_not_json(written, tmp_path):
    path = _with_line(written, tmp_path, 2, lambda o: json.dumps(o)[:-10] + "oops")
    assert _error(path).startswith(f"{path}/frames.jsonl line 2: not JSON")


def test_line_not_an_object(written, tmp_path):
    path = _with_line(written, tmp_path, 3, lambda o: "[1, 2, 3]")
    assert _error(path) == f"{path}/frames.jsonl line 3: expected a JSON object, got a list"


@pytest.mark.parametrize("key", REQUIRED_KEYS)
def test_missing_key(written, tmp_path, key):
    path = _with_line(written, tmp_path, 4, lambda o: {k: v for k, v in o.items() if k != key})
    # B4: the message names the frame when the line has a valid index (all but a missing index).
    frame = "" if key == "index" else " (frame 3)"
    assert _error(path) == f"{path}/frames.jsonl line 4{frame}: missing key '{key}'"


def test_null_value_named_once(written, tmp_path):
    path = _with_line(written, tmp_path, 2, lambda o: {**o, "stamp": None})
    assert _error(path) == f"{path}/frames.jsonl line 2 (frame 1): stamp is null, expected a finite number"


@pytest.mark.parametrize(
    "key, value, expected",
    [
        ("index", "3", "line 2: index is a string '3', expected an integer >= 0"),
        ("index", -1, "line 2: index is int -1"),
        ("index", True, "line 2: index is a boolean"),
        ("stamp", "noon", "line 2 (frame 1): stamp is a string 'noon'"),
        ("stamp", None, "line 2 (frame 1): stamp is null"),
        ("left", 7, "line 2 (frame 1): left is int 7"),
        ("right", "/abs/000001.png", "line 2 (frame 1): right path '/abs/000001.png' must be relative"),
        ("left", "../other/000001.png", "line 2 (frame 1): left path '../other/000001.png' must be relative"),
        ("T_base_camera", np.eye(3).tolist(), "line 2 (frame 1): T_base_camera is not a 4x4 nested list"),
        ("T_base_camera", [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, "0"], [0, 0, 0, 1]],
         "line 2 (frame 1): T_base_camera is not a 4x4 nested list"),
        ("role", "survey", "line 2 (frame 1): unknown role 'survey', expected one of teach, pass"),
        ("joints", [0.1, "a"], "line 2 (frame 1): joints is not a list of finite numbers"),
        ("joints", 0.5, "line 2 (frame 1): joints is not a list of finite numbers"),
    ],
)
def test_wrong_type(written, tmp_path, key, value, expected):
    path = _with_line(written, tmp_path, 2, lambda o: {**o, key: value})
    msg = _error(path)
    assert msg.startswith(f"{path}/frames.jsonl {expected}"), msg


def test_rotation_not_orthonormal(written, tmp_path):
    def scale(o):
        T = np.array(o["T_base_camera"])
        T[:3, :3] *= 1 + 1e-5  # 2e-5 off orthonormal, 20x the spec's 1e-6
        return {**o, "T_base_camera": T.tolist()}

    msg = _error(_with_line(written, tmp_path, 3, scale))
    assert "frames.jsonl line 3 (frame 2): T_base_camera: rotation not orthonormal" in msg


def test_rotation_within_tolerance_accepted(written, tmp_path):
    def nudge(o):
        T = np.array(o["T_base_camera"])
        T[:3, :3] *= 1 + 2e-7  # |R^T R - I| = 4e-7 < 1e-6: rounding of a real pose, accepted
        return {**o, "T_base_camera": T.tolist()}

    assert len(Recording(_with_line(written, tmp_path, 3, nudge))) == N


def test_last_row_not_0001(written, tmp_path):
    def row(o):
        T = np.array(o["T_base_camera"])
        T[3] = [0.0, 0.0, 0.001, 1.0]
        return {**o, "T_base_camera": T.tolist()}

    msg = _error(_with_line(written, tmp_path, 5, row))
    assert "frames.jsonl line 5 (frame 4): T_base_camera: last row [0.0, 0.0, 0.001, 1.0] is not [0, 0, 0, 1]" in msg


def test_reflection_rejected(written, tmp_path):
    def mirror(o):
        T = np.array(o["T_base_camera"])
        T[:3, 0] *= -1
        return {**o, "T_base_camera": T.tolist()}

    assert "line 2 (frame 1): T_base_camera: rotation has det -1" in _error(_with_line(written, tmp_path, 2, mirror))


def test_duplicate_index(written, tmp_path):
    path = _with_line(written, tmp_path, 4, lambda o: {**o, "index": 1})
    assert _error(path) == f"{path}/frames.jsonl line 4 (frame 1): index 1 duplicates line 2"


def test_cli_catches_recording_errors_as_screwsight_errors():
    assert issubclass(RecordingError, ScrewsightError) and issubclass(ImageError, ScrewsightError)


def test_bad_ground_truth_named(written, tmp_path):
    path = copy_rec(written[0], tmp_path / "R")
    d = json.loads((path / "ground_truth.json").read_text())
    d["screws"][3]["position"] = [0.0, 1.0]
    (path / "ground_truth.json").write_text(json.dumps(d))
    assert _error(path) == f"{path}/ground_truth.json: screws[3].position has 2 values, expected 3"


# ---------------------------------------------------------------- truncation and a killed recorder


def test_truncated_last_line_is_a_warning(written, tmp_path):
    path = copy_rec(written[0], tmp_path / "R")
    jl = path / "frames.jsonl"
    data = jl.read_bytes()
    last_start = data.rstrip(b"\n").rfind(b"\n") + 1
    # Every cut inside the last line (newline lost included) leaves N-1 or N frames and says so.
    for cut in range(last_start + 1, len(data) + 1, 7):
        jl.write_bytes(data[:cut])
        rec = Recording(path)
        tail = data[last_start:cut]
        complete = tail.rstrip(b"\n").endswith(b"}")
        assert len(rec) == (N if complete else N - 1), cut
        if complete:
            assert rec.warnings == []
        else:
            assert len(rec.warnings) == 1
            assert f"frames.jsonl line {N}: last line is truncated" in rec.warnings[0]
            assert f"{N - 1} frames read" in rec.warnings[0]
        for f in rec:
            f.load_left()


def test_truncated_line_not_last_is_an_error(written, tmp_path):
    path = copy_rec(written[0], tmp_path / "R")
    jl = path / "frames.jsonl"
    lines = jl.read_text().splitlines(keepends=True)
    lines[1] = lines[1][:40] + "\n"
    jl.write_text("".join(lines))
    assert _error(path).startswith(f"{path}/frames.jsonl line 2: not JSON")


def test_empty_recording_is_readable(tmp_path):
    RecordingWriter(tmp_path / "R", tiny_rig()).close()  # a recorder killed before its first frame
    rec = Recording(tmp_path / "R")
    assert len(rec) == 0 and rec.teach is None and rec.passes == []
    assert rec.warnings == [f"{tmp_path}/R/frames.jsonl: no frames"]
    assert rec.path_length_m() == 0.0


_RECORDER = textwrap.dedent(
    """
    import sys, numpy as np
    sys.path.insert(0, {tests!r})
    from test_recording import images, poses, tiny_rig
    from screwsight.recording import RecordingWriter
    w = RecordingWriter(sys.argv[1], tiny_rig())
    imgs, Ts = images(8), poses(8)
    i = 0
    while True:  # until killed
        l, r = imgs[i % 8]
        w.write(l, r, Ts[i % 8], stamp=float(i), role="pass")
        i += 1
    """
)


def test_killed_recorder_leaves_readable_recording(tmp_path):
    path = tmp_path / "R"
    proc = subprocess.Popen([sys.executable, "-c", _RECORDER.format(tests=str(Path(__file__).parent)), str(path)])
    try:
        jl = path / "frames.jsonl"
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            if jl.exists() and jl.read_bytes().count(b"\n") >= 20:
                break
            time.sleep(0.01)
        else:
            pytest.fail("the recorder did not write 20 frames in 30 s")
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    rec = Recording(path)
    n = len(rec)
    assert n >= 20
    assert [f.index for f in rec] == list(range(n))
    imgs = images(8)
    for f in rec:  # every listed frame is whole
        np.testing.assert_array_equal(f.load_left(), imgs[f.index % 8][0])
        np.testing.assert_array_equal(f.load_right(), imgs[f.index % 8][1])
    # At most the frame being written when killed is missing: no temp file was renamed
    # beyond frame n (frame n's images may exist, or be temp files).
    assert not (path / "left" / f"{n + 1:06d}.png").exists()


def test_orphan_images_of_an_unlisted_frame_are_ignored(written, tmp_path):
    path = copy_rec(written[0], tmp_path / "R")
    # Killed after the images of frame N, before its line: the recording has N frames.
    (path / "left" / f"{N:06d}.png").write_bytes((path / "left" / "000000.png").read_bytes())
    assert len(Recording(path)) == N


# ---------------------------------------------------------------- writer refusals


def test_writer_refuses_non_empty_folder_unless_overwrite(written, tmp_path):
    path = copy_rec(written[0], tmp_path / "R")
    (path / "notes.txt").write_text("keep me")
    with pytest.raises(RecordingError) as exc:
        RecordingWriter(path, tiny_rig())
    # B4: the hint names the flag of `simulate` and `import-bag`.
    assert str(exc.value) == f"{path}: folder is not empty (use --overwrite to replace the recording)"
    (l, r), T = images(1, rgb=False, seed=5)[0], poses(1)[0]
    with RecordingWriter(path, tiny_rig(), overwrite=True) as w:
        w.write(l, r, T, stamp=0.0)
    rec = Recording(path)
    assert len(rec) == 1 and rec.ground_truth is None  # the old recording is gone
    assert sorted(p.name for p in (path / "left").iterdir()) == ["000000.png"]
    assert (path / "notes.txt").read_text() == "keep me"  # what is not the recording's stays
    np.testing.assert_array_equal(rec[0].load_left(), l)


def test_writer_rejects_bad_frames(tmp_path):
    (l, r), T = images(1)[0], poses(1)[0]
    with RecordingWriter(tmp_path / "R", tiny_rig()) as w:
        with pytest.raises(ImageError, match=r"frame 0 right image: 32x48, calibration says 64x48"):
            w.write(l, r[:, :32], T)
        with pytest.raises(ImageError, match=r"frame 0 left image: float64 pixels, expected uint8"):
            w.write(l.astype(float), r, T)
        bad = T.copy()
        bad[:3, :3] *= 1.01
        with pytest.raises(ScrewsightError, match=r"frame 0: T_base_camera: rotation not orthonormal"):
            w.write(l, r, bad)
        with pytest.raises(RecordingError, match=r"frame 0: unknown role 'survey'"):
            w.write(l, r, T, role="survey")
        w.write(l, r, T, stamp=1.0)
    # Refused frames left no file and no line behind.
    assert sorted(p.name for p in (tmp_path / "R" / "left").iterdir()) == ["000000.png"]
    assert len(Recording(tmp_path / "R")) == 1
    with pytest.raises(ValueError, match="closed"):
        w.write(l, r, T)


def test_lenient_reader_skips_bad_lines_and_strict_raises(written, tmp_path):
    rec = _with_line(written, tmp_path, 2, lambda d: {k: v for k, v in d.items() if k != "T_base_camera"})
    with pytest.raises(RecordingError, match="line 2.*missing key 'T_base_camera'"):
        Recording(rec, skip_bad_frames=False)
    r = Recording(rec)  # lenient is the default
    strict = Recording(written[0])
    assert len(r.frames) == len(strict.frames) - 1
    assert [s[:2] for s in r.skipped_frames] == [(2, strict.frames[1].index)]
    assert "T_base_camera" in r.skipped_frames[0][2]
    assert strict.frames[1].index not in [f.index for f in r.frames]


@pytest.mark.slow
def test_run_skips_poseless_and_corrupt_pass_frames(tmp_path):
    """Issue 6: a pass frame without a pose and one with a corrupt PNG are skipped, listed, the map still made."""
    from screwsight.cli import main
    from screwsight.member import MemberEstimate
    from screwsight.screws.synthetic import SyntheticScrew, render_member_view, screw_positions_along
    from screwsight.sim.camera import bumblebee2_rig
    from screwsight.transforms import invert_transform

    rig = bumblebee2_rig()
    member = MemberEstimate(np.array([0.0, 0.0, 1.5]), np.array([1.0, 0.0, 0.0]), 0.025)
    truth = screw_positions_along(member, np.array([-0.11, 0.0, 0.11]))
    screws = [SyntheticScrew(p, cross_angle_rad=0.5 * i) for i, p in enumerate(truth)]
    R = look_at_rotation(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    rec = tmp_path / "rec"
    with RecordingWriter(rec, rig) as w:
        for k, s in enumerate(np.arange(-0.10, 0.101, 1 / 30)):  # 30 images per metre
            T = make_transform(R, np.array([s, 0.003, 1.2]))
            L = render_member_view(rig.left, T, member, screws, seed=k)
            Rr = render_member_view(rig.right, T @ invert_transform(rig.T_right_left), member, screws, seed=100 + k)
            w.write(L, Rr, T, stamp=float(k), role="teach" if k == 0 else "pass")
        w.write_ground_truth(GroundTruth([Screw(i, p, 0.008, member_id=1) for i, p in enumerate(truth)],
                                         [Member(1, "joist", member.point - [1, 0, 0], member.point + [1, 0, 0],
                                                 0.025, 0.019)]))
    lines = (rec / "frames.jsonl").read_text().splitlines()
    poseless, corrupt = json.loads(lines[2]), json.loads(lines[4])
    d = dict(poseless)
    del d["T_base_camera"]
    lines[2] = json.dumps(d)
    (rec / "frames.jsonl").write_text("\n".join(lines) + "\n")
    (rec / corrupt["left"]).write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    mfile = tmp_path / "member.json"
    mfile.write_text(json.dumps({"member": {"point": member.point.tolist(), "direction": [1, 0, 0], "width": 0.025}}))
    out = tmp_path / "out.json"
    assert main(["run", str(rec), "--member", str(mfile), "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    skipped = {s["index"]: s["reason"] for s in res["skipped"]}
    assert set(skipped) == {poseless["index"], corrupt["index"]}
    assert "T_base_camera" in skipped[poseless["index"]]
    assert skipped[corrupt["index"]].startswith(f"left image: {rec / corrupt['left']}: corrupt PNG")
    n_pass = len(lines) - 1
    assert len(res["frames"]) == n_pass - 2
    assert res["evaluation"]["map"]["precision"] == 1.0
    # the screws seen in the frames left still map (the one at -0.11 m is seen by >= 2 good frames too)
    assert res["evaluation"]["map"]["matched"] == len(truth)


def _bad_pose(o):
    T = np.array(o["T_base_camera"])
    T[0, 0] = 2.0
    return {**o, "T_base_camera": T.tolist()}


def _edit_lines(written, tmp_path, edits: dict, roles: bool = True) -> Path:
    """Copy the recording, drop the roles unless ``roles``, and replace line k by ``edits[k](obj)``."""
    path = copy_rec(written[0], tmp_path / "R")
    jl = path / "frames.jsonl"
    out = []
    for k, line in enumerate(jl.read_text().splitlines(), start=1):
        o = json.loads(line)
        if not roles:
            o.pop("role", None)
        new = edits[k](o) if k in edits else o
        out.append(new if isinstance(new, str) else json.dumps(new))
    jl.write_text("\n".join(out) + "\n")
    return path


def test_default_reader_skips_not_json_and_duplicate_lines(written, tmp_path):
    """B1: a line that is not JSON or repeats an index mid-file is skipped and listed, not fatal."""
    path = _edit_lines(written, tmp_path, {2: lambda o: "{oops", 3: "[1]".format, 4: lambda o: {**o, "index": 0}})
    rec = Recording(path)
    assert [f.index for f in rec] == [0, 4]
    assert [(line, idx) for line, idx, _ in rec.skipped_frames] == [(2, None), (3, None), (4, 0)]
    reasons = [r for _, _, r in rec.skipped_frames]
    assert reasons[0].startswith(f"{path}/frames.jsonl line 2: not JSON")
    assert reasons[2] == f"{path}/frames.jsonl line 4 (frame 0): index 0 duplicates line 1"
    assert rec.skipped_json()[0] == {"index": None, "line": 2, "reason": reasons[0]}
    assert rec.summary(read_first_image=False)["skipped"] == rec.skipped_json()
    assert rec.teach.index == 0 and [f.index for f in rec.passes] == [4]


def test_truncated_last_line_is_listed_as_skipped(written, tmp_path):
    """B4: the truncated last line is a skipped line too, so result files list it."""
    path = copy_rec(written[0], tmp_path / "R")
    jl = path / "frames.jsonl"
    jl.write_bytes(jl.read_bytes()[:-20])
    rec = Recording(path)
    assert len(rec) == N - 1
    assert [(line, idx) for line, idx, _ in rec.skipped_frames] == [(N, None)]
    assert "last line is truncated" in rec.skipped_frames[0][2]


def test_no_roles_skipped_frame_0_leaves_no_teach_frame(written, tmp_path):
    """B2: without roles frame 0 is the teach frame; when its line is skipped, frame 1 does not take its place."""
    path = _edit_lines(written, tmp_path, {1: _bad_pose}, roles=False)
    rec = Recording(path)
    assert rec.teach is None and [f.index for f in rec.passes] == [1, 2, 3, 4]
    assert rec.teach_problem.startswith("frame 0 skipped: T_base_camera: rotation not orthonormal")
    with pytest.raises(RecordingError) as exc:
        rec.require_teach()
    assert str(exc.value).startswith(f"{path}/frames.jsonl: no teach frame (frame 0 skipped: T_base_camera: ")
    with pytest.raises(RecordingError, match=r"frame 0 \(line 1\) was skipped: .*T_base_camera"):
        rec.by_index(0)
    # A bad line further on leaves frame 0 the teach frame.
    rec2 = Recording(_edit_lines(written, tmp_path / "b", {3: _bad_pose}, roles=False))
    assert rec2.teach.index == 0 and rec2.teach_problem is None


def test_skipped_teach_frame_with_roles_is_named(written, tmp_path):
    rec = Recording(_edit_lines(written, tmp_path, {1: _bad_pose}))
    assert rec.teach is None and rec.teach_problem.startswith("frame 0 skipped: T_base_camera")
    assert len(rec.passes) == N - 1


def test_no_teach_frame_reasons(written, tmp_path):
    RecordingWriter(tmp_path / "E", tiny_rig()).close()
    with pytest.raises(RecordingError, match=rf"^{tmp_path}/E/frames.jsonl: no teach frame \(frames.jsonl has no frames\)$"):
        Recording(tmp_path / "E").require_teach()
    rec = Recording(_edit_lines(written, tmp_path, {1: lambda o: {**o, "role": "pass"}}))
    assert rec.teach_problem == "frames.jsonl has no frame with role 'teach'"
