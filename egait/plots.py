"""Figures of the paper's experiments (Fig. 2, 4a, 4b, 7), written as PNG and SVG.

matplotlib is imported inside each function (Agg backend), so importing this module costs
nothing. Every plotting function takes an output `path` (with or without a .png/.svg
suffix) and returns the two paths it wrote, (png, svg). Figures are kept small (dpi 100,
text kept as text in the SVG) because they are committed.

Input types:
  SweepCurve        one α's results along a command sweep (numpy arrays), or a dict with the
                    same keys; `results_by_alpha` maps α (or any label) to one of these.
  contacts          bool [T, 4] in LEGS order, as egait.gait uses.
  circle results    {label: egait.eval.CircleResult} of one reference circle.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from egait import gait as gait_lib
from egait import metrics
from egait.robots import LEGS

if TYPE_CHECKING:
    from egait.eval import CircleResult

DPI = 100


@dataclasses.dataclass(frozen=True)
class SweepCurve:
    """One policy's results along a command sweep.

    Attributes:
      command: [N] commanded v_x (m/s) or ω_z (rad/s) of each run.
      cot: [N] cost of transport of each run (J/m, or J per generalized m for yaw); nan
        entries (runs that did not move) are left out of the plot.
      achieved: [N] mean achieved velocity of each run, same unit as command.
    """

    command: np.ndarray
    cot: np.ndarray
    achieved: np.ndarray

    def __post_init__(self):
        shapes = {k: np.shape(getattr(self, k)) for k in ("command", "cot", "achieved")}
        if len(set(shapes.values())) != 1 or len(shapes["command"]) != 1:
            raise ValueError(f"SweepCurve fields must all have shape [N], got {shapes}")


SweepLike = SweepCurve | Mapping[str, Sequence[float]]


def _curve(x: SweepLike) -> SweepCurve:
    if isinstance(x, SweepCurve):
        return x
    try:
        return SweepCurve(*(np.asarray(x[k], float) for k in ("command", "cot", "achieved")))
    except KeyError as e:
        raise ValueError(f"a sweep result needs keys 'command', 'cot', 'achieved'; missing {e}") from None


def _paths(path: str) -> tuple[str, str]:
    base, ext = os.path.splitext(path)
    if ext.lower() not in (".png", ".svg"):
        base = path
    directory = os.path.dirname(os.path.abspath(base))
    os.makedirs(directory, exist_ok=True)
    return base + ".png", base + ".svg"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str) -> tuple[str, str]:
    png, svg = _paths(path)
    import matplotlib

    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "egait"}):
        fig.savefig(png, dpi=DPI, bbox_inches="tight")
        fig.savefig(svg, bbox_inches="tight", metadata={"Date": None})
    _pyplot().close(fig)
    return png, svg


def _alpha_label(key) -> str:
    return f"α_en = {key}" if isinstance(key, (int, float, np.floating)) else str(key)


def _sweep(results_by_alpha: Mapping, path: str, xlabel: str, cot_label: str, title: str) -> tuple[str, str]:
    if not results_by_alpha:
        raise ValueError("results_by_alpha must hold at least one sweep")
    plt = _pyplot()
    fig, (ax_cot, ax_vel) = plt.subplots(2, 1, figsize=(5, 5.5), sharex=True, height_ratios=(3, 2))
    lo, hi = np.inf, -np.inf
    for key, res in results_by_alpha.items():
        c = _curve(res)
        order = np.argsort(c.command)
        x, cot, ach = c.command[order], c.cot[order], c.achieved[order]
        ok = np.isfinite(cot)
        (line,) = ax_cot.plot(x[ok], cot[ok], "o-", ms=3, lw=1.2, label=_alpha_label(key))
        ax_vel.plot(x, ach, "o-", ms=3, lw=1.2, color=line.get_color())
        lo, hi = min(lo, x.min()), max(hi, x.max())
    ax_vel.plot([lo, hi], [lo, hi], "k--", lw=0.8, label="commanded")
    ax_cot.set_ylabel(cot_label)
    ax_cot.set_title(title)
    ax_cot.legend(fontsize=8)
    ax_cot.grid(alpha=0.3)
    ax_vel.set_xlabel(xlabel)
    ax_vel.set_ylabel("achieved")
    ax_vel.legend(fontsize=8, loc="upper left")
    ax_vel.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def plot_cot_vs_speed(results_by_alpha: Mapping[object, SweepLike], path: str) -> tuple[str, str]:
    """Fig. 4a: cost of transport (J/m) against commanded v_x, one line per α_en, and the
    achieved against the commanded velocity in a second panel.

    Args:
      results_by_alpha: {α: SweepCurve (command = v_x in m/s, cot in J/m)}.
      path: output path, with or without suffix.
    Returns:
      (png path, svg path).
    """
    return _sweep(results_by_alpha, path, "commanded $v_x$ (m/s)", "CoT (J/m)", "Straight line walking")


def plot_cot_vs_yaw(results_by_alpha: Mapping[object, SweepLike], path: str) -> tuple[str, str]:
    """Fig. 4b: generalized cost of transport against commanded yaw rate, per α_en.

    Args:
      results_by_alpha: {α: SweepCurve (command = ω_z in rad/s, cot from
        `egait.metrics.generalized_cot`, achieved = mean yaw rate in rad/s)}.
      path: output path, with or without suffix.
    Returns:
      (png path, svg path).
    """
    ratio = metrics.SIGMA_EN_Z / metrics.SIGMA_EN_X
    return _sweep(
        results_by_alpha,
        path,
        "commanded $\\omega_z$ (rad/s)",
        f"CoT (J per generalized m, 1 rad = {ratio:g} m)",
        "Angular spinning",
    )


Segments = Sequence[tuple[float, float, str]]


def plot_gait_diagram(
    contacts,
    dt: float,
    path: str,
    command_speed=None,
    labels: gait_lib.GaitTimeline | Segments | None = None,
) -> tuple[str, str]:
    """Fig. 2 / Fig. 3: stance bars per foot over time, the command speed above, gait labels.

    Args:
      contacts: bool [T, 4] in LEGS order (FR, FL, RR, RL); a black bar where in stance.
      dt: sample period (s).
      path: output path, with or without suffix.
      command_speed: optional [T] commanded v_x (m/s), drawn in a panel on top.
      labels: optional gait labels, a `egait.gait.GaitTimeline` or (t_start, t_end, label)
        spans; shaded and named over the diagram.
    Returns:
      (png path, svg path).
    """
    c = gait_lib.clean_contacts(contacts, min_run=1)
    if not dt > 0:
        raise ValueError(f"dt must be > 0 seconds, got {dt}")
    T = c.shape[0]
    t_end = T * dt
    if command_speed is not None:
        command_speed = np.asarray(command_speed, float)
        if command_speed.shape != (T,):
            raise ValueError(f"command_speed must have shape [{T}] (one per contact sample), got {command_speed.shape}")
    spans = labels.segments(t_end) if isinstance(labels, gait_lib.GaitTimeline) else list(labels or [])

    plt = _pyplot()
    top = command_speed is not None
    fig, axes = plt.subplots(
        2 if top else 1,
        1,
        figsize=(8, 3.2 if top else 2.2),
        sharex=True,
        height_ratios=(1, 1.6) if top else None,
        squeeze=False,
    )
    ax_feet = axes[-1, 0]
    shade_gait_spans(list(axes[:, 0]), spans)
    draw_stance_bars(ax_feet, c, dt)
    ax_feet.set_xlabel("time (s)")
    if top:
        ax_cmd = axes[0, 0]
        ax_cmd.plot(np.arange(T) * dt, command_speed, "b-", lw=1.2)
        ax_cmd.set_ylabel("$\\hat v_x$ (m/s)")
        ax_cmd.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def shade_gait_spans(axes: Sequence, spans: Segments) -> None:
    """Shades each (t_start, t_end, label) span (s) on every axis of `axes` (one colour per
    label) and names it above the first."""
    plt = _pyplot()
    colours = plt.get_cmap("tab10")
    names = sorted({s for _, _, s in spans})
    for a, b, label in spans:
        for ax in axes:
            ax.axvspan(a, b, color=colours(names.index(label) % 10), alpha=0.12, lw=0)
        axes[0].text(
            (a + b) / 2,
            1.02,
            gait_lib.DISPLAY_NAMES.get(label, label),
            ha="center",
            va="bottom",
            fontsize=7,
            transform=axes[0].get_xaxis_transform(),
            clip_on=False,
        )


def draw_stance_bars(ax, contacts, dt: float) -> None:
    """A black bar per foot (rows FR, FL, RR, RL from the top) where it is in stance, over
    time (s); `contacts` bool [T, 4] in LEGS order, sampled every `dt` s."""
    c = gait_lib.clean_contacts(contacts, min_run=1)
    for row, j in enumerate(range(len(LEGS))):
        col = c[:, j].astype(np.int8)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], col, [0]])))
        bars = [(s * dt, (e - s) * dt) for s, e in zip(edges[::2], edges[1::2])]
        y = len(LEGS) - 1 - row
        ax.broken_barh(bars, (y - 0.35, 0.7), facecolors="k")
    ax.set_yticks(range(len(LEGS)), list(reversed(LEGS)))
    ax.set_ylim(-0.6, len(LEGS) - 0.4)
    ax.set_xlim(0, c.shape[0] * dt)


def plot_circle(results_by_alpha: Mapping[object, CircleResult], path: str) -> tuple[str, str]:
    """Fig. 7: circle-tracking trajectories around the predefined reference circle, and
    their accumulated error Σ e(t) over the control steps, e(t) = |d(t) − R|.

    Each curve is the result's own `cumulative_error`, whose last value is the `accumulated`
    that the report's table gives: the figure draws the table's numbers.

    Args:
      results_by_alpha: {α (or any label): egait.eval.CircleResult}, all of one reference
        circle (centre, radius).
      path: output path, with or without suffix.
    Returns:
      (png path, svg path).
    """
    if not results_by_alpha:
        raise ValueError("results_by_alpha must hold at least one circle result")
    results = list(results_by_alpha.values())
    centre, radius = np.asarray(results[0].centre, float), float(results[0].radius)
    for key, r in results_by_alpha.items():
        if not (np.allclose(r.centre, centre) and np.isclose(r.radius, radius)):
            raise ValueError(f"results_by_alpha[{key!r}] has another reference circle (centre {list(r.centre)}, "
                             f"R {r.radius:g}) than the first (centre {list(centre)}, R {radius:g}); one figure "
                             "draws one circle")
    plt = _pyplot()
    fig, (ax_xy, ax_err) = plt.subplots(1, 2, figsize=(9, 4))
    theta = np.linspace(0, 2 * np.pi, 200)
    ax_xy.plot(
        centre[0] + radius * np.cos(theta), centre[1] + radius * np.sin(theta), "k--", lw=0.8, label=f"R = {radius:g} m"
    )
    ax_xy.plot(*centre, "k+")
    for key, r in results_by_alpha.items():
        traj = np.asarray(r.trajectory, float)
        label = f"{_alpha_label(key)}: Σe {r.accumulated:.1f}"
        (line,) = ax_xy.plot(traj[:, 0], traj[:, 1], lw=1.2, label=_alpha_label(key))
        ax_xy.plot(traj[0, 0], traj[0, 1], "o", ms=4, color=line.get_color())
        err = r.cumulative_error
        ax_err.plot(np.arange(1, len(err) + 1), err, lw=1.2, color=line.get_color(), label=label)
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.set_xlabel("x (m)")
    ax_xy.set_ylabel("y (m)")
    ax_xy.set_title("Circle tracking")
    ax_xy.legend(fontsize=8)
    ax_xy.grid(alpha=0.3)
    ax_err.set_xlabel("control step t")
    ax_err.set_ylabel("accumulated error Σ e(t) (m·step)")
    ax_err.set_title("Error accumulation")
    ax_err.legend(fontsize=8)
    ax_err.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)
