"""Plots: each figure is written as a PNG and an SVG of the figure that was drawn, and the
drawn lines, bars and labels are the data given (read back from the Figure as it is saved, and
from the written files)."""

import os
import subprocess
import sys

import numpy as np
import pytest

from egait import gait, plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def check(paths, base, fig=None, colours=(), texts=()):
    """The two files exist under `base`; the PNG has the pixel size of the figure's tight
    bounding box at the plots' dpi and shows every line colour in `colours`; the SVG keeps
    every string of `texts` as text."""
    import matplotlib.colors
    import matplotlib.image

    png, svg = paths
    assert png == str(base) + ".png" and svg == str(base) + ".svg"
    with open(png, "rb") as f:
        head = f.read(24)
    assert head[:8] == PNG_MAGIC and head[12:16] == b"IHDR"
    width, height = int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    if fig is not None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        box = fig.get_tightbbox(FigureCanvasAgg(fig).get_renderer()).padded(0.1)  # savefig's pad_inches
        assert width == pytest.approx(box.width * plots.DPI, abs=3)
        assert height == pytest.approx(box.height * plots.DPI, abs=3)
    img = matplotlib.image.imread(png)[..., :3]
    assert img.shape[:2] == (height, width)
    for c in colours:
        hits = np.all(np.abs(img - matplotlib.colors.to_rgb(c)) < 0.02, axis=-1).sum()
        assert hits >= 20, (c, hits)
    with open(svg, encoding="utf-8") as f:
        text = f.read()
    assert "<svg" in text
    for t in texts:
        assert t in text, t


def lines_by_label(ax):
    return {line.get_label(): line for line in ax.get_lines()}


def sweep(command, offset):
    cot = 60 + offset - 10 * command + 5 * command**2
    cot[-1] = np.nan  # a run that did not move is left out
    return plots.SweepCurve(command=command, cot=cot, achieved=0.9 * command)


def test_cot_vs_speed(tmp_path, figures):
    v = np.arange(0.1, 2.51, 0.1)
    results = {0.0: sweep(v, 40), 1.0: sweep(v, 0), "legged_gym": {"command": v, "cot": 70 + 0 * v, "achieved": v}}
    paths = plots.plot_cot_vs_speed(results, str(tmp_path / "cot_speed.png"))
    (fig,) = figures
    ax_cot, ax_vel = fig.axes
    cot = lines_by_label(ax_cot)
    assert list(cot) == ["α_en = 0.0", "α_en = 1.0", "legged_gym"]
    for label, offset in (("α_en = 0.0", 40), ("α_en = 1.0", 0)):
        # the run at 2.5 m/s has no CoT and is left out of the CoT panel
        np.testing.assert_allclose(cot[label].get_xdata(), v[:-1])
        np.testing.assert_allclose(cot[label].get_ydata(), 60 + offset - 10 * v[:-1] + 5 * v[:-1] ** 2)
    np.testing.assert_allclose(cot["legged_gym"].get_ydata(), 70.0)
    vel = ax_vel.get_lines()
    assert len(vel) == 4
    for line, scale, cot_line in zip(vel, (0.9, 0.9, 1.0), cot.values()):
        np.testing.assert_allclose(line.get_xdata(), v)
        np.testing.assert_allclose(line.get_ydata(), scale * v)
        assert line.get_color() == cot_line.get_color()
    np.testing.assert_allclose(vel[-1].get_xydata(), [[0.1, 0.1], [2.5, 2.5]])  # the commanded diagonal
    assert ax_cot.get_title() == "Straight line walking" and ax_cot.get_ylabel() == "CoT (J/m)"
    check(paths, tmp_path / "cot_speed", fig, colours=[line.get_color() for line in cot.values()],
          texts=["Straight line walking", "α_en = 1.0", "legged_gym"])


def test_cot_vs_yaw(tmp_path, figures):
    w = np.arange(-2.5, 2.51, 0.2)
    results = {0.0: sweep(np.abs(w), 40), 1.0: sweep(np.abs(w), 0)}
    paths = plots.plot_cot_vs_yaw(results, str(tmp_path / "sub" / "cot_yaw"))
    (fig,) = figures
    ax_cot, ax_vel = fig.axes
    for offset, line in zip((40, 0), ax_cot.get_lines()):
        x, y = line.get_xdata(), line.get_ydata()
        assert len(x) == len(w) - 1 and np.all(np.diff(x) >= 0)  # sorted by |ω_z|, the NaN left out
        np.testing.assert_allclose(y, 60 + offset - 10 * x + 5 * x**2)
    assert ax_cot.get_title() == "Angular spinning" and ax_vel.get_xlabel() == "commanded $\\omega_z$ (rad/s)"
    check(paths, tmp_path / "sub" / "cot_yaw", fig, colours=[line.get_color() for line in ax_cot.get_lines()],
          texts=["Angular spinning", "α_en = 0.0"])


