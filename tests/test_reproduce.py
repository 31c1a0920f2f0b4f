"""The claims table of examples/reproduce.py on hand-made results: a claim holds, fails, or is
not testable when the policies did not walk (a standing robot is no evidence)."""

import importlib.util
import os

import numpy as np
import pytest

from egait.eval import CircleResult, CommandResult

_PATH = os.path.join(os.path.dirname(__file__), "..", "examples", "reproduce.py")
_spec = importlib.util.spec_from_file_location("reproduce", _PATH)
reproduce = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(reproduce)

SPEEDS = np.round(np.arange(0.1, 2.51, 0.1), 2)


def _result(cmd, vx, cot=80.0, gait="trot", fell=False):
    return CommandResult(command=(float(cmd), 0.0, 0.0), mean_vx=float(vx), mean_vy=0.0, mean_wz=0.0,
                         tracking_error_vx=abs(vx - cmd) / max(cmd, 0.1), tracking_error_wz=0.0, fell=fell,
                         mean_power_w=cot * vx, cot_j_per_m=cot, cot=cot / (12.0 * 9.81), gait=gait,
                         duty_factor=(0.5,) * 4, stride_period_s=0.4)


def _circle(accumulated, swept, steps=100):
    """A turn of `swept` rad about the predefined centre (0, 2), accumulated / steps off the
    2 m circle at every step."""
    theta = np.linspace(0, swept, steps)
    r = 2.0 + accumulated / steps
    traj = np.stack([r * np.sin(theta), 2.0 - r * np.cos(theta)], 1)
    return CircleResult(trajectory=traj, heading=theta, vx=np.full(steps, 1.0), wz=np.full(steps, 0.5),
                        centre=np.array([0.0, 2.0]), command=(1.0, 0.5), dt=0.02, fell=False)


def _walker(cot, gait_of=lambda v: "trot", top=2.6):
    return [_result(v, v if v < top else 0.0, cot, gait_of(v) if v < top else "stand") for v in SPEEDS]


def _stander():
    return [_result(v, 0.0, 300.0, "stand") for v in SPEEDS]


RATES = np.round(np.arange(-2.5, 2.51, 0.2), 2)


def _spinner(cot, turns=True):
    return [CommandResult(command=(0.0, 0.0, float(w)), mean_vx=0.0, mean_vy=0.0, mean_wz=float(w) if turns else 0.0,
                          tracking_error_vx=0.0, tracking_error_wz=0.0 if turns else 1.0, fell=False,
                          mean_power_w=cot, cot_j_per_m=cot, cot=cot / (12.0 * 9.81), gait="trot",
                          duty_factor=(0.5,) * 4, stride_period_s=0.4) for w in RATES]


def paper_like():
    gait = lambda v: "two_beat_walk" if v <= 0.6 else ("trot" if v <= 1.5 else "fly_trot")
    return {"speed": {0.0: _walker(100.0, lambda v: "pronk"), 1.0: _walker(60.0, gait),
                      1.5: _walker(50.0, top=1.9)},
            "yaw": {0.0: _spinner(100.0), 1.0: _spinner(50.0)},
            "circle": {0.0: _circle(90.0, np.pi), 1.0: _circle(30.0, np.pi)}}


KEYS = ("CoT drops", "CoT of spinning", "α 1.0 changes gait", "α 0 bounces", "α 1.5 loses", "α 1.0 accumulates")


def _key(claim):
    (key,) = [k for k in KEYS if claim.startswith(k)]
    return key


def _arrays(rs):
    """command (n, 3), achieved (n, 3), CoT (J/m), fell and gait of a sweep, as arrays."""
    return (np.array([r.command for r in rs]), np.array([(r.mean_vx, r.mean_vy, r.mean_wz) for r in rs]),
            np.array([r.cot_j_per_m for r in rs]), np.array([r.fell for r in rs]), np.array([r.gait for r in rs]))


def _ratio_decision(rs0, rs1, axis, lo, hi):
    """The paper's CoT claims: over the commands lo ≤ |cmd| ≤ hi that both policies follow (no fall,
    at least half the command in its direction), mean CoT of α 1.0 ≤ 0.7× α 0; None when they
    follow fewer than half of them."""
    (c0, a0, k0, f0, _), (c1, a1, k1, f1, _) = _arrays(rs0), _arrays(rs1)
    mag = np.abs(c0[:, axis])
    band = (mag >= lo - 1e-9) & (mag <= hi + 1e-9)
    follows = lambda c, a, f: ~f & (np.sign(c[:, axis]) * a[:, axis] >= 0.5 * np.abs(c[:, axis])) & (c[:, axis] != 0)
    both = band & follows(c0, a0, f0) & follows(c1, a1, f1)
    if both.sum() < band.sum() / 2:
        return None, None
    ratio = k1[both].mean() / k0[both].mean()
    return bool(ratio <= 0.7), ratio


