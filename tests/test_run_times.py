"""A resumed run's training time over all its launches (train_log.run_times), from its log."""

import pytest

from egait.train_log import run_times


def _launch(walls, compile_s):
    return [{"iteration": i, "wall_s": w, "train/compile_s": compile_s} for i, w in enumerate(walls)]


def test_one_launch_is_its_last_row():
    assert run_times(_launch([50.0, 100.0, 463.0], 40.0)) == (463.0, 40.0, 1)


def test_old_rows_are_summed_by_launch():
    # the four pieces of the go1-flat sweep, each logged from its own launch (wall_s restarts)
    rows = (_launch([60.0, 300.0, 463.0], 48.0) + _launch([45.0, 462.0], 38.0) + _launch([70.0, 462.0], 54.0)
            + _launch([40.0, 325.0], 27.0))
    wall, compile_s, launches = run_times(rows)
    assert wall == pytest.approx(463 + 462 + 462 + 325)
    assert compile_s == pytest.approx(48 + 38 + 54 + 27)
    assert launches == 4


def test_logged_totals_are_taken_and_later_old_style_rows_added():
    rows = _launch([60.0, 463.0], 48.0) + [
        {"wall_s": 50.0, "train/compile_s": 38.0, "train/wall_s_total": 513.0, "train/compile_s_total": 86.0},
        {"wall_s": 462.0, "train/compile_s": 38.0, "train/wall_s_total": 925.0, "train/compile_s_total": 86.0}]
    assert run_times(rows) == (925.0, 86.0, 2)


def test_no_rows():
    assert run_times([]) == (0.0, 0.0, 0)