def test_gait_diagram(tmp_path, figures):
    dt = 0.02
    c = np.concatenate(
        [
            gait.synthetic_contacts([0.0, 0.5, 0.75, 0.25], 0.75, 0.8, 3.0, jitter_s=0.01),
            gait.synthetic_contacts([0.0, 0.5, 0.5, 0.0], 0.35, 0.4, 3.0, jitter_s=0.01),
        ]
    )
    speed = np.linspace(0.0, 2.5, len(c))
    tl = gait.gait_over_time(c, dt, window_s=1.5)
    paths = plots.plot_gait_diagram(c, dt, str(tmp_path / "gait"), command_speed=speed, labels=tl)
    ax_cmd, ax_feet = figures[0].axes
    np.testing.assert_allclose(ax_cmd.get_lines()[0].get_xydata(), np.stack([np.arange(len(c)) * dt, speed], 1))
    bars = [coll for coll in ax_feet.collections if len(coll.get_paths())]
    assert len(bars) == 4
    for j, coll in enumerate(bars):
        # one bar per stance run of foot j, [start, end) in seconds, in row 3 − j (FR on top)
        runs, start = [], None
        for i, down in enumerate(list(c[:, j]) + [False]):
            if down and start is None:
                start = i
            elif not down and start is not None:
                runs.append((start * dt, i * dt))
                start = None
        verts = [p.vertices for p in coll.get_paths()]
        np.testing.assert_allclose([(v[:, 0].min(), v[:, 0].max()) for v in verts], runs, atol=1e-9)
        np.testing.assert_allclose([(v[:, 1].min(), v[:, 1].max()) for v in verts], [(2.65 - j, 3.35 - j)] * len(runs))
    assert [t.get_text() for t in ax_feet.get_yticklabels()] == ["RL", "RR", "FL", "FR"]
    check(paths, tmp_path / "gait", figures[0], colours=["k", "b"])
    spans = [(0.0, 3.0, "four_beat_walk"), (3.0, 6.0, "fly_trot")]
    paths = plots.plot_gait_diagram(c, dt, str(tmp_path / "gait2.svg"), labels=spans)
    (ax,) = figures[1].axes
    names = [gait.DISPLAY_NAMES.get(s, s) for _, _, s in spans]
    assert [t.get_text() for t in ax.texts] == names
    assert [t.get_position()[0] for t in ax.texts] == [1.5, 4.5]  # each name over the middle of its span
    check(paths, tmp_path / "gait2", figures[1], colours=["k"], texts=names)
    with pytest.raises(ValueError, match="command_speed"):
        plots.plot_gait_diagram(c, dt, str(tmp_path / "bad"), command_speed=speed[:-1])


def _circle_result(traj, centre=(0.0, 2.0)):
    from egait import eval as ev

    zeros = np.zeros(len(traj))
    return ev.CircleResult(trajectory=traj, heading=zeros, vx=zeros + 1.0, wz=zeros + 0.5, centre=np.asarray(centre),
                           command=(1.0, 0.5), dt=0.02, fell=False)


def test_circle(tmp_path, figures):
    theta = np.linspace(0, np.pi, 300)
    arc = lambda r: np.stack([r * np.sin(theta), 2.0 - r * np.cos(theta)], 1)
    results = {0.0: _circle_result(arc(2.4)), 1.0: _circle_result(arc(2.05))}
    paths = plots.plot_circle(results, str(tmp_path / "circle"))
    ax_xy, ax_err = figures[0].axes
    # 300 steps at 0.4 m and 0.05 m off the 2 m circle: Σ e = 120 and 15 m·step, the
    # results' own totals, over steps 1 … 300
    err = ax_err.get_lines()
    np.testing.assert_allclose([line.get_ydata()[-1] for line in err], [120.0, 15.0], rtol=1e-9)
    assert [line.get_ydata()[-1] for line in err] == [r.accumulated for r in results.values()]
    np.testing.assert_allclose(err[0].get_ydata(), 0.4 * np.arange(1, 301), rtol=1e-9)
    np.testing.assert_array_equal(err[0].get_xdata()[[0, -1]], [1, 300])
    assert [line.get_label() for line in err] == ["α_en = 0.0: Σe 120.0", "α_en = 1.0: Σe 15.0"]
    ref = ax_xy.get_lines()[0].get_xydata()
    np.testing.assert_allclose(np.linalg.norm(ref - [0.0, 2.0], axis=1), 2.0)
    xy = lines_by_label(ax_xy)
    np.testing.assert_allclose(xy["α_en = 1.0"].get_xydata(), results[1.0].trajectory)
    check(paths, tmp_path / "circle", figures[0], colours=[line.get_color() for line in err],
          texts=["R = 2 m", "α_en = 0.0", "Circle tracking"])
    # one figure, one reference circle
    with pytest.raises(ValueError, match=r"results_by_alpha\[1.0\] has another reference circle"):
        plots.plot_circle({0.0: results[0.0], 1.0: _circle_result(arc(2.0), centre=(0.1, 2.0))},
                          str(tmp_path / "bad"))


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
