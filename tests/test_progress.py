"""The one progress bar of the long commands."""

import io

from screwsight.progress import ProgressBar


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_into_a_log_a_line_per_quarter_and_no_carriage_returns():
    log = io.StringIO()
    bar = ProgressBar("fig7", 100, stream=log)
    for _ in range(100):
        bar.step(note="night 10/m")
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue()
    assert [ln.split(" (")[0] for ln in lines] == ["fig7: 1/100", "fig7: 25/100", "fig7: 50/100", "fig7: 75/100",
                                                   "fig7: 100/100"]


def test_on_a_terminal_redrawn_in_place_and_ended_once():
    tty = _Tty()
    bar = ProgressBar("detecting", 4, stream=tty)
    for k in range(1, 5):
        bar.update(k)
    bar.finish()  # already ended: nothing more
    out = tty.getvalue()
    assert out.count("\r") == 4 and out.count("\n") == 1 and out.endswith("\n")
    assert "[" + "#" * ProgressBar.WIDTH + "] 4/4" in out


def test_an_estimated_total_ends_where_the_count_ended():
    log = io.StringIO()
    bar = ProgressBar("fig7", 31, stream=log)  # 31 straight poses estimated, the arm flew 30
    for _ in range(30):
        bar.step()
    bar.finish()
    assert log.getvalue().splitlines()[-1].startswith("fig7: 30/30")
    late = io.StringIO()
    b2 = ProgressBar("simulate: frames", 1, stream=late)
    b2.update(3, total=6)  # the total given where the caller learns it
    assert late.getvalue().startswith("simulate: frames: 3/6")


def test_a_library_progress_callback_takes_done_and_total():
    log = io.StringIO()
    track = ProgressBar("importing stereo pairs", 1, stream=log).track  # the total is learnt from the calls
    for k in range(1, 9):
        track(k, 8)
    assert [ln.split(" (")[0] for ln in log.getvalue().splitlines()] == [
        "importing stereo pairs: 1/8", "importing stereo pairs: 2/8", "importing stereo pairs: 4/8",
        "importing stereo pairs: 6/8", "importing stereo pairs: 8/8"]
