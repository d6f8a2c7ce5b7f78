"""import-bag on bags written here: a TF tree with static and dynamic edges at
other rates, jittered stamps, a dropped right image, compressed images, a stamp
outside the TF's range; ROS 1, rosbag2 MCAP and SQLite3; bad input."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from screwsight.bags import BagError, import_bag
from screwsight.bags._common import fmt_stamp
from screwsight.bags.images import compressed_to_msg, image_to_msg
from screwsight.bags.rosmsg import BagWriter, camera_info_msg, header, tf_message, transform_stamped
from screwsight.bags.tf import R_BODY_OPTICAL
from screwsight.camera import StereoRig
from screwsight.cli import main
from screwsight.recording import Recording
from screwsight.transforms import make_transform

NS = 1_000_000_000
T0 = 1_765_000_000 * NS  # unix-like stamps: nanosecond resolution matters
W, H = 80, 60


def T_base_link1(t):
    return make_transform(Rotation.from_rotvec([0, 0, 0.5 * t]).as_matrix(), [0.2 + 0.1 * t, 0.05, 0.4])


def T_link1_flange(t):
    return make_transform(Rotation.from_rotvec(np.array([0.6, 0.8, 0.0]) * (0.1 - 0.05 * t)).as_matrix(),
                          [0.3, 0.02 * t, 0.2])


T_FLANGE_CAMLINK = make_transform(Rotation.from_euler("y", -np.pi / 2).as_matrix(), [0.03, 0.0, 0.05])
T_CAMLINK_OPT = make_transform(R_BODY_OPTICAL, [0.0, 0.06, 0.0])


JOINTS_A = np.array([0.1, -0.5, 1.2])
JOINTS_B = np.array([0.3, 0.05, -0.2])


def expected_pose(t_ns):
    t = (t_ns - T0) / NS
    return T_base_link1(t) @ T_link1_flange(t) @ T_FLANGE_CAMLINK @ T_CAMLINK_OPT


def small_rig():
    K = np.array([[60.0, 0, 39.5], [0, 60.0, 29.5], [0, 0, 1]])
    D = np.array([-0.1, 0.01, 0.001, -0.001, 0.0])
    return StereoRig.from_extrinsics(K, D, K, 0.9 * D, make_transform(np.eye(3), [-0.12, 0, 0]), size=(W, H))


def make_bag(path, storage="mcap", *, n=10, drop_right=(5,), tf_start_s=0.05, encoding="rgb8", compressed=False,
             image_frame="camera_optical_frame", seed=0, joints=False, T_left_right_tf=None,
             dup_left=()):
    """Write a stereo bag; return (left stamps, right stamps, {stamp: (left, right)} images)."""
    rng = np.random.default_rng(seed)
    rig = small_rig()
    left_ns = [T0 + int(k * 0.1 * NS) + int(rng.integers(-3_000_000, 3_000_000)) for k in range(n)]
    right_ns = [t + int(rng.integers(-1_000_000, 1_000_000)) for t in left_ns]
    imgs = {}
    with BagWriter(path, storage) as w:
        ts = w.typestore
        statics = [
            transform_stamped(ts, T0, "flange", "camera_link", T_FLANGE_CAMLINK),
            transform_stamped(ts, T0, "camera_link", "camera_optical_frame", T_CAMLINK_OPT),
        ]
        if T_left_right_tf is not None:
            statics.append(transform_stamped(ts, T0, "camera_optical_frame", "right_optical_frame", T_left_right_tf))
        w.write("/tf_static", "tf2_msgs/msg/TFMessage", T0, tf_message(ts, statics), latched=True)
        if joints:  # 50 Hz, angles linear in time (so linear interpolation is exact)
            JS = ts.types["sensor_msgs/msg/JointState"]
            for t in np.arange(-0.05, (n + 1) * 0.1, 0.02):
                t_ns = T0 + int(round(t * NS))
                q = JOINTS_A + JOINTS_B * ((t_ns - T0) / NS)
                w.write("/joint_states", "sensor_msgs/msg/JointState", t_ns,
                        JS(header=header(ts, t_ns, ""), name=["j1", "j2", "j3"], position=q,
                           velocity=np.zeros(0), effort=np.zeros(0)))
        # base -> link1 at 100 Hz from tf_start_s, link1 -> flange at 37 Hz over the whole bag, both jittered.
        end = (n + 1) * 0.1
        tf_events = [(t, "base_link", "link1", T_base_link1) for t in np.arange(tf_start_s, end, 0.01)]
        tf_events += [(t, "link1", "flange", T_link1_flange) for t in np.arange(-0.1, end, 1 / 37)]
        for t, parent, child, f in sorted(tf_events, key=lambda e: e[0]):
            t_ns = T0 + int(round(t * NS)) + int(rng.integers(-2_000_000, 2_000_000))
            T = f((t_ns - T0) / NS)
            w.write("/tf", "tf2_msgs/msg/TFMessage", t_ns, tf_message(ts, [transform_stamped(ts, t_ns, parent, child, T)]))
        ch = {"rgb8": 3, "bgr8": 3, "mono8": 1}[encoding]
        for k, (lt, rt) in enumerate(zip(left_ns, right_ns)):
            shape = (H, W, ch) if ch == 3 else (H, W)
            pair = (rng.integers(0, 256, shape, dtype=np.uint8), rng.integers(0, 256, shape, dtype=np.uint8))
            imgs[lt] = pair
            for side, t, img, cam, fid in (("left", lt, pair[0], rig.left, image_frame),
                                           ("right", rt, pair[1], rig.right, "right_optical_frame")):
                if side == "right" and k in drop_right:
                    continue
                hdr = header(ts, t, fid)
                w.write(f"/stereo/{side}/camera_info", "sensor_msgs/msg/CameraInfo", t, camera_info_msg(ts, hdr, cam))
                if compressed:
                    w.write(f"/stereo/{side}/image_raw/compressed", "sensor_msgs/msg/CompressedImage", t,
                            compressed_to_msg(ts, hdr, img, "png"))
                elif encoding == "bgr8":
                    msg = image_to_msg(ts, hdr, img)
                    msg.encoding, msg.data = "bgr8", np.ascontiguousarray(img[..., ::-1]).reshape(-1)
                    w.write(f"/stereo/{side}/image_raw", "sensor_msgs/msg/Image", t, msg)
                else:
                    w.write(f"/stereo/{side}/image_raw", "sensor_msgs/msg/Image", t, image_to_msg(ts, hdr, img))
                if side == "left" and k in dup_left:  # a driver that re-sent a frame: same stamp, other pixels
                    w.write(f"/stereo/{side}/image_raw", "sensor_msgs/msg/Image", t + 1,
                            image_to_msg(ts, hdr, 255 - img))
    return left_ns, right_ns, imgs


def check_imported(rec_path, left_ns, imgs, skipped):
    rec = Recording(rec_path)
    kept = [t for t in left_ns if t not in skipped]
    assert [round(f.stamp * NS) for f in rec.frames] == pytest.approx(kept, abs=300)  # float seconds at 1.7e9 s
    for f, t in zip(rec.frames, kept):
        assert np.abs(f.T_base_camera - expected_pose(t)).max() < 1e-9
        np.testing.assert_array_equal(f.load_left(), imgs[t][0])
        np.testing.assert_array_equal(f.load_right(), imgs[t][1])
    rig = small_rig()
    for a, b in ((rec.rig.left, rig.left), (rec.rig.right, rig.right)):
        assert (a.width, a.height, a.distortion_model) == (b.width, b.height, b.distortion_model)
        for k in "KDRP":
            np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    return rec


@pytest.fixture(scope="module")
def hard_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "hard"
    return path, make_bag(path, "mcap", compressed=True)


def test_hard_bag_reports_each_problem_and_keeps_the_rest(hard_bag, tmp_path):
    path, (left_ns, right_ns, imgs) = hard_bag
    rep = import_bag(path, tmp_path / "rec", left_topic="/stereo/left/image_raw/compressed",
                     right_topic="/stereo/right/image_raw/compressed")
    # frame 0 precedes the first base_link -> link1 sample; frame 5 lost its right image.
    assert rep.unpaired == [("left", left_ns[5])]
    assert [s for s, _ in rep.no_pose] == [left_ns[0]]
    assert "base_link -> link1 known from" in rep.no_pose[0][1]
    assert rep.duplicates == [] and rep.unreadable == []
    assert rep.frames == len(left_ns) - 2
    assert rep.camera_frame == "camera_optical_frame" and rep.base_frame == "base_link"
    assert 0 < rep.max_pair_dt_s <= 0.002
    check_imported(tmp_path / "rec", left_ns, imgs, {left_ns[0], left_ns[5]})
    problems = rep.problems()
    assert any(fmt_stamp(left_ns[5]) in p and "no right image" in p for p in problems)
    assert any(fmt_stamp(left_ns[0]) in p and "no TF" in p for p in problems)


def test_tight_tolerance_reports_unpaired_images_by_stamp(hard_bag, tmp_path):
    path, (left_ns, right_ns, _) = hard_bag
    rep = import_bag(path, tmp_path / "rec", left_topic="/stereo/left/image_raw/compressed",
                     right_topic="/stereo/right/image_raw/compressed", pair_tolerance_s=0.0005)
    dt = [abs(a - b) for a, b in zip(left_ns, right_ns)]
    lost = {k for k in range(len(left_ns)) if dt[k] > 500_000 or k == 5}
    assert sorted(s for side, s in rep.unpaired if side == "left") == sorted(left_ns[k] for k in lost)
    assert sorted(s for side, s in rep.unpaired if side == "right") == sorted(
        right_ns[k] for k in lost if k != 5)
    assert rep.frames == len(left_ns) - len(lost) - (0 if 0 in lost else 1)


def test_ros1_bag(tmp_path):
    left_ns, _, imgs = make_bag(tmp_path / "x.bag", "ros1", encoding="bgr8", drop_right=(), tf_start_s=-0.1)
    rep = import_bag(tmp_path / "x.bag", tmp_path / "rec", left_topic="/stereo/left/image_raw",
                     right_topic="/stereo/right/image_raw")
    assert rep.frames == len(left_ns) and not rep.problems()
    check_imported(tmp_path / "rec", left_ns, imgs, set())


def test_rosbag2_sqlite3_bag_and_optical_child(tmp_path):
    """A driver that stamps images with camera_link: its *_optical_frame child is used, with a warning."""
    left_ns, _, imgs = make_bag(tmp_path / "sq", "sqlite3", encoding="mono8", drop_right=(), tf_start_s=-0.1,
                                image_frame="camera_link")
    rep = import_bag(tmp_path / "sq", tmp_path / "rec", left_topic="/stereo/left/image_raw",
                     right_topic="/stereo/right/image_raw")
    assert rep.camera_frame == "camera_optical_frame"
    assert len(rep.warnings) == 1 and "'camera_link' is not an optical frame" in rep.warnings[0]
    check_imported(tmp_path / "rec", left_ns, imgs, set())


def test_body_axes_are_converted_to_optical(tmp_path):
    left_ns, _, _ = make_bag(tmp_path / "b", "mcap", n=3, drop_right=(), tf_start_s=-0.1)
    rep = import_bag(tmp_path / "b", tmp_path / "rec", left_topic="/stereo/left/image_raw",
                     right_topic="/stereo/right/image_raw", camera_frame="camera_link", camera_axes="body")
    assert rep.frames == 3
    from screwsight.transforms import invert_transform

    # camera_link rotated into optical axes, without the optical frame's 6 cm offset.
    to_body_opt = invert_transform(T_CAMLINK_OPT) @ make_transform(R_BODY_OPTICAL, [0, 0, 0])
    for f, t in zip(Recording(tmp_path / "rec").frames, left_ns):
        assert np.abs(f.T_base_camera - expected_pose(t) @ to_body_opt).max() < 1e-9


@pytest.fixture(scope="module")
def plain_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "plain.mcap"
    d = tmp_path_factory.mktemp("b2") / "b"
    make_bag(d, "mcap", n=2, drop_right=(), tf_start_s=-0.1)
    (d / "b.mcap").rename(path)
    return path


def _cli(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_cli_imports_a_bare_mcap_and_writes_a_report(plain_bag, tmp_path, capsys):
    rc, out, err = _cli(capsys, "import-bag", str(plain_bag), "--left-topic", "/stereo/left/image_raw",
                        "--right-topic", "/stereo/right/image_raw", "--out", str(tmp_path / "rec"),
                        "--report", str(tmp_path / "r.json"))
    # stderr: only the progress lines (a log gets a line per quarter)
    assert rc == 0 and "imported 2 stereo pairs" in out
    assert all(ln.startswith("importing stereo pairs: ") for ln in err.splitlines()), err
    assert json.loads((tmp_path / "r.json").read_text())["frames"] == 2


@pytest.mark.parametrize(
    "args,pattern",
    [
        (["--left-topic", "/stereo/left/image_raw", "--right-topic", "/nope"],
         r"no right image topic '/nope'; topics in the bag: .*/stereo/left/image_raw \(sensor_msgs/msg/Image\)"),
        (["--left-topic", "/stereo/left/image_raw", "--right-topic", "/stereo/right/camera_info"],
         r"topic '/stereo/right/camera_info' is sensor_msgs/msg/CameraInfo, expected sensor_msgs/msg/Image"),
        (["--left-topic", "/stereo/left/image_raw", "--right-topic", "/stereo/right/image_raw",
          "--camera-frame", "camera_link", "--camera-axes", "optical", "--base-frame", "world"],
         r"TF has no frame 'world'; frames in the bag: base_link, camera_link"),
        (["--left-topic", "/stereo/left/image_raw", "--right-topic", "/stereo/right/image_raw",
          "--camera-frame", "flange"],
         r"camera frame 'flange' is not named as an optical frame .*--camera-axes body"),
        # nanosecond stamps are int64: inf, NaN or 1e30 s used to be an OverflowError traceback
        (["--left-topic", "/stereo/left/image_raw", "--right-topic", "/stereo/right/image_raw",
          "--pair-tolerance", "inf"], r"--pair-tolerance: must be a finite number \(got inf\)"),
        (["--left-topic", "/stereo/left/image_raw", "--right-topic", "/stereo/right/image_raw",
          "--time-offset", "nan"], r"--time-offset: must be a finite number \(got nan\)"),
        (["--left-topic", "/stereo/left/image_raw", "--right-topic", "/stereo/right/image_raw",
          "--time-offset=-1e30"], r"--time-offset: must be >= -4.6\d*e\+09 s \(got -1e\+30\)"),
    ],
)
def test_cli_bad_input_is_one_line_exit_2(plain_bag, tmp_path, capsys, args, pattern):
    rc, out, err = _cli(capsys, "import-bag", str(plain_bag), *args, "--out", str(tmp_path / "rec"))
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and re.search(pattern, err), err
    assert not (tmp_path / "rec").exists()  # nothing written for a bad bag


def test_cli_missing_bag_and_unknown_encoding(tmp_path, capsys):
    rc, _, err = _cli(capsys, "import-bag", str(tmp_path / "none.bag"), "--left-topic", "a", "--right-topic", "b",
                      "--out", str(tmp_path / "rec"))
    assert rc == 2 and err.count("\n") == 1 and "none.bag: no such bag" in err
    with BagWriter(tmp_path / "enc", "mcap") as w:
        ts = w.typestore
        for side in ("left", "right"):
            msg = ts.types["sensor_msgs/msg/Image"](header=header(ts, NS, "cam_optical_frame"), height=2, width=2,
                                                    encoding="16UC1", is_bigendian=0, step=4,
                                                    data=np.zeros(8, np.uint8))
            w.write(f"/{side}/image_raw", "sensor_msgs/msg/Image", NS, msg)
    from screwsight.camera import save_stereo

    save_stereo(tmp_path / "cal", small_rig())
    rc, _, err = _cli(capsys, "import-bag", str(tmp_path / "enc"), "--left-topic", "/left/image_raw",
                      "--right-topic", "/right/image_raw", "--calibration", str(tmp_path / "cal"),
                      "--out", str(tmp_path / "rec"))
    assert rc == 2 and err.count("\n") == 1
    assert "/left/image_raw at 1.000000000 s: image encoding '16UC1' is not supported" in err


def test_corrupt_compressed_image_skips_only_that_pair(tmp_path):
    left_ns, _, imgs = make_bag(tmp_path / "c", "mcap", n=3, drop_right=(), tf_start_s=-0.1, compressed=True)
    from rosbags.highlevel import AnyReader

    # Copy the bag and append a pair whose left image is garbage, inside the TF range.
    path2 = tmp_path / "c2"
    rig = small_rig()
    with BagWriter(path2, "mcap") as w, AnyReader([tmp_path / "c"]) as r:
        ts = w.typestore
        for conn, t, raw in r.messages():
            w.write(conn.topic, conn.msgtype, t, r.deserialize(raw, conn.msgtype),
                    latched=conn.topic == "/tf_static")
        bad_t = left_ns[-1] + 50_000_000
        for side, cam in (("left", rig.left), ("right", rig.right)):
            hdr = header(ts, bad_t, "camera_optical_frame")
            w.write(f"/stereo/{side}/camera_info", "sensor_msgs/msg/CameraInfo", bad_t, camera_info_msg(ts, hdr, cam))
            data = np.arange(40, dtype=np.uint8) if side == "left" else \
                compressed_to_msg(ts, hdr, imgs[left_ns[0]][1], "png").data
            w.write(f"/stereo/{side}/image_raw/compressed", "sensor_msgs/msg/CompressedImage", bad_t,
                    ts.types["sensor_msgs/msg/CompressedImage"](header=hdr, format="png", data=data))
    rep = import_bag(path2, tmp_path / "rec", left_topic="/stereo/left/image_raw/compressed",
                     right_topic="/stereo/right/image_raw/compressed")
    assert rep.frames == 3
    assert [s for s, _ in rep.unreadable] == [bad_t] and "does not decode" in rep.unreadable[0][1]
    check_imported(tmp_path / "rec", left_ns, imgs, set())


def test_missing_info_topic_says_what_to_pass(tmp_path):
    with BagWriter(tmp_path / "ni", "mcap") as w:
        ts = w.typestore
        for side in ("left", "right"):
            w.write(f"/{side}/image_raw", "sensor_msgs/msg/Image", NS,
                    image_to_msg(ts, header(ts, NS, "c_optical_frame"), np.zeros((2, 2), np.uint8)))
    with pytest.raises(BagError, match=r"no left camera_info topic '/left/camera_info' .* --left-info-topic or "
                                       r"--calibration DIR"):
        import_bag(tmp_path / "ni", tmp_path / "rec", left_topic="/left/image_raw", right_topic="/right/image_raw")
    assert not Path(tmp_path / "rec").exists()


def test_joint_states_are_interpolated_at_each_stamp(tmp_path):
    left_ns, _, _ = make_bag(tmp_path / "j", "mcap", n=4, drop_right=(), tf_start_s=-0.1, joints=True)
    rep = import_bag(tmp_path / "j", tmp_path / "rec", left_topic="/stereo/left/image_raw",
                     right_topic="/stereo/right/image_raw", joints_topic="/joint_states")
    assert rep.joint_names == ["j1", "j2", "j3"] and rep.problems() == []
    for f, t in zip(Recording(tmp_path / "rec").frames, left_ns):
        np.testing.assert_allclose(f.joints, JOINTS_A + JOINTS_B * ((t - T0) / NS), atol=1e-9)


def test_stereo_tf_is_checked_against_the_calibration(tmp_path):
    from screwsight.transforms import invert_transform

    T_lr = invert_transform(small_rig().T_right_left)
    make_bag(tmp_path / "ok", "mcap", n=2, drop_right=(), tf_start_s=-0.1, T_left_right_tf=T_lr)
    rep = import_bag(tmp_path / "ok", tmp_path / "r1", left_topic="/stereo/left/image_raw",
                     right_topic="/stereo/right/image_raw")
    assert rep.warnings == []
    wrong = T_lr.copy()
    wrong[0, 3] += 0.01  # TF says 13 cm, the calibration 12 cm
    make_bag(tmp_path / "bad", "mcap", n=2, drop_right=(), tf_start_s=-0.1, T_left_right_tf=wrong)
    rep = import_bag(tmp_path / "bad", tmp_path / "r2", left_topic="/stereo/left/image_raw",
                     right_topic="/stereo/right/image_raw")
    assert len(rep.warnings) == 1
    assert "differs from the stereo calibration by 10.0 mm" in rep.warnings[0]
    assert rep.frames == 2


def test_duplicate_stamps_keep_the_first_image(tmp_path):
    left_ns, _, imgs = make_bag(tmp_path / "d", "mcap", n=3, drop_right=(), tf_start_s=-0.1, dup_left=(1,))
    rep = import_bag(tmp_path / "d", tmp_path / "rec", left_topic="/stereo/left/image_raw",
                     right_topic="/stereo/right/image_raw")
    assert rep.duplicates == [("left", left_ns[1])] and rep.frames == 3
    check_imported(tmp_path / "rec", left_ns, imgs, set())


def test_calibration_folder_replaces_camera_info(tmp_path):
    from screwsight.camera import save_stereo

    make_bag(tmp_path / "c", "mcap", n=2, drop_right=(), tf_start_s=-0.1)
    other = StereoRig.from_extrinsics(np.array([[70.0, 0, 40], [0, 70, 30], [0, 0, 1]]), np.zeros(5),
                                      np.array([[70.0, 0, 40], [0, 70, 30], [0, 0, 1]]), np.zeros(5),
                                      make_transform(np.eye(3), [-0.1, 0, 0]), size=(W, H))
    save_stereo(tmp_path / "cal", other)
    import_bag(tmp_path / "c", tmp_path / "rec", left_topic="/stereo/left/image_raw",
               right_topic="/stereo/right/image_raw", calibration=tmp_path / "cal")
    assert Recording(tmp_path / "rec").rig.baseline_m == pytest.approx(0.1, abs=1e-12)


def test_image_size_must_match_the_calibration(tmp_path):
    from screwsight.camera import save_stereo

    make_bag(tmp_path / "s", "mcap", n=2, drop_right=(), tf_start_s=-0.1)
    K = np.array([[60.0, 0, 79.5], [0, 60.0, 59.5], [0, 0, 1]])
    big = StereoRig.from_extrinsics(K, np.zeros(5), K, np.zeros(5), make_transform(np.eye(3), [-0.1, 0, 0]),
                                    size=(2 * W, 2 * H))
    save_stereo(tmp_path / "cal", big)
    with pytest.raises(BagError, match=r"left images on '/stereo/left/image_raw' are 80x60, the calibration is for "
                                       r"160x120"):
        import_bag(tmp_path / "s", tmp_path / "rec", left_topic="/stereo/left/image_raw",
                   right_topic="/stereo/right/image_raw", calibration=tmp_path / "cal")
    assert not (tmp_path / "rec").exists()


def test_split_ros1_recording(tmp_path):
    from rosbags.highlevel import AnyReader

    left_ns, _, imgs = make_bag(tmp_path / "all.bag", "ros1", n=4, drop_right=(), tf_start_s=-0.1)
    cut = left_ns[2] - 20_000_000
    with AnyReader([tmp_path / "all.bag"]) as r, BagWriter(tmp_path / "a_0.bag", "ros1") as w0, \
            BagWriter(tmp_path / "a_1.bag", "ros1") as w1:
        for conn, t, raw in r.messages():
            (w0 if t < cut else w1).write(conn.topic, conn.msgtype, t, r.deserialize(raw, conn.msgtype))
    rep = import_bag([tmp_path / "a_0.bag", tmp_path / "a_1.bag"], tmp_path / "rec",
                     left_topic="/stereo/left/image_raw", right_topic="/stereo/right/image_raw")
    assert rep.frames == 4 and rep.problems() == []
    check_imported(tmp_path / "rec", left_ns, imgs, set())
    with pytest.raises(BagError, match="several bags can only be ROS 1"):
        import_bag([tmp_path / "a_0.bag", tmp_path / "x.mcap"], tmp_path / "r2", left_topic="a", right_topic="b")


def test_time_offset_moves_the_pose_lookup(tmp_path):
    """A camera whose stamps run 12.5 ms late: --time-offset -0.0125 gives the poses at the true exposure."""
    left_ns, _, _ = make_bag(tmp_path / "o", "mcap", n=3, drop_right=(), tf_start_s=-0.1)
    rep = import_bag(tmp_path / "o", tmp_path / "rec", left_topic="/stereo/left/image_raw",
                     right_topic="/stereo/right/image_raw", time_offset_s=-0.0125)
    assert rep.frames == 3
    for f, t in zip(Recording(tmp_path / "rec").frames, left_ns):
        assert np.abs(f.T_base_camera - expected_pose(t - 12_500_000)).max() < 1e-9
        assert f.stamp == pytest.approx((t - 12_500_000) / NS, abs=1e-6)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 2_000), min_size=0, max_size=25, unique=True),
       st.lists(st.integers(0, 2_000), min_size=0, max_size=25, unique=True),
       st.integers(0, 60))
def test_pairing_is_mutual_nearest_within_tolerance(left, right, tol):
    from screwsight.bags import pair_stamps

    L, R = np.array(sorted(left), np.int64), np.array(sorted(right), np.int64)
    pairs = pair_stamps(L, R, tol)
    assert len({i for i, _ in pairs}) == len({j for _, j in pairs}) == len(pairs)
    for i, j in pairs:
        d = abs(int(L[i]) - int(R[j]))
        assert d <= tol
        assert d <= np.abs(R - L[i]).min() and d <= np.abs(L - R[j]).min()  # nearest both ways
    # Nothing is left out that would pair: an unpaired left's unique nearest right is taken or too far.
    used_r = {j for _, j in pairs}
    for i in set(range(len(L))) - {i for i, _ in pairs}:
        if len(R):
            dist = np.abs(R - L[i])
            j = int(np.argmin(dist))
            back = np.abs(L - R[j])
            mutual = back.min() == dist[j] and np.sum(back == dist[j]) == 1 and np.sum(dist == dist[j]) == 1
            if dist[j] <= tol and mutual:
                assert j in used_r


def test_cli_list_shows_topics_and_tf_tree(hard_bag, capsys):
    path, _ = hard_bag
    rc, out, _ = _cli(capsys, "import-bag", str(path), "--list")
    assert rc == 0
    assert "/stereo/right/image_raw/compressed  sensor_msgs/msg/CompressedImage  (9 messages)" in out
    assert "flange -> camera_link  static" in out
    assert re.search(r"base_link -> link1  \d+ samples, .* \(99\.\d Hz\)", out)
    assert re.search(r"link1 -> flange  \d+ samples, .* \(3[67]\.\d Hz\)", out)
    rc, out, err = _cli(capsys, "import-bag", str(path), "--left-topic", "/x")
    assert rc == 2 and "--right-topic and --out required (see the bag's topics with --list)" in err


@pytest.mark.parametrize("kwargs,pattern", [
    ({"pair_tolerance_s": float("inf")}, r"pair tolerance inf s: must be a finite number >= 0"),
    ({"time_offset_s": float("nan")}, r"time offset nan s: must be a finite number within"),
    ({"time_offset_s": 1e10}, r"time offset 10000000000.0 s: must be a finite number within \+-4.6\d*e\+09 s"),
])
def test_pairing_times_out_of_int64_nanoseconds_are_refused(plain_bag, tmp_path, kwargs, pattern):
    with pytest.raises(BagError, match=pattern):
        import_bag(plain_bag, tmp_path / "rec", left_topic="/stereo/left/image_raw",
                   right_topic="/stereo/right/image_raw", **kwargs)
    assert not (tmp_path / "rec").exists()


def test_a_clock_offset_of_decades_is_looked_up_not_overflowed(plain_bag, tmp_path):
    # a camera stamping in boot time against a robot in epoch time: an offset of decades (1.7e9 s) is
    # applied (here it points before the TF, so no pair has a pose), not an OverflowError
    with pytest.raises(BagError, match=r"no stereo pair has both images and a TF pose; .*no TF at 65000000\.0"):
        import_bag(plain_bag, tmp_path / "rec", left_topic="/stereo/left/image_raw",
                   right_topic="/stereo/right/image_raw", time_offset_s=-1.7e9)
