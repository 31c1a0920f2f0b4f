"""How ready a policy is for a real robot: forward-speed tracking and falls in C MuJoCo under
what the real Go1 varies and the training simulation may not (the actuator, joint damping,
friction loss, foot contact stiffness, lag), on egait's model and on an independent one
(MuJoCo Menagerie's Go1 as MuJoCo Playground ships it, a copy inside egait).

    rows = sim2real.check(policy)                    # every row of PERTURBATIONS
    print(sim2real.format_table(rows))

A row passes when, at every commanded forward speed, the mean forward velocity over the
second half of each run is within `tolerance` (15 %) of the command and none of the
perturbed starts (random joint offsets ±0.1 rad, random planar trunk velocity ±0.3 m/s)
falls. No JAX: C MuJoCo and onnxruntime only.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable

import numpy as np

from egait.sim2sim import Perturbation, Sim2Sim, menagerie_go1_model

SPEEDS = (0.5, 1.0, 1.5, 2.0)  # m/s, commanded v_x
START = {"start_joint_noise": 0.1, "start_velocity": 0.3}
# Playground's Go1 values (anchors: damping 0.5, friction loss 0.3 / knee 1.0, foot solimp
# (0.9, 0.95, 0.023)); Menagerie's damping 2; a lag of 6 physics steps (30 ms, the released
# code's)
PERTURBATIONS: dict[str, tuple[Perturbation, Callable | None]] = {
    "ideal PD": (Perturbation(actuator="pd", **START), None),
    "actuator network": (Perturbation(actuator="go1_net", **START), None),
    "damping 2.0": (Perturbation(joint_damping=2.0, **START), None),
    "friction loss 1.0": (Perturbation(joint_friction=1.0, **START), None),
    "stiff foot contact": (Perturbation(foot_solimp=(0.9, 0.95, 0.023), **START), None),
    "lag 30 ms": (Perturbation(lag_substeps=6, **START), None),
    "Menagerie Go1": (Perturbation(**START), menagerie_go1_model),
}


@dataclasses.dataclass(frozen=True)
class Row:
    """One perturbation × one speed.

    name: the perturbation; speed: commanded v_x (m/s); starts: runs; falls: runs that fell;
    vx_mean: mean over the runs of the second-half mean v_x (m/s); error: the largest
    |v_x − v̂_x| / v̂_x over the runs that did not fall (nan if all fell); yaw_rate: mean
    |ω_z| (rad/s); passed: error ≤ tolerance and no fall.
    """

    name: str
    speed: float
    starts: int
    falls: int
    vx_mean: float
    error: float
    yaw_rate: float
    passed: bool


def check(policy, names: tuple[str, ...] | None = None, speeds=SPEEDS, starts: int = 16, seconds: float = 6.0,
          tolerance: float = 0.15, seed: int = 0, on_row: Callable[[Row], None] | None = None) -> list[Row]:
    """Runs `policy` (an egait.hw.onnx_policy.OnnxPolicy) under each perturbation and speed.

    Args:
      names: rows of PERTURBATIONS to run (default all).
      starts: perturbed starts per speed (seeds seed … seed + starts − 1).
      seconds: length of each run (s); tracking is measured over its second half.
      on_row: called with each Row as soon as it is measured (progress).
    Returns:
      one Row per (perturbation, speed).
    """
    rows = []
    for name in names or tuple(PERTURBATIONS):
        if name not in PERTURBATIONS:
            raise ValueError(f"names: unknown perturbation {name!r}; allowed {list(PERTURBATIONS)}")
        perturbation, model_fn = PERTURBATIONS[name]
        # an independent model is compiled once per row; every run gets its own copy, since a
        # perturbation writes into the model
        model = model_fn() if model_fn is not None else None
        for v in speeds:
            falls, vxs, errors, yaws = 0, [], [], []
            for k in range(starts):
                sim = Sim2Sim(policy, model=copy.copy(model) if model is not None else None,
                              perturbation=perturbation, seed=seed + k)
                log = sim.run(np.array([v, 0.0, 0.0]), seconds)
                if log.fell:
                    falls += 1
                    continue
                half = log.base_lin_vel_body[len(log) // 2:]
                vxs.append(float(np.mean(half[:, 0])))
                errors.append(abs(vxs[-1] - v) / v)
                yaws.append(float(np.mean(np.abs(log.base_ang_vel_body[len(log) // 2:, 2]))))
            err = max(errors) if errors else float("nan")
            rows.append(Row(name=name, speed=v, starts=starts, falls=falls,
                            vx_mean=float(np.mean(vxs)) if vxs else float("nan"), error=err,
                            yaw_rate=float(np.mean(yaws)) if yaws else float("nan"),
                            passed=falls == 0 and err <= tolerance))
            if on_row is not None:
                on_row(rows[-1])
    return rows


def format_table(rows: list[Row]) -> str:
    """A Markdown table: one line per perturbation, per speed `worst error % (falls/starts)`
    (`all N fall` where every start fell)."""
    speeds = sorted({r.speed for r in rows})
    names = list(dict.fromkeys(r.name for r in rows))
    lines = ["| perturbation | " + " | ".join(f"v̂ {v:g} m/s" for v in speeds) + " |",
             "|---|" + "---|" * len(speeds)]
    for n in names:
        cells = []
        for v in speeds:
            r = next(r for r in rows if r.name == n and r.speed == v)
            if r.falls == r.starts:  # no run to measure tracking on
                cells.append(f"all {r.starts} fall ✗")
            else:
                cells.append(f"{100 * r.error:.0f} % ({r.falls}/{r.starts} falls){'' if r.passed else ' ✗'}")
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
