"""The sim-to-real readiness check (egait.sim2real) and the perturbations of egait.sim2sim."""

import os

import mujoco
import numpy as np
import pytest

from egait import actuator as act
from egait import export, sim2real
from egait.hw.onnx_policy import open_policy
from egait.robots import GO1
from egait.sim2sim import MENAGERIE_GO1_SCENE, Perturbation, Sim2Sim, menagerie_go1_model

SHIPPED = os.path.join(os.path.dirname(export.__file__), "policies", "go1_flat", "policy.onnx")


@pytest.fixture(scope="module")
def policy():
    return open_policy(SHIPPED)


def test_perturbation_is_written_into_the_model(policy):
    p = Perturbation(joint_damping=2.0, joint_friction=0.3, joint_armature=0.005, foot_solref=(0.03, 0.8),
                     foot_solimp=(0.9, 0.95, 0.023))
    sim = Sim2Sim(policy, perturbation=p)
    m = sim.model
    np.testing.assert_array_equal(m.dof_damping[sim.dof_adr], 2.0)
    np.testing.assert_array_equal(m.dof_frictionloss[sim.dof_adr], 0.3)
    np.testing.assert_array_equal(m.dof_armature[sim.dof_adr], 0.005)
    np.testing.assert_array_equal(m.geom_solref[sim.foot_ids], np.broadcast_to([0.03, 0.8], (4, 2)))
    np.testing.assert_array_equal(m.geom_solimp[sim.foot_ids, :3], np.broadcast_to([0.9, 0.95, 0.023], (4, 3)))
    assert m.dof_damping[:6].max() == 0.0  # the free joint is untouched
    with pytest.raises(ValueError, match="Perturbation.joint_damping must be a finite value >= 0, got -1"):
        Perturbation(joint_damping=-1.0)


def test_lag_and_the_network_actuator(policy):
    lagged = Sim2Sim(policy, perturbation=Perturbation(actuator="pd", lag_substeps=2))
    lagged.reset()
    q, qd = lagged.joint_state()
    targets = [q + 0.1 * k for k in range(1, 5)]
    taus = [lagged.torques(t) for t in targets]
    # substep k applies the target of substep k − 2 (the first one until then)
    for k, want in enumerate([0, 0, 0, 1]):
        np.testing.assert_allclose(taus[k], np.clip(lagged.kp * (targets[want] - q) - lagged.kd * qd,
                                                    -lagged.torque_limits, lagged.torque_limits))
    net = Sim2Sim(policy, perturbation=Perturbation(actuator="go1_net"))
    assert net.actuator == "go1_net"
    net.reset()
    q, qd = net.joint_state()
    hist = act.init_history(np, 12, np.float64)
    for k in range(3):
        target = q + 0.05 * (k + 1)
        raw, hist = act.net_step(np, act.ActuatorNet.load(), hist, target, q, qd)
        np.testing.assert_allclose(net.torques(target), np.clip(raw, -net.torque_limits, net.torque_limits))
    net.reset()
    assert not net._act_hist.any()


