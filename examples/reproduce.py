"""Reproduce the paper's Section IV from trained policies and write a report.

    python examples/reproduce.py runs/sweep [more run or policy dirs]    # writes runs/sweep/report/

For every policy found (a directory holding policy.npz; a sweep's run directory holds one
per α), in one batched MJX program per experiment:

  1. CoT and tracking vs commanded v_x, 0.1 … 2.5 m/s (Fig. 4a),
  2. CoT (generalized distance) vs commanded ω_z, −2.5 … 2.5 rad/s (Fig. 4b),
  3. gait diagram under a v_x ramp 0 → 2.5 m/s at 0.5 m/s² (Fig. 2 for α 1.0, Fig. 5 for α 0),
  4. circle tracking, v_x 1.0 m/s, ω_z 0.5 rad/s, a semicircle of radius 2 m (Fig. 7),

then writes OUT/report.md (one row per claim: the claim, our measurement, holds or not),
OUT/results.json and the figures (PNG + SVG). OUT defaults to report/ in the directory that
holds the policies, or runs/report/NAME for a policy shipped inside the egait package (nothing
is written into the package); an OUT that holds files already (such as the shipped report/) is
left alone unless --force. Every stage prints a line when it starts and when it ends, and an
experiment without policies among the ones given says that it is skipped.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import numpy as np

from egait import cli  # noqa: E402


def policy_files(paths) -> list[str]:
    """The policy.npz files that `paths` name: a policy.npz itself, a directory holding one,
    or a directory whose subdirectories hold one each (a sweep). Raises ValueError for a
    path that names none."""
    files = []
    for p in paths:
        if not os.path.exists(p):
            raise ValueError(f"{p} does not exist")
        if os.path.isfile(p):
            if not p.endswith(".npz"):
                raise ValueError(f"{p} is not a policy.npz (reproduce evaluates the JAX policy, not an export)")
            files.append(p)
        elif os.path.isfile(os.path.join(p, "policy.npz")):
            files.append(os.path.join(p, "policy.npz"))
        else:
            found = sorted(glob.glob(os.path.join(p, "*", "policy.npz")))
            if not found:
                raise ValueError(f"{p} holds no policy.npz, nor do its subdirectories")
            files += found
    return files


def experiment_of(cfg) -> str:
    """Which of the paper's experiments a policy trained with TrainConfig `cfg` belongs to:
    "go1_flat" (Section IV-A to C), "go1_rough" (IV-D, the rough slope) or "anymal_flat" (IV-C,
    ANYmal-C)."""
    if cfg.env.robot == "anymal_c":
        return "anymal_flat"
    return "go1_flat" if cfg.env.terrain == "flat" else "go1_rough"


def policy_label(pol):
    """A policy's key within its experiment: α_en for Go1; for ANYmal-C its reward,
    "legged_gym" (legged_gym's own additive reward) or "energy" (the paper's)."""
    if experiment_of(pol.config) == "anymal_flat":
        return "legged_gym" if pol.config.env.reward.composition == "additive" else "energy"
    return float(pol.config.env.reward.alpha)


def find_experiments(paths):
    """{experiment: {label: Policy}} of the policies that `paths` name (see `policy_files`,
    `experiment_of`, `policy_label`), Go1's sorted by α. Raises ValueError for a file that is
    not a policy, or for two policies of one experiment with the same label."""
    from egait import policy_io

    found, where = {}, {}
    for f in policy_files(paths):
        try:
            pol = policy_io.load_policy(f)
        except (OSError, ValueError) as e:
            raise ValueError(str(e)) from None
        exp, label = experiment_of(pol.config), policy_label(pol)
        if label in found.setdefault(exp, {}):
            what, per = (f"α {label:g}", "α") if isinstance(label, float) else (f"the {label} reward", "reward")
            raise ValueError(f"{where[exp, label]} and {f} both have {what}: the report compares one policy per {per} "
                             f"and experiment ({exp}); pass the directories of one of them")
        found[exp][label], where[exp, label] = pol, f
    return {e: dict(sorted(p.items())) if e != "anymal_flat" else p for e, p in found.items()}


def find_policies(paths):
    """{α_en: Policy} of the flat-ground Go1 policies that `paths` name (`find_experiments`)."""
    return find_experiments(paths).get("go1_flat", {})


def default_out(paths) -> str:
    """report/ beside the policies: in the directory that holds all of `paths` (a sweep's
    run directory, or the one directory given); runs/report/NAME where that directory lies
    inside the egait package (a shipped policy)."""
    dirs = [os.path.abspath(p if os.path.isdir(p) else os.path.dirname(p)) for p in paths]
    holder = os.path.commonpath(dirs) if len(dirs) > 1 else dirs[0]
    if cli.inside_package(holder):
        return os.path.join("runs", "report", os.path.basename(holder))
    return cli.typed_path(os.path.join(holder, "report"))


# why an experiment of the report has no section, when none of the policies given is of it
SKIPPED = {"go1_flat": "no Go1 policy trained on flat ground", "go1_rough": "no Go1 policy trained on a terrain",
           "anymal_flat": "no ANYmal-C policy"}


def _stage(say, what: str, fn, *args, **kwargs):
    """Runs fn(*args, **kwargs), saying what it does before (`say`, a print-like function or
    None) and how long it took after."""
    if say is None:
        return fn(*args, **kwargs)
    t0 = time.monotonic()
    say(f"  {what}…")
    out = fn(*args, **kwargs)
    say(f"  {what}: {time.monotonic() - t0:.0f} s")
    return out


def run_all(policies, seconds=10.0, settle_s=2.0, say=None):
    """The flat-ground Go1 experiments (Fig. 2, 4a, 4b, 5, 7) of `policies` ({α: Policy});
    `say` (print-like, or None) reports each stage as it starts and ends."""
    import jax

    from egait import eval as ev
    from egait import gait as gait_lib
    from egait.env import make_env

    alphas = list(policies)
    first = policies[alphas[0]]
    cfg = first.config.env
    dt = cfg.control_dt
    stacked = ev.stack_params(list(policies.values()))
    key = jax.random.PRNGKey(0)

    def run(commands, seconds_total):
        env = make_env(ev.eval_config(cfg, seconds_total))
        return env, ev.rollout_many(env, first.nets, stacked, commands, key)

    steps = int(round(seconds / dt))
    n = f"{len(alphas)} {'policy' if len(alphas) == 1 else 'policies'}"
    out = {"alphas": alphas}
    speeds = np.round(np.arange(0.1, 2.51, 0.1), 2)
    env, ros = _stage(say, f"speed sweep: {len(speeds)} commands × {n}, {seconds:g} s each", run,
                      _speed_commands(speeds, steps), seconds)
    mass = env.robot.nominal_mass
    out["speed"] = {a: ev.summarize(ro, mass, settle_s) for a, ro in zip(alphas, ros)}
    rates = np.round(np.arange(-2.5, 2.51, 0.2), 2)
    c = np.repeat(np.stack([0 * rates, 0 * rates, rates], -1)[:, None].astype(np.float32), steps, 1)
    _, ros = _stage(say, f"yaw sweep: {len(rates)} commands × {n}", run, c, seconds)
    out["yaw"] = {a: ev.summarize(ro, mass, settle_s, spin=True) for a, ro in zip(alphas, ros)}
    # ramp
    c = ev.ramp_commands(dt, settle_s)
    _, ros = _stage(say, f"v_x ramp (gait diagrams): {c.shape[1] * dt:g} s × {n}", run, c, c.shape[1] * dt)
    out["ramp"] = {a: ro for a, ro in zip(alphas, ros)}
    out["ramp_timeline"] = {a: gait_lib.gait_over_time(ro.contacts[0, int(settle_s / dt):], dt, window_s=2.0)
                            for a, ro in zip(alphas, ros)}
    # circle: the paper's predefined circle, the same for every policy (`eval.circle_centre`)
    c = ev.circle_commands(dt, settle_s)
    circles = _stage(say, f"circle: {c.shape[1] * dt:g} s × {n}", ev.circle_many, list(policies.values()), settle_s)
    out["circle"] = {a: rs[0] for a, rs in zip(alphas, circles)}
    return out


def _speed_commands(speeds, steps):
    speeds = np.asarray(speeds, np.float32)
    return np.repeat(np.stack([speeds, 0 * speeds, 0 * speeds], -1)[:, None], steps, 1)


def run_terrain(policies, seconds=10.0, settle_s=2.0, level=None, say=None):
    """The rough-slope experiment: straight walking at TERRAIN_SPEEDS for every policy, each
    command starting on the same tile of the policies' terrain map (row `level`, default the
    middle difficulty; column 0). Returns {"speed": {α: [CommandResult]}, "tile": (row, col)}.
    `say`: as for `run_all`."""
    import jax

    from egait import eval as ev
    from egait.env import make_env

    first = next(iter(policies.values()))
    env = make_env(ev.eval_config(first.config.env, seconds))
    tile = (env.terrain_config.num_rows // 2 if level is None else level, 0)
    steps = int(round(seconds / env.config.control_dt))
    ros = _stage(say, f"speed sweep on tile {tile}: {len(TERRAIN_SPEEDS)} commands × {len(policies)} policies",
                 ev.rollout_many, env, first.nets, ev.stack_params(list(policies.values())),
                 _speed_commands(TERRAIN_SPEEDS, steps), jax.random.PRNGKey(0), tile=tile)
    mass = env.robot.nominal_mass
    return {"speed": {a: ev.summarize(ro, mass, settle_s) for a, ro in zip(policies, ros)}, "tile": tile,
            "difficulty": tile[0] / env.terrain_config.num_rows}


def run_anymal(policies, seconds=10.0, settle_s=2.0, say=None):
    """The ANYmal-C experiment: straight walking at ANYMAL_SPEEDS and a v_x ramp 0 → 1 m/s at
    0.25 m/s² (the gait diagram), for both rewards. Returns {"speed": {label: [CommandResult]},
    "ramp": {label: Rollout}, "ramp_timeline": {label: GaitTimeline}}. `say`: as for `run_all`."""
    import jax

    from egait import eval as ev
    from egait import gait as gait_lib
    from egait.env import make_env

    first = next(iter(policies.values()))
    cfg, key, stacked = first.config.env, jax.random.PRNGKey(0), ev.stack_params(list(policies.values()))
    dt = cfg.control_dt
    env = make_env(ev.eval_config(cfg, seconds))
    ros = _stage(say, f"speed sweep: {len(ANYMAL_SPEEDS)} commands × {len(policies)} policies", ev.rollout_many, env,
                 first.nets, stacked, _speed_commands(ANYMAL_SPEEDS, int(round(seconds / dt))), key)
    out = {"speed": {k: ev.summarize(ro, env.robot.nominal_mass, settle_s) for k, ro in zip(policies, ros)}}
    c = ev.ramp_commands(dt, settle_s, v_max=1.0, accel=0.25)
    env = make_env(ev.eval_config(cfg, c.shape[1] * dt))
    ros = _stage(say, f"v_x ramp (gait diagrams): {c.shape[1] * dt:g} s", ev.rollout_many, env, first.nets, stacked,
                 c, key)
    out["ramp"] = dict(zip(policies, ros))
    out["ramp_timeline"] = {k: gait_lib.gait_over_time(ro.contacts[0, int(settle_s / dt):], dt, window_s=2.0)
                            for k, ro in zip(policies, ros)}
    return out


def _moving(r) -> bool:
    """The robot walked: did not fall and covered at least half its forward command."""
    return (not r.fell) and r.mean_vx >= 0.5 * r.command[0]


def _turning(r) -> bool:
    """The robot turned: did not fall and reached at least half its yaw-rate command."""
    cmd = r.command[2]
    return (not r.fell) and cmd != 0 and r.mean_wz * np.sign(cmd) >= 0.5 * abs(cmd)


def _band(results, lo, hi):
    return [r for r in results if lo - 1e-6 <= r.command[0] <= hi + 1e-6]


WALKS = ("four_beat_walk", "two_beat_walk")
TROTS = ("trot",)
FLY = ("fly_trot",)


def _cot_claim(claim, rs0, rs1, followed, verb, what, target=0.7, names=("α0", "α1.0")):
    """(claim, measurement, holds) for 'policy 1 costs ≤ target × policy 0' (α 1.0 against α 0
    by default) over the commands both followed."""
    both = [(r0, r1) for r0, r1 in zip(rs0, rs1) if followed(r0) and followed(r1)]
    n0, n1 = names
    if len(both) < len(rs0) / 2:
        return (claim, f"not testable: both policies {verb} at only {len(both)} of {len(rs0)} commands "
                       f"({n0} at {sum(map(followed, rs0))}, {n1} at {sum(map(followed, rs1))})", None)
    c0 = float(np.mean([r0.cot_j_per_m for r0, _ in both]))
    c1 = float(np.mean([r1.cot_j_per_m for _, r1 in both]))
    return (claim, f"{what} over the {len(both)} commands both {verb}: {n0} {c0:.1f} J/m, {n1} {c1:.1f} J/m, "
                   f"ratio {c1 / c0:.2f}", bool(c1 / c0 <= target))


def _small_alpha_claim(rs0, rs_small, rs1):
    """(claim, measurement, holds) for the paper's "when the weight is small (like 0.0 or 0.5),
    the effect of energy regularization is minor, so the policy has a much higher CoT": over
    the commands all three policies walk, α 0.5 makes at most half of α 1.0's CoT saving
    over α 0 (its CoT is nearer α 0's than α 1.0's)."""
    claim = ("A small α_en (0.5) has a minor effect: its CoT stays much higher than α 1.0's (target: α 0.5 makes "
             "≤ half of α 1.0's saving over α 0, mean over 0.5–2.0 m/s)")
    every = [rs for rs in zip(rs0, rs_small, rs1) if all(_moving(r) for r in rs)]
    if len(every) < len(rs0) / 2:
        return (claim, f"not testable: all three policies walk at only {len(every)} of {len(rs0)} commands", None)
    c0, cs, c1 = (float(np.mean([rs[i].cot_j_per_m for rs in every])) for i in range(3))
    if c1 >= c0:
        return (claim, f"not testable: α 1.0 saves nothing over α 0 (mean CoT {c0:.1f} vs {c1:.1f} J/m)", None)
    share = (c0 - cs) / (c0 - c1)
    return (claim, f"mean CoT over the {len(every)} commands all three walk: α0 {c0:.1f}, α0.5 {cs:.1f}, α1.0 "
                   f"{c1:.1f} J/m; α 0.5 makes {100 * share:.0f} % of α 1.0's saving", bool(share <= 0.5))


def claims(out):
    """One (claim, measurement, holds) row per claim of the paper; holds is True, False, or
    None when the policies did not walk enough for the claim to be tested (a standing robot
    has no CoT, no gait and a small circle error, and must not count as evidence)."""
    rows = []
    a = out["speed"]
    if 0.0 in a and 1.0 in a:
        rows.append(_cot_claim(
            "CoT drops considerably once α_en reaches 1.0 (target: α 1.0 ≤ 0.7× α 0, mean over 0.5–2.0 m/s)",
            _band(a[0.0], 0.5, 2.0), _band(a[1.0], 0.5, 2.0), _moving, "walk", "mean CoT"))
    if 0.0 in a and 0.5 in a and 1.0 in a:
        rows.append(_small_alpha_claim(*(_band(a[x], 0.5, 2.0) for x in (0.0, 0.5, 1.0))))
    y = out.get("yaw", {})
    if 0.0 in y and 1.0 in y:
        spin = lambda rs: [r for r in rs if 0.5 - 1e-6 <= abs(r.command[2]) <= 2.5 + 1e-6]
        rows.append(_cot_claim(
            "CoT of spinning drops once α_en reaches 1.0 (target: α 1.0 ≤ 0.7× α 0, mean over 0.5 ≤ |ω_z| ≤ 2.5)",
            spin(y[0.0]), spin(y[1.0]), _turning, "turn", "mean CoT (generalized distance)"))
    if 1.0 in a:
        bands = {"≤0.6 m/s": _band(a[1.0], 0.1, 0.6), "0.8–1.5": _band(a[1.0], 0.8, 1.5),
                 "≥1.8": _band(a[1.0], 1.8, 2.5)}
        walked = {k: [r.gait for r in v if _moving(r)] for k, v in bands.items()}
        text = "; ".join(f"{k}: {_count(walked[k])} (walks at {len(walked[k])} of {len(bands[k])})" for k in bands)
        text += "; sequence " + gait_sequence(a[1.0])
        claim = "α 1.0 changes gait with speed: walk at low speed → trot → fly-trot at high speed"
        if any(len(walked[k]) < len(bands[k]) / 2 for k in bands):
            rows.append((claim, "not testable: " + text, None))
        else:
            low, mid, high = walked.values()
            ok = (any(x in WALKS for x in low) and any(x in TROTS + FLY for x in mid) and any(x in FLY for x in high))
            rows.append((claim, text, ok))
    if 0.0 in a:
        band = _band(a[0.0], 0.3, 2.5)
        gaits = [r.gait for r in band if _moving(r)]
        claim = "α 0 bounces (pronk/bound) across speeds"
        if len(gaits) < len(band) / 2:
            rows.append((claim, f"not testable: α 0 walks at only {len(gaits)} of {len(band)} commands ≥ 0.3 m/s",
                         None))
        else:
            frac = float(np.mean([x in ("pronk", "bound") for x in gaits]))
            rows.append((claim, f"gaits ≥0.3 m/s: {_count(gaits)}; bouncing fraction {frac:.2f}", bool(frac >= 0.5)))
    if 1.5 in a:
        hi = _band(a[1.5], 1.9, 2.5)
        low = _band(a[1.5], 0.5, 1.5)
        tracked_low = [r for r in low if not r.fell and r.tracking_error_vx <= 0.2]
        lost = [r.fell or r.mean_vx < 0.9 * r.command[0] for r in hi]
        claim = "α 1.5 loses velocity tracking at high speed (paper: no motion above 1.9 m/s)"
        text = ("v_x ≥ 1.9: achieved " + ", ".join(f"{r.command[0]:.1f}→{r.mean_vx:.2f}" for r in hi)
                + f"; tracks (±20%) {len(tracked_low)} of {len(low)} commands in 0.5–1.5 m/s")
        if not tracked_low:
            rows.append((claim, "not testable: α 1.5 tracks no speed at all; " + text, None))
        else:
            rows.append((claim, text, bool(all(lost))))
    c = out["circle"]
    if 0.0 in c and 1.0 in c:
        claim = "α 1.0 accumulates less circle error than α 0 (Fig. 7)"
        text = "; ".join(f"{name} Σe {c[x].accumulated:.1f} m·step, swept {np.degrees(c[x].swept):.0f}° of 180°, "
                         f"radius {c[x].fit_radius:.2f} m (v_x {c[x].mean_vx:.2f} m/s, ω_z {c[x].mean_wz:.2f} rad/s)"
                         for name, x in (("α0", 0.0), ("α1.0", 1.0)))
        text += f" (from the predefined R {c[0.0].radius:g} m circle, {len(c[0.0].error)} steps)"
        made_turn = all(not c[x].fell and c[x].swept >= 0.5 * np.pi for x in (0.0, 1.0))
        rows.append((claim, text if made_turn else "not testable (a policy made less than half the turn): " + text,
                     bool(c[1.0].accumulated < c[0.0].accumulated) if made_turn else None))
    return rows


BOUNCES = ("pronk", "bound")
# the rough-slope sweep (Fig. 3c: "from 0.3 to 1.5 m/s with 0.1 common gap") and ANYmal-C's,
# within its training range of legged_gym's flat |v_x| <= 1 m/s
TERRAIN_SPEEDS = tuple(np.round(np.arange(0.3, 1.51, 0.1), 2))
ANYMAL_SPEEDS = tuple(np.round(np.arange(0.1, 1.01, 0.1), 2))
# "lower CoT" claims of the terrain and ANYmal-C experiments: at least 10 % lower
LOWER_COT = 0.9


def _gait_share_claim(claim, results, gaits, what):
    """(claim, measurement, holds): at least half the commands a policy followed show one of `gaits`."""
    followed = [r.gait for r in results if _moving(r)]
    if len(followed) < len(results) / 2:
        return (claim, f"not testable: the policy walks at only {len(followed)} of {len(results)} commands", None)
    frac = float(np.mean([g in gaits for g in followed]))
    return (claim, f"gaits: {_count(followed)}; {what} fraction {frac:.2f}", bool(frac >= 0.5))


def terrain_claims(out):
    """The rough-slope rows (Section IV-D, Fig. 3c and 8): out["speed"] = {α: [CommandResult]} over
    TERRAIN_SPEEDS on the rough slope. One (claim, measurement, holds) row per claim."""
    a, rows = out["speed"], []
    if 0.0 in a and 1.0 in a:
        rows.append(_cot_claim(
            f"On the rough slope α 1.0 costs less than α 0 (target: α 1.0 ≤ {LOWER_COT}× α 0, mean over 0.3–1.5 m/s)",
            a[0.0], a[1.0], _moving, "walk", "mean CoT", target=LOWER_COT))
    if 1.0 in a:
        rows.append(_gait_share_claim("On the rough slope α 1.0 trots (at least half the speeds it follows)",
                                      a[1.0], TROTS + FLY, "trotting"))
    if 0.0 in a:
        rows.append(_gait_share_claim(
            "On the rough slope α 0 bounces (pronk/bound at least half the speeds it follows)", a[0.0], BOUNCES,
            "bouncing"))
    return rows


def anymal_claims(out):
    """The ANYmal-C rows (Fig. 3d and 6): out["speed"] = {"legged_gym": [...], "energy": [...]} over
    ANYMAL_SPEEDS, from legged_gym's own flat reward and the paper's energy reward (α 1.0)."""
    a, rows = out["speed"], []
    if "legged_gym" in a and "energy" in a:
        rows.append(_cot_claim(
            f"ANYmal-C: the energy reward costs less than legged_gym's reward (target: ≤ {LOWER_COT}×, mean over "
            "0.3–1.0 m/s)", _band(a["legged_gym"], 0.3, 1.0), _band(a["energy"], 0.3, 1.0), _moving, "walk",
            "mean CoT", target=LOWER_COT, names=("legged_gym", "energy")))
    if "energy" in a:
        low, high = _band(a["energy"], 0.1, 0.4), _band(a["energy"], 0.7, 1.0)
        walked = {"≤0.4 m/s": [r.gait for r in low if _moving(r)], "≥0.7 m/s": [r.gait for r in high if _moving(r)]}
        text = "; ".join(f"{k}: {_count(v)}" for k, v in walked.items()) + "; sequence " + gait_sequence(a["energy"])
        claim = "ANYmal-C with the energy reward walks at low speed and trots at higher speed"
        if len(walked["≤0.4 m/s"]) < len(low) / 2 or len(walked["≥0.7 m/s"]) < len(high) / 2:
            rows.append((claim, "not testable: " + text, None))
        else:
            rows.append((claim, text, bool(any(g in WALKS for g in walked["≤0.4 m/s"])
                                           and any(g in TROTS + FLY for g in walked["≥0.7 m/s"]))))
    return rows


def gait_sequence(results) -> str:
    """The gaits of a speed sweep in order of speed, with the speed range of each run of
    equal labels, e.g. 'two_beat_walk 0.1–0.6, trot 0.7–1.5, fly_trot 1.6–2.5' (commands the
    robot did not follow are left out)."""
    runs = []
    for r in sorted((r for r in results if _moving(r)), key=lambda r: r.command[0]):
        if runs and runs[-1][0] == r.gait:
            runs[-1][2] = r.command[0]
        else:
            runs.append([r.gait, r.command[0], r.command[0]])
    return ", ".join(f"{g} {lo:.1f}–{hi:.1f}" if hi > lo else f"{g} {lo:.1f}" for g, lo, hi in runs) or "none"


HOLDS = {True: "yes", False: "no", None: "not testable"}


def _count(labels):
    u, n = np.unique(labels, return_counts=True) if labels else ([], [])
    return ", ".join(f"{x} ×{k}" for x, k in zip(u, n)) or "none"


def _flat_section(out, out_dir):
    """The flat-ground Go1 part: (report lines, figure paths, claim rows, results.json entries)."""
    from egait import plots

    figs = []
    figs += plots.plot_cot_vs_speed(_speed_curves(out["speed"]), os.path.join(out_dir, "cot_vs_speed"))
    curves = {a: plots.SweepCurve(command=np.array([r.command[2] for r in rs]),
                                  cot=np.array([r.cot_j_per_m if _turning(r) else np.nan for r in rs]),
                                  achieved=np.array([r.mean_wz for r in rs])) for a, rs in out["yaw"].items()}
    figs += plots.plot_cot_vs_yaw(curves, os.path.join(out_dir, "cot_vs_yaw"))
    for a in (1.0, 0.0):
        if a in out["ramp"]:
            ro = out["ramp"][a]
            start = int(round(2.0 / ro.dt))
            figs += plots.plot_gait_diagram(ro.contacts[0, start:], ro.dt, os.path.join(out_dir, f"gait_alpha_{a:g}"),
                                            command_speed=ro.command[0, start:, 0],
                                            labels=out["ramp_timeline"][a])
    figs += plots.plot_circle(out["circle"], os.path.join(out_dir, "circle"))
    rows = claims(out)
    results = {
        "speed_sweep": {str(a): [r.to_dict() for r in rs] for a, rs in out["speed"].items()},
        "yaw_sweep": {str(a): [r.to_dict() for r in rs] for a, rs in out["yaw"].items()},
        "ramp_gaits": {str(a): tl.segments() for a, tl in out["ramp_timeline"].items()},
        "circle": {str(a): c.to_dict() for a, c in out["circle"].items()},
        "claims": [{"claim": c, "measured": m, "holds": h} for c, m, h in rows],
        "training": {str(a): t for a, t in out.get("training", {}).items()},
    }
    lines = ["## Go1 on flat ground", "",
             f"Policies: α_en ∈ {out['alphas']}. Deterministic policy, randomization and noise off, 10 s per command "
             "(2 s settling, 8 s measured). CoT = mean mechanical power Σ|τ||q̇| / net forward speed (J/m); for "
             "spinning, over the paper's generalized distance (0.5 m per rad).", ""]
    lines += _claims_table(rows)
    lines += _training_table(out.get("training"))
    lines += ["", "### CoT vs speed (J/m; — where the robot covered less than half its command; F = fell)", ""]
    lines += _cot_table(out["speed"], out["alphas"])
    return lines, figs, rows, results


def _claims_table(rows):
    head = ["| claim | our measurement | holds |", "|---|---|---|"]
    return head + [f"| {c} | {m} | {HOLDS[h]} |" for c, m, h in rows]


def _label(key) -> str:
    return f"α {key:g}" if isinstance(key, float) else str(key)


def training_of(pol) -> dict:
    """A policy's training record for the report: iteration, env steps and device from its
    file, and (from its run's log, `train_log.training_summary`) the program's wall time over
    all its pieces, compiles included, and the device time per policy of the program."""
    from egait import train_log

    meta = pol.metadata
    out = {f: meta.get(f) for f in ("iteration", "env_steps", "device")}
    if "policies_in_program" in meta:  # stamped by the trainer: wall_s is over all pieces
        return out | {"wall_s": meta["wall_s"], "compile_s": meta.get("compile_s"), "launches": meta.get("launches"),
                      "policies_in_program": meta["policies_in_program"],
                      "device_s_per_policy": meta["wall_s"] / meta["policies_in_program"]}
    summary = train_log.training_summary(os.path.dirname(pol.path)) if pol.path else None
    return out | (summary or {"wall_s": meta.get("wall_s")})


def _training_table(training):
    if not training:
        return []
    lines = ["", "| policy | PPO iterations | env steps | policies in the program | training wall time, all pieces "
             "(compile) | device time per policy | device |", "|---|---|---|---|---|---|---|"]
    for a, t in training.items():
        minutes = lambda k, t=t: f"{float(t[k]) / 60:.1f} min" if t.get(k) is not None else "unknown"
        pieces = f", {t['launches']} pieces" if (t.get("launches") or 1) > 1 else ""
        lines.append(f"| {_label(a)} | {t['iteration']} | {float(t['env_steps'] or 0):.3g} | "
                     f"{t.get('policies_in_program') or 'unknown'} | {minutes('wall_s')} ({minutes('compile_s')}"
                     f"{pieces}) | {minutes('device_s_per_policy')} | {t['device'] or 'unknown'} |")
    return lines


def _cot_table(speed, keys):
    lines = ["| v_x cmd | " + " | ".join(_label(a) for a in keys) + " |", "|---|" + "---|" * len(keys)]
    for i, v in enumerate(speed[keys[0]]):
        cells = []
        for a in keys:
            r = speed[a][i]
            cot = f"{r.cot_j_per_m:.0f}" if _moving(r) else "—"
            cells.append(f"{cot} ({r.mean_vx:.2f} m/s, {r.gait}){' F' if r.fell else ''}")
        lines.append(f"| {v.command[0]:.1f} | " + " | ".join(cells) + " |")
    return lines


def _speed_curves(speed):
    from egait import plots

    return {a: plots.SweepCurve(command=np.array([r.command[0] for r in rs]),
                                cot=np.array([r.cot_j_per_m if _moving(r) else np.nan for r in rs]),
                                achieved=np.array([r.mean_vx for r in rs])) for a, rs in speed.items()}


def _terrain_section(out, out_dir):
    """The rough-slope part (Fig. 3c, 8): (lines, figures, claim rows, results entries)."""
    from egait import plots

    figs = list(plots.plot_cot_vs_speed(_speed_curves(out["speed"]), os.path.join(out_dir, "cot_vs_speed_rough")))
    rows = terrain_claims(out)
    keys = list(out["speed"])
    row, col = out["tile"]
    lines = ["## Go1 on the rough slope", "",
             f"Policies: α_en ∈ {keys}, trained on the rough slope. Every command starts on the tile of row {row} "
             f"(difficulty {out.get('difficulty', float('nan')):.1f}), column {col}, and walks straight ahead "
             "across the map; otherwise as on flat ground.", ""]
    lines += _claims_table(rows) + _training_table(out.get("training"))
    lines += ["", "### CoT vs speed on the rough slope (J/m)", ""] + _cot_table(out["speed"], keys)
    results = {"speed_sweep": {str(a): [r.to_dict() for r in rs] for a, rs in out["speed"].items()},
               "tile": list(out["tile"]), "claims": [{"claim": c, "measured": m, "holds": h} for c, m, h in rows],
               "training": {str(a): t for a, t in out.get("training", {}).items()}}
    return lines, figs, rows, results


def _anymal_section(out, out_dir):
    """The ANYmal-C part (Fig. 3d, 6): (lines, figures, claim rows, results entries)."""
    from egait import plots

    figs = list(plots.plot_cot_vs_speed(_speed_curves(out["speed"]), os.path.join(out_dir, "cot_vs_speed_anymal")))
    for k, ro in out["ramp"].items():
        start = int(round(2.0 / ro.dt))
        figs += plots.plot_gait_diagram(ro.contacts[0, start:], ro.dt, os.path.join(out_dir, f"gait_anymal_{k}"),
                                        command_speed=ro.command[0, start:, 0], labels=out["ramp_timeline"][k])
    rows = anymal_claims(out)
    keys = list(out["speed"])
    lines = ["## ANYmal-C on flat ground", "",
             "Policies: `legged_gym` (legged_gym's own flat ANYmal-C reward, additive, with feet_air_time) and "
             "`energy` (the paper's reward, σ_en,x 1000, σ_en,z 500, α_en 1.0). Gait diagrams under a v_x ramp "
             "0 → 1 m/s at 0.25 m/s².", ""]
    lines += _claims_table(rows) + _training_table(out.get("training"))
    lines += ["", "### CoT vs speed, ANYmal-C (J/m)", ""] + _cot_table(out["speed"], keys)
    results = {"speed_sweep": {k: [r.to_dict() for r in rs] for k, rs in out["speed"].items()},
               "ramp_gaits": {k: tl.segments() for k, tl in out["ramp_timeline"].items()},
               "claims": [{"claim": c, "measured": m, "holds": h} for c, m, h in rows],
               "training": {k: t for k, t in out.get("training", {}).items()}}
    return lines, figs, rows, results


def write_report(out, out_dir, terrain=None, anymal=None):
    """Writes OUT/report.md, OUT/results.json and the figures for the experiments given (`out`:
    flat-ground Go1 from `run_all`, `terrain` from `run_terrain`, `anymal` from `run_anymal`;
    each may be None). Returns every claim row."""
    os.makedirs(out_dir, exist_ok=True)
    lines, figs, rows, results = ["# egait reproduction of Liang, Sun, Zhu et al. (Section IV)", ""], [], [], {}
    for name, part, section in (("go1_flat", out, _flat_section), ("go1_rough", terrain, _terrain_section),
                                ("anymal_flat", anymal, _anymal_section)):
        if part is None:
            continue
        part_lines, part_figs, part_rows, results[name] = section(part, out_dir)
        lines += part_lines + [""]
        figs += part_figs
        rows += part_rows
    lines += ["Figures: " + ", ".join(os.path.basename(f) for f in figs if f.endswith(".png"))]
    with open(os.path.join(out_dir, "results.json"), "w") as fh:
        json.dump(results, fh, indent=1, default=float)
    with open(os.path.join(out_dir, "report.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    return rows


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", help="run or policy directories, or policy.npz files")
    p.add_argument("--out", default=None, help="the report directory: new or empty (default: report/ in the "
                                               "directory that holds the policies)")
    p.add_argument("--force", action="store_true", help="write into an --out that holds files (replacing a report)")
    p.add_argument("--seconds", type=cli.number(2.0, above=True), default=10.0,
                   help="per command, the first 2 s settling (default 10)")
    return p


def main(argv=None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    try:
        policy_files(args.runs)  # names a bad path before anything loads
    except ValueError as e:
        cli.fail(p, "runs", str(e))
    out_dir = args.out or default_out(args.runs)
    if cli.inside_package(out_dir):
        cli.fail(p, "--out", f"{out_dir} lies inside the egait package, which reports are not written into: choose "
                             "an --out under runs/ or elsewhere")
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        cli.fail(p, "--out", f"{out_dir} is a file, not a directory")
    if os.path.isdir(out_dir) and os.listdir(out_dir) and not args.force:
        cli.fail(p, "--out", f"{out_dir} already holds files: pass --force to replace the report there, or choose "
                             "a new --out")
    try:
        experiments = find_experiments(args.runs)
    except ValueError as e:
        cli.fail(p, "runs", str(e))
    parts = {}
    say = lambda line: print(line, flush=True)
    for exp, run in (("go1_flat", run_all), ("go1_rough", run_terrain), ("anymal_flat", run_anymal)):
        if exp not in experiments:
            print(f"{exp}: skipped ({SKIPPED[exp]} among {' '.join(args.runs)})", flush=True)
        else:
            policies = experiments[exp]
            print(f"{exp}: {[_label(k) for k in policies]} (each stage compiles one batched MJX program first)",
                  flush=True)
            parts[exp] = run(policies, seconds=args.seconds, say=say)
            parts[exp]["training"] = {k: training_of(pol) for k, pol in policies.items()}
    print(f"writing the report and its figures to {out_dir}", flush=True)
    rows = write_report(parts.get("go1_flat"), out_dir, terrain=parts.get("go1_rough"),
                        anymal=parts.get("anymal_flat"))
    for c, m, h in rows:
        print(f"[holds: {HOLDS[h]}] {c}\n    {m}")
    print(f"report: {os.path.join(out_dir, 'report.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
