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


def _circle(accumulated, swept):
    theta = np.linspace(0, swept, 10)
    traj = 2.0 * np.stack([np.cos(theta), np.sin(theta)], 1)
    return CircleResult(trajectory=traj, centre=np.zeros(2), radius=2.0, error=np.zeros(10),
                        accumulated=accumulated, fell=False, dt=0.02, swept=swept)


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


def test_paper_like_results_hold_every_claim():
    rows = reproduce.claims(paper_like())
    assert len(rows) == 6
    assert all(h is True for _, _, h in rows), rows
    gait_row = next(m for c, m, _ in rows if c.startswith("α 1.0 changes gait"))
    assert "sequence two_beat_walk 0.1–0.6, trot 0.7–1.5, fly_trot 1.6–2.5" in gait_row


def test_spinning_claim_fails_or_is_untestable():
    out = paper_like()
    out["yaw"][1.0] = _spinner(90.0)
    row = next(r for r in reproduce.claims(out) if r[0].startswith("CoT of spinning"))
    assert row[2] is False and "ratio 0.90" in row[1]
    out["yaw"][1.0] = _spinner(50.0, turns=False)
    row = next(r for r in reproduce.claims(out) if r[0].startswith("CoT of spinning"))
    assert row[2] is None and row[1].startswith("not testable")


def test_standing_policies_make_claims_untestable_not_true():
    out = paper_like()
    out["speed"][1.0] = _stander()
    out["speed"][1.5] = _stander()
    out["circle"][1.0] = _circle(5.0, 0.01)  # stood at the circle: tiny error, no turn
    rows = reproduce.claims(out)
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
    rows = reproduce.claims(out)
    assert [h for _, _, h in rows] == [False, True, False, False, False, False]
    assert "ratio 1.20" in rows[0][1]
    assert reproduce.HOLDS[None] == "not testable"


@pytest.mark.parametrize("missing", [0.0, 1.0, 1.5])
def test_claims_need_their_policies(missing):
    out = paper_like()
    del out["speed"][missing]
    out["yaw"].pop(missing, None)
    out["circle"].pop(missing, None)
    assert len(reproduce.claims(out)) < 6


def test_walking_and_turning_need_half_the_command():
    import dataclasses

    assert reproduce._moving(_result(1.0, 0.6)) and not reproduce._moving(_result(1.0, 0.4))
    assert not reproduce._moving(_result(1.0, 1.0, fell=True))
    spin = dataclasses.replace(_result(0.0, 0.0), command=(0.0, 0.0, -1.0), mean_wz=-0.6)
    assert reproduce._turning(spin)
    assert not reproduce._turning(dataclasses.replace(spin, mean_wz=0.6))  # the wrong way round
    assert not reproduce._turning(dataclasses.replace(spin, command=(0.0, 0.0, 0.0), mean_wz=0.0))