def test_check_rows_agree_with_direct_runs(policy):
    rows = sim2real.check(policy, names=("ideal PD",), speeds=(1.0,), starts=2, seconds=3.0, seed=5)
    (row,) = rows
    vxs = []
    for k in range(2):
        log = Sim2Sim(policy, perturbation=sim2real.PERTURBATIONS["ideal PD"][0], seed=5 + k).run(
            np.array([1.0, 0.0, 0.0]), 3.0)
        assert not log.fell
        vxs.append(log.base_lin_vel_body[len(log) // 2:, 0].mean())
    assert row.falls == 0 and row.starts == 2
    assert row.vx_mean == pytest.approx(np.mean(vxs))
    assert row.error == pytest.approx(max(abs(v - 1.0) for v in vxs))
    assert row.passed == (row.error <= 0.15)
    # different seeds give different starts
    assert vxs[0] != vxs[1]
    assert "| ideal PD |" in sim2real.format_table(rows)
    with pytest.raises(ValueError, match="names: unknown perturbation 'wind'"):
        sim2real.check(policy, names=("wind",))


def test_the_shipped_menagerie_model_is_playgrounds_with_torque_motors():
    """The copy inside egait: the wheel's files unchanged (their hashes as its README lists
    them), Menagerie's masses (they sum to the Go1's 12.743448 kg: trunk 5.204, hip 0.68,
    thigh 1.009, calf 0.195862, four legs), Playground's joint and step settings, and torque
    motors that pass ctrl through as N·m."""
    import hashlib
    import re

    folder = os.path.dirname(MENAGERIE_GO1_SCENE)
    listed = dict(re.findall(r"\| `(\S+\.xml)` \| `([0-9a-f]{64})` \|", open(os.path.join(folder, "README.md")).read()))
    assert len(listed) == 3 and os.path.isfile(os.path.join(folder, "LICENSE"))
    for name, digest in listed.items():
        assert hashlib.sha256(open(os.path.join(folder, name), "rb").read()).hexdigest() == digest, name
    model = menagerie_go1_model()
    assert model.body_mass.sum() == pytest.approx(5.204 + 4 * (0.68 + 1.009 + 0.195862), abs=1e-9)
    assert model.body_mass.sum() == pytest.approx(GO1.nominal_mass, abs=1e-6)
    assert model.opt.timestep == 0.004 and model.ngeom > 4
    assert (model.geom_type != mujoco.mjtGeom.mjGEOM_MESH).all()
    np.testing.assert_allclose(model.dof_damping[6:], 0.5)
    np.testing.assert_allclose(model.dof_armature[6:], 0.005)
    np.testing.assert_allclose(model.dof_frictionloss[6:], [0.3, 0.3, 1.0] * 4)
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home"))
    d.ctrl[:] = np.linspace(-5, 5, 12)
    mujoco.mj_forward(model, d)
    np.testing.assert_allclose(d.actuator_force, np.linspace(-5, 5, 12), atol=1e-9)


def test_the_menagerie_row_always_runs(policy):
    seen = []
    rows = sim2real.check(policy, names=("Menagerie Go1",), speeds=(1.0,), starts=1, seconds=1.0, on_row=seen.append)
    assert [(r.name, r.speed, r.starts) for r in rows] == [("Menagerie Go1", 1.0, 1)] and seen == rows
    # the policy ran on Menagerie's model: its 4 ms steps, 5 per 20 ms control step
    sim = Sim2Sim(policy, model=menagerie_go1_model())
    assert sim.substeps == 5


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the shipped policy trained with ideal PD and no joint or contact "
                   "randomization; a go1-hardware policy (GPU training) is to replace it, and then this marker goes")
def test_shipped_policy_is_ready_for_a_real_go1(policy):
    """The readiness claim on the shipped policy: every perturbation row, v̂_x 0.5–2.0 m/s
    within 15 %, no fall in 16 perturbed starts. About 2 minutes."""
    rows = sim2real.check(policy)
    failed = [f"{r.name} at {r.speed} m/s: {100 * r.error:.0f} %, {r.falls} falls" for r in rows if not r.passed]
    assert not failed, failed


def test_the_table_says_when_every_start_fell():
    rows = [sim2real.Row("damping 2.0", 1.0, 16, 16, float("nan"), float("nan"), float("nan"), False),
            sim2real.Row("damping 2.0", 2.0, 16, 11, 0.1, 0.95, 0.2, False),
            sim2real.Row("ideal PD", 1.0, 16, 0, 0.99, 0.01, 0.0, True),
            sim2real.Row("ideal PD", 2.0, 16, 0, 2.2, 0.1, 0.0, True)]
    assert sim2real.format_table(rows).splitlines()[2:] == [
        "| damping 2.0 | all 16 fall ✗ | 95 % (11/16 falls) ✗ |", "| ideal PD | 1 % (0/16 falls) | 10 % (0/16 falls) |"]