def reference(out):
    """Each claim's decision computed from the raw numbers, independently of examples/reproduce.py."""
    ref, sp, yaw, circ = {}, out["speed"], out.get("yaw", {}), out["circle"]
    if 0.0 in sp and 1.0 in sp:
        ref["CoT drops"] = _ratio_decision(sp[0.0], sp[1.0], 0, 0.5, 2.0)[0]
    if 0.0 in yaw and 1.0 in yaw:
        ref["CoT of spinning"] = _ratio_decision(yaw[0.0], yaw[1.0], 2, 0.5, 2.5)[0]
    if 1.0 in sp:
        c, a, _, f, g = _arrays(sp[1.0])
        moving = ~f & (a[:, 0] >= 0.5 * c[:, 0])
        bands = [(c[:, 0] <= 0.6 + 1e-9), (c[:, 0] >= 0.8 - 1e-9) & (c[:, 0] <= 1.5 + 1e-9), c[:, 0] >= 1.8 - 1e-9]
        if any((b & moving).sum() < b.sum() / 2 for b in bands):
            ref["α 1.0 changes gait"] = None
        else:
            low, mid, high = (set(g[b & moving]) for b in bands)
            ref["α 1.0 changes gait"] = bool(low & {"four_beat_walk", "two_beat_walk"}
                                             and mid & {"trot", "fly_trot"} and "fly_trot" in high)
    if 0.0 in sp:
        c, a, _, f, g = _arrays(sp[0.0])
        band = c[:, 0] >= 0.3 - 1e-9
        moving = band & ~f & (a[:, 0] >= 0.5 * c[:, 0])
        ref["α 0 bounces"] = (None if moving.sum() < band.sum() / 2
                              else bool(np.isin(g[moving], ["pronk", "bound"]).mean() >= 0.5))
    if 1.5 in sp:
        c, a, _, f, _ = _arrays(sp[1.5])
        low = (c[:, 0] >= 0.5 - 1e-9) & (c[:, 0] <= 1.5 + 1e-9)
        tracks = low & ~f & (np.abs(a[:, 0] - c[:, 0]) <= 0.2 * c[:, 0] + 1e-9)
        high = c[:, 0] >= 1.9 - 1e-9
        ref["α 1.5 loses"] = None if not tracks.any() else bool(np.all(f[high] | (a[high, 0] < 0.9 * c[high, 0])))
    if 0.0 in circ and 1.0 in circ:
        turned = all(not circ[x].fell and circ[x].swept >= np.pi / 2 for x in (0.0, 1.0))
        ref["α 1.0 accumulates"] = bool(circ[1.0].accumulated < circ[0.0].accumulated) if turned else None
    return ref


def check_against_reference(out):
    rows = reproduce.claims(out)
    ref = reference(out)
    assert ref and len(rows) == len(ref), (rows, ref)  # an empty table is a failure, not a pass
    assert {_key(c): h for c, _, h in rows} == ref
    assert all(m.startswith("not testable") == (h is None) for _, m, h in rows)
    return rows


def test_paper_like_results_hold_every_claim():
    out = paper_like()
    rows = check_against_reference(out)
    assert len(rows) == 6
    assert all(h is True for _, _, h in rows), rows
    # by hand: α 0 costs 100 J/m and α 1.0 60 J/m at all 16 commands 0.5, 0.6, …, 2.0 m/s
    assert _ratio_decision(out["speed"][0.0], out["speed"][1.0], 0, 0.5, 2.0) == (True, pytest.approx(0.6))
    assert "16 commands both walk: α0 100.0 J/m, α1.0 60.0 J/m, ratio 0.60" in rows[0][1]
    # 22 of the 26 yaw rates have 0.5 ≤ |ω_z| ≤ 2.5 (all but −0.3, −0.1, 0.1, 0.3); 50 / 100 J/m
    assert "22 commands both turn" in rows[1][1] and "ratio 0.50" in rows[1][1]
    gait_row = next(m for c, m, _ in rows if c.startswith("α 1.0 changes gait"))
    assert "sequence two_beat_walk 0.1–0.6, trot 0.7–1.5, fly_trot 1.6–2.5" in gait_row


