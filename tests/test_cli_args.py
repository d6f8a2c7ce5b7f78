"""Option checks of every subcommand (screwsight.commands._args): one line naming the option, exit 2."""

from __future__ import annotations

import pytest

from screwsight.cli import main
from screwsight.commands._args import OptionError, check_number, parse_numbers, parse_seeds

# Each is refused before any scene is built or file read, so the recording and
# member paths need not exist and every case takes milliseconds.
BAD_OPTIONS = [
    (["run", "no_rec", "--head-diameter", "-0.008"], "--head-diameter: must be > 0 m (got -0.008)"),
    (["run", "no_rec", "--head-diameter", "0"], "--head-diameter: must be > 0 m (got 0)"),
    (["run", "no_rec", "--head-diameter", "nan"], "--head-diameter: must be a finite number"),
    (["run", "no_rec", "--head-diameter", "1"], "--head-diameter: must be <= 0.05 m (got 1)"),
    (["experiment", "fig7", "--scenes", "foo"], "--scenes: scene seed 'foo'"),
    (["experiment", "fig7", "--scenes", "-3"], "--scenes: scene seed '-3'"),
    (["experiment", "fig7", "--images-per-m", "abc"], "--images-per-m: 'abc' is not a number"),
    (["experiment", "fig7", "--images-per-m", "10,0"], "--images-per-m: must be > 0 (got 0)"),
    (["experiment", "fig7", "--length", "-1"], "--length: must be > 0 m (got -1)"),
    (["experiment", "fig7", "--lightings", ","], "--lightings: expected a comma-separated list"),
    (["experiment", "fig6", "--scenes", ""], "--scenes: expected a comma-separated list, got ''"),
    (["experiment", "fig6", "--scenes", "1,2"], "--scenes: expected at most 1 scene seed, got 2"),
    (["experiment", "fig6", "--images-per-m", "10,20"], "--images-per-m: expected at most 1 number"),
    (["experiment", "fig6", "--lightings", "dusk"], "--lightings: lighting preset 'dusk'"),
    (["experiment", "fig8", "--lighting", "dusk"], "--lighting: lighting preset 'dusk'"),
    (["experiment", "fig8", "--images-per-m", "inf"], "--images-per-m: must be a finite number"),
    (["experiment", "table1", "--cases", "XYZ"], "--cases 'XYZ': expected some of the letters ABC"),
    (["experiment", "table1", "--cases", ""], "--cases '': expected some of the letters ABC"),
    (["experiment", "table1", "--seed", "-5"], "--seed: must be >= 0 (got -5)"),
    (["experiment", "table1", "--runs-scale", "nan"], "--runs-scale: must be a finite number"),
    (["simulate", "--out", "x", "--images-per-m", "0"], "--images-per-m: must be > 0 (got 0)"),
    (["simulate", "--out", "x", "--images-per-m", "1001"], "--images-per-m: must be <= 1000 (got 1001)"),
    (["simulate", "--out", "x", "--offset", "nan"], "--offset: must be a finite number"),
    (["simulate", "--out", "x", "--length", "-0.5"], "--length: must be > 0 m (got -0.5)"),
    (["simulate", "--out", "x", "--scene", "-1"], "--scene: scene seed '-1'"),
    (["simulate", "--out", "x", "--spacing", "nan"], "--spacing: joist_spacing_m nan"),
    (["render", "--png", "x.png", "--lighting", "dusk"], "--lighting: lighting preset 'dusk'"),
    (["plan", "--member", "no.json", "--out", "p.json", "--lambda-range", "nan", "1"],
     "--lambda-range: must be a finite number"),
    # checked before the teach frame is read and located (they named the library's offset_m, after it)
    (["plan", "no_rec", "--out", "p.json", "--offset", "-0.3"], "--offset: must be > 0 m (got -0.3)"),
    (["plan", "no_rec", "--out", "p.json", "--offset", "2.5"], "--offset: must be <= 2 m (got 2.5)"),
    (["plan", "no_rec", "--out", "p.json", "--images-per-m", "4"], "--images-per-m: must be >= 5 (got 4)"),
    (["plan", "no_rec", "--out", "p.json", "--images-per-m", "101"], "--images-per-m: must be <= 100 (got 101)"),
    (["calibrate", "--square", "2", "--left", "a", "--right", "b", "--out", "c"], "--square: must be <= 0.5 m (got 2)"),
    (["calibrate", "--square", "-0.025", "--left", "a", "--right", "b", "--out", "c"], "--square: must be > 0 m"),
]


@pytest.mark.parametrize("argv, message", BAD_OPTIONS, ids=[" ".join(a[:1] + a[-2:]) for a, _ in BAD_OPTIONS])
def test_a_bad_option_is_one_line_naming_it_exit_2(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert message in err
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_check_number_bounds_and_non_finite():
    assert check_number(0.008, "--x", gt=0, le=0.05, unit="m") == 0.008
    assert check_number(0, "--x", ge=0) == 0
    with pytest.raises(OptionError, match=r"^--x: must be < 3 m \(got 3\)$"):
        check_number(3.0, "--x", gt=0, lt=3, unit="m")
    for v in (float("nan"), float("inf"), -float("inf")):
        with pytest.raises(OptionError, match="finite"):
            check_number(v, "--x")


def test_list_parsers_skip_empty_items_and_keep_types():
    assert parse_numbers(" 10, 20,,", "--r", gt=0) == [10.0, 20.0]
    assert parse_seeds("default,3", "--s") == ["default", 3]
    with pytest.raises(OptionError, match=r"^--r: must be > 0 \(got -1\)$"):
        parse_numbers("10,-1", "--r", gt=0)
