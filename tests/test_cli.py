import subprocess
import sys

from screwsight.cli import main


def test_no_command_is_bad_input(capsys):
    assert main([]) == 2


def test_demo_lists_missing_stages_without_results(capsys, monkeypatch):
    from screwsight.commands import demo

    monkeypatch.setattr(demo, "STAGES", (("camera", "screwsight.transforms"), ("nope", "screwsight.no_such_stage")))
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    assert "[x] camera" in out
    assert "[ ] nope  (not there yet)" in out
    assert "Nothing was computed" in out


def test_console_script_help():
    r = subprocess.run([sys.executable, "-m", "screwsight", "--help"], capture_output=True, text=True)
    assert r.returncode == 0
    assert "screwsight" in r.stdout


def test_atomic_write_has_normal_permissions(tmp_path):
    import os

    from screwsight.fileio import atomic_write_json

    p = atomic_write_json(tmp_path / "r.json", {"a": 1})
    umask = os.umask(0)
    os.umask(umask)
    assert p.stat().st_mode & 0o777 == 0o666 & ~umask
    assert list(tmp_path.iterdir()) == [p]  # no temp file left behind


def test_unwritable_outputs_fail_first_in_one_line(tmp_path, capsys):
    """An output path that cannot be written is bad input (exit 2, one line naming it), before any work."""
    blocker = tmp_path / "f.json"
    blocker.write_text("{}")
    cases = [
        (["experiment", "fig8", "--images-per-m", "10", "--length", "0.3", "--out", str(blocker / "f8")], blocker / "f8"),
        (["render", "--png", str(tmp_path)], tmp_path),
        (["locate", str(tmp_path), "--json", str(blocker / "x.json")], blocker / "x.json"),
        (["run", str(tmp_path), "--overlay-dir", str(blocker / "ov")], blocker / "ov"),
    ]
    for argv, named in cases:
        capsys.readouterr()
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        # one line, naming the output (locate and run refuse it before reading the recording)
        assert len(err.splitlines()) == 1 and str(named) in err, (argv, err)


def test_an_uncaught_os_error_is_one_line(tmp_path, capsys, monkeypatch):
    from screwsight.commands import info

    def boom(args):
        raise PermissionError(13, "Permission denied", str(tmp_path / "x"))

    monkeypatch.setattr(info, "run", boom)
    assert main(["info", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"screwsight info: error: {tmp_path / 'x'}: Permission denied"


def test_a_usage_error_is_one_line_exit_2(capsys):
    import pytest

    for argv in (["plan", "/nonexist"], ["run"], ["locate", "x", "--method", "nope"]):
        with pytest.raises(SystemExit) as e:
            main(argv)
        err = capsys.readouterr().err
        assert e.value.code == 2 and err.count("\n") == 1 and err.startswith(f"screwsight {argv[0]}: error: "), err