def test_the_circle_figure_draws_the_numbers_of_the_table(tmp_path, figures):
    out = {**paper_like(), "alphas": [0.0, 1.0, 1.5], "ramp": {}, "ramp_timeline": {}}
    out["circle"][1.5] = _circle(44.4, 0.8 * np.pi)
    _, figs, rows, results = reproduce._flat_section(out, str(tmp_path))
    assert str(tmp_path / "circle.png") in figs
    fig = next(f for f in figures if f.axes[0].get_title() == "Circle tracking")
    drawn = {line.get_label().split(":")[0]: line.get_ydata()[-1] for line in fig.axes[1].get_lines()}
    table = {f"α_en = {a}": c["accumulated_error"] for a, c in results["circle"].items()}
    assert drawn == table == {"α_en = 0.0": pytest.approx(90.0), "α_en = 1.0": pytest.approx(30.0),
                              "α_en = 1.5": pytest.approx(44.4)}
    row = next(m for c, m, _ in rows if c.startswith("α 1.0 accumulates"))
    assert "α0 Σe 90.0 m·step, swept 180° of 180°, radius 2.90 m (v_x 1.00 m/s, ω_z 0.50 rad/s)" in row
    assert "α1.0 Σe 30.0 m·step" in row
    assert results["circle"]["1.5"]["swept_deg"] == pytest.approx(144.0)
    assert results["circle"]["0.0"]["centre"] == [0.0, 2.0]


def test_spinning_claim_fails_or_is_untestable():
    out = paper_like()
    out["yaw"][1.0] = _spinner(90.0)
    row = next(r for r in check_against_reference(out) if r[0].startswith("CoT of spinning"))
    assert row[2] is False and "ratio 0.90" in row[1]
    out["yaw"][1.0] = _spinner(50.0, turns=False)
    row = next(r for r in check_against_reference(out) if r[0].startswith("CoT of spinning"))
    assert row[2] is None and row[1].startswith("not testable: both policies turn at only 0 of 22 commands")


def test_standing_policies_make_claims_untestable_not_true():
    out = paper_like()
    out["speed"][1.0] = _stander()
    out["speed"][1.5] = _stander()
    out["circle"][1.0] = _circle(5.0, 0.01)  # stood at the circle: tiny error, no turn
    rows = check_against_reference(out)
    held = {c[:20]: h for c, _, h in rows}
    assert held["CoT drops considerab"] is None
    assert held["α 1.0 changes gait w"] is None
    assert held["α 1.5 loses velocity"] is None
    assert held["α 1.0 accumulates le"] is None
    assert held["α 0 bounces (pronk/b"] is True
    assert all("not testable" in m for c, m, h in rows if h is None)


def test_failing_claims_say_no_with_the_numbers():
    out = paper_like()
    out["speed"][1.0] = _walker(120.0, lambda v: "trot")  # costlier than α 0, trots everywhere
    out["speed"][0.0] = _walker(100.0, lambda v: "trot")
    out["speed"][1.5] = _walker(50.0)  # still tracks above 1.9 m/s
    out["circle"][1.0] = _circle(120.0, np.pi)
    rows = check_against_reference(out)
    assert [h for _, _, h in rows] == [False, True, False, False, False, False]
    assert "ratio 1.20" in rows[0][1]
    assert reproduce.HOLDS[None] == "not testable"


@pytest.mark.parametrize("missing", [0.0, 1.0, 1.5])
def test_claims_need_their_policies(missing):
    out = paper_like()
    del out["speed"][missing]
    out["yaw"].pop(missing, None)
    out["circle"].pop(missing, None)
    rows = check_against_reference(out)
    # without α 0 the gait and α 1.5 claims remain; without α 1.0 the bounce and α 1.5 claims; without α 1.5 all others
    left = {0.0: {"α 1.0 changes gait", "α 1.5 loses"}, 1.0: {"α 0 bounces", "α 1.5 loses"},
            1.5: set(KEYS) - {"α 1.5 loses"}}[missing]
    assert {_key(c) for c, _, _ in rows} == left


def test_walking_and_turning_need_half_the_command():
    import dataclasses

    assert reproduce._moving(_result(1.0, 0.6)) and not reproduce._moving(_result(1.0, 0.4))
    assert not reproduce._moving(_result(1.0, 1.0, fell=True))
    spin = dataclasses.replace(_result(0.0, 0.0), command=(0.0, 0.0, -1.0), mean_wz=-0.6)
    assert reproduce._turning(spin)
    assert not reproduce._turning(dataclasses.replace(spin, mean_wz=0.6))  # the wrong way round
    assert not reproduce._turning(dataclasses.replace(spin, command=(0.0, 0.0, 0.0), mean_wz=0.0))


# ---------------------------------------------------------------------------------------------
# the rough-slope and ANYmal-C experiments

TERRAIN = np.round(np.arange(0.3, 1.51, 0.1), 2)
ANYMAL = np.round(np.arange(0.1, 1.01, 0.1), 2)


def _sweep(speeds, cot, gait_of, follows=lambda v: True):
    return [_result(v, v if follows(v) else 0.0, cot, gait_of(v) if follows(v) else "stand") for v in speeds]


