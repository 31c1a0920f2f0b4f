"""Plots: each figure is written as a non-empty PNG and SVG."""

import os
import subprocess
import sys

import numpy as np
import pytest

from egait import gait, plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def check(paths, base):
    png, svg = paths
    assert png == str(base) + ".png" and svg == str(base) + ".svg"
    with open(png, "rb") as f:
        assert f.read(8) == PNG_MAGIC
    with open(svg, "rb") as f:
        head = f.read(200)
    assert b"<svg" in head or head.startswith(b"<?xml")


def sweep(command, offset):
    cot = 60 + offset - 10 * command + 5 * command**2
    cot[-1] = np.nan  # a run that did not move is left out
    return plots.SweepCurve(command=command, cot=cot, achieved=0.9 * command)


def test_cot_vs_speed(tmp_path):
    v = np.arange(0.1, 2.51, 0.1)
    results = {0.0: sweep(v, 40), 1.0: sweep(v, 0), "legged_gym": {"command": v, "cot": 70 + 0 * v, "achieved": v}}
    check(plots.plot_cot_vs_speed(results, str(tmp_path / "cot_speed.png")), tmp_path / "cot_speed")


def test_cot_vs_yaw(tmp_path):
    w = np.arange(-2.5, 2.51, 0.2)
    results = {0.0: sweep(np.abs(w), 40), 1.0: sweep(np.abs(w), 0)}
    check(plots.plot_cot_vs_yaw(results, str(tmp_path / "sub" / "cot_yaw")), tmp_path / "sub" / "cot_yaw")


def test_gait_diagram(tmp_path):
    dt = 0.02
    c = np.concatenate(
        [
            gait.synthetic_contacts([0.0, 0.5, 0.75, 0.25], 0.75, 0.8, 3.0, jitter_s=0.01),
            gait.synthetic_contacts([0.0, 0.5, 0.5, 0.0], 0.35, 0.4, 3.0, jitter_s=0.01),
        ]
    )
    speed = np.linspace(0.0, 2.5, len(c))
    tl = gait.gait_over_time(c, dt, window_s=1.5)
    check(plots.plot_gait_diagram(c, dt, str(tmp_path / "gait"), command_speed=speed, labels=tl), tmp_path / "gait")
    spans = [(0.0, 3.0, "four_beat_walk"), (3.0, 6.0, "fly_trot")]
    check(plots.plot_gait_diagram(c, dt, str(tmp_path / "gait2.svg"), labels=spans), tmp_path / "gait2")
    with pytest.raises(ValueError, match="command_speed"):
        plots.plot_gait_diagram(c, dt, str(tmp_path / "bad"), command_speed=speed[:-1])


def test_circle(tmp_path):
    theta = np.linspace(0, np.pi, 300)
    trajs = {
        0.0: np.stack([2.4 * np.cos(theta), 2.4 * np.sin(theta)], 1),
        1.0: np.stack([2.05 * np.cos(theta), 2.05 * np.sin(theta), np.full_like(theta, 0.3)], 1),
    }
    check(plots.plot_circle(trajs, [0.0, 0.0], 2.0, str(tmp_path / "circle")), tmp_path / "circle")
    check(plots.plot_circle(trajs, [0.0, 0.0], 2.0, str(tmp_path / "circle_t"), dt=0.02), tmp_path / "circle_t")


def test_bad_inputs(tmp_path):
    with pytest.raises(ValueError, match="at least one"):
        plots.plot_cot_vs_speed({}, str(tmp_path / "x"))
    with pytest.raises(ValueError, match="missing"):
        plots.plot_cot_vs_speed({1.0: {"command": [1.0], "cot": [1.0]}}, str(tmp_path / "x"))
    with pytest.raises(ValueError, match="shape"):
        plots.SweepCurve(np.zeros(3), np.zeros(4), np.zeros(3))


def test_import_does_not_load_matplotlib():
    code = "import sys, egait.plots; print('matplotlib' in sys.modules)"
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root)
    assert out.stdout.strip() == "False"