def test_terrain_claims_hold_fail_and_need_walking():
    out = {"speed": {0.0: _sweep(TERRAIN, 100.0, lambda v: "pronk"), 1.0: _sweep(TERRAIN, 80.0, lambda v: "trot")}}
    rows = reproduce.terrain_claims(out)
    assert [h for _, _, h in rows] == [True, True, True]
    # by hand: 13 speeds 0.3 … 1.5, 80 / 100 J/m
    assert "13 commands both walk: α0 100.0 J/m, α1.0 80.0 J/m, ratio 0.80" in rows[0][1]
    # 95 J/m is 0.95× α 0: above the 0.9 target; α 1.0 bounces at 7 of 13 speeds: trots at 6 < half
    out["speed"][1.0] = _sweep(TERRAIN, 95.0, lambda v: "trot" if v < 0.85 else "bound")
    rows = reproduce.terrain_claims(out)
    assert [h for _, _, h in rows] == [False, False, True]
    assert "trotting fraction 0.46" in rows[1][1]
    # a policy that stands above 0.8 m/s walks at 5 of 13 speeds: its gait claim is not testable
    out["speed"][0.0] = _sweep(TERRAIN, 100.0, lambda v: "pronk", follows=lambda v: v < 0.75)
    rows = reproduce.terrain_claims(out)
    assert rows[0][2] is None and rows[2][2] is None
    assert rows[2][1] == "not testable: the policy walks at only 5 of 13 commands"


def test_anymal_claims():
    gait = lambda v: "four_beat_walk" if v <= 0.4 else "trot"
    out = {"speed": {"legged_gym": _sweep(ANYMAL, 200.0, lambda v: "trot"), "energy": _sweep(ANYMAL, 150.0, gait)}}
    rows = reproduce.anymal_claims(out)
    assert [h for _, _, h in rows] == [True, True]
    # 8 speeds in 0.3 … 1.0 m/s; 150 / 200 J/m
    assert "8 commands both walk: legged_gym 200.0 J/m, energy 150.0 J/m, ratio 0.75" in rows[0][1]
    assert "sequence four_beat_walk 0.1–0.4, trot 0.5–1.0" in rows[1][1]
    out["speed"]["energy"] = _sweep(ANYMAL, 190.0, lambda v: "trot")
    assert [h for _, _, h in reproduce.anymal_claims(out)] == [False, False]
    out["speed"]["energy"] = _sweep(ANYMAL, 150.0, gait, follows=lambda v: v < 0.55)
    rows = reproduce.anymal_claims(out)
    assert rows[1][2] is None and rows[1][1].startswith("not testable")
    del out["speed"]["legged_gym"]
    assert len(reproduce.anymal_claims(out)) == 1


def test_policies_are_sorted_into_experiments_by_robot_terrain_and_reward():
    from types import SimpleNamespace

    from egait import presets

    def pol(cfg, **meta):
        return SimpleNamespace(config=cfg, metadata=meta)

    flat, rough = presets.go1_flat(), presets.go1_rough()
    assert reproduce.experiment_of(flat) == "go1_flat" and reproduce.experiment_of(rough) == "go1_rough"
    assert reproduce.experiment_of(presets.anymal_flat()) == "anymal_flat"
    # a Go1 policy's label is the α_en of its own config (the trainer writes each policy's α there)
    assert reproduce.policy_label(pol(presets.with_overrides(rough, alpha=0.0))) == 0.0
    assert reproduce.policy_label(pol(presets.with_overrides(flat, alpha=1.5))) == 1.5
    assert reproduce.policy_label(pol(presets.anymal_flat(), alpha=0.0)) == "legged_gym"
    assert reproduce.policy_label(pol(presets.anymal_flat_energy(), alpha=1.0)) == "energy"


@pytest.mark.parametrize("cot_small, share, holds", [(90.0, 25, True), (80.0, 50, True), (65.0, 88, False)])
def test_small_alpha_claim_is_the_share_of_the_saving(cot_small, share, holds):
    # by hand: α 0 100 J/m, α 1.0 60 J/m at every command; α 0.5 saves (100 − cot_small) of those 40 J/m
    out = paper_like()
    out["speed"][0.5] = _walker(cot_small)
    (row,) = [r for r in reproduce.claims(out) if r[0].startswith("A small α_en")]
    assert row[2] is holds
    assert (f"16 commands all three walk: α0 100.0, α0.5 {cot_small:.1f}, α1.0 60.0 J/m; α 0.5 makes {share} % "
            "of α 1.0's saving") in row[1]


def test_small_alpha_claim_needs_all_three_walking():
    out = paper_like()
    out["speed"][0.5] = _stander()
    (row,) = [r for r in reproduce.claims(out) if r[0].startswith("A small α_en")]
    assert row[2] is None and row[1].startswith("not testable: all three policies walk at only 0 of 16")
    del out["speed"][0.5]
    assert not [r for r in reproduce.claims(out) if r[0].startswith("A small α_en")]
