"""The evaluation pipeline end to end: a random policy, 2 commands × 2 s in MJX, summaries,
gait labels, circle analysis and the report's plots."""

import dataclasses

import jax
import numpy as np
import pytest

from egait import eval as ev
from egait import networks as nw
from egait import plots
from egait.config import EnvConfig, NetworkConfig
from egait.env import Env

SECONDS = 2.0


@pytest.fixture(scope="module")
def rollout():
    env = Env(ev.eval_config(EnvConfig(), SECONDS))
    nets = nw.make_networks(env.action_size, NetworkConfig(actor_hidden=(32,), critic_hidden=(32,)))
    params = nw.init_params(jax.random.PRNGKey(0), nets, env.obs_size, env.critic_obs_size)
    steps = int(round(SECONDS / env.config.control_dt))
    cmds = np.repeat(np.array([[0.5, 0.0, 0.0], [0.0, 0.0, 1.0]], np.float32)[:, None], steps, axis=1)
    return env, ev.rollout(env, nets, params, cmds, jax.random.PRNGKey(1))


def test_eval_config_turns_randomization_noise_and_resampling_off():
    cfg = ev.eval_config(EnvConfig(), 10.0)
    assert not cfg.randomization.enabled and not cfg.noise.enabled and not cfg.command.curriculum
    assert cfg.episode_steps > 10.0 / cfg.control_dt
    assert cfg.resample_steps > cfg.episode_steps


def test_rollout_records(rollout):
    env, ro = rollout
    t = int(round(SECONDS / env.config.control_dt))
    assert ro.lin_vel.shape == (2, t, 3) and ro.contacts.shape == (2, t, 4) and ro.power.shape == (2, t)
    assert np.all(np.isfinite(ro.power)) and np.all(ro.power >= 0)
    # the command is held exactly as given, never resampled
    np.testing.assert_allclose(ro.command[0, :, 0], 0.5)
    np.testing.assert_allclose(ro.command[1, :, 2], 1.0)
    # fallen is monotone
    assert np.all(np.diff(ro.fallen.astype(int), axis=1) >= 0)


def test_summaries(rollout):
    env, ro = rollout
    res = ev.summarize(ro, env.robot.nominal_mass, settle_s=1.0)
    assert len(res) == 2
    r = res[0]
    start = int(round(1.0 / ro.dt))
    assert r.mean_vx == pytest.approx(float(np.mean(ro.lin_vel[0, start:, 0])), rel=1e-6)
    assert r.mean_power_w == pytest.approx(float(np.mean(ro.power[0, start:])), rel=1e-6)
    if abs(r.mean_vx) > 1e-3:
        assert r.cot_j_per_m == pytest.approx(r.mean_power_w / abs(r.mean_vx), rel=1e-6)
        assert r.cot == pytest.approx(r.cot_j_per_m / (env.robot.nominal_mass * 9.81), rel=1e-3)
    assert r.tracking_error_vx == pytest.approx(abs(r.mean_vx - 0.5) / 0.5, rel=1e-6)
    assert isinstance(r.gait, str) and len(r.duty_factor) == 4
    spin = ev.summarize(ro, env.robot.nominal_mass, settle_s=1.0, spin=True)[1]
    gen = abs(spin.mean_vx) + 0.5 * abs(spin.mean_wz)
    if gen > 1e-3:
        assert spin.cot_j_per_m == pytest.approx(spin.mean_power_w / gen, rel=1e-5)
    assert ev.results_to_json(res).startswith("[")


def test_command_builders_and_circle_result():
    dt = 0.02
    ramp = ev.ramp_commands(dt, settle_s=1.0, v_max=2.5, accel=0.5, hold_s=1.0)
    assert ramp.shape == (1, int(round((1.0 + 5.0 + 1.0) / dt)), 3)
    assert ramp[0, 0, 0] == 0 and ramp[0, -1, 0] == pytest.approx(2.5)
    assert np.all(np.diff(ramp[0, :, 0]) >= -1e-7)
    c = ev.circle_commands(dt, settle_s=1.0)
    assert c[0, 0, 0] == 0 and c[0, -1, 0] == 1.0 and c[0, -1, 2] == 0.5
    # a perfect circle of radius 2 around the centre: no error
    n = c.shape[1]
    start = int(round(1.0 / dt))
    theta = np.concatenate([np.zeros(start), np.linspace(0, np.pi, n - start)])
    pos = np.zeros((1, n, 3))
    pos[0, :, 0] = 2 * np.sin(theta)
    pos[0, :, 1] = 2 - 2 * np.cos(theta)
    ro = ev.Rollout(dt=dt, command=c, lin_vel=np.zeros((1, n, 3)), ang_vel=np.zeros((1, n, 3)), position=pos,
                    yaw=theta[None], power=np.zeros((1, n)), contacts=np.zeros((1, n, 4), bool),
                    fallen=np.zeros((1, n), bool))
    res = ev.circle_result(ro, settle_s=1.0)
    np.testing.assert_allclose(res.centre, [0.0, 2.0], atol=1e-9)
    assert res.accumulated == pytest.approx(0.0, abs=1e-9)
    shifted = dataclasses.replace(ro, position=pos * np.array([1.05, 1.0, 1.0]))
    assert ev.circle_result(shifted, settle_s=1.0).accumulated > 0


def test_plots_from_a_rollout(rollout, tmp_path, figures):
    env, ro = rollout
    res = ev.summarize(ro, env.robot.nominal_mass, settle_s=1.0)
    curve = plots.SweepCurve(command=np.array([r.command[0] for r in res]),
                             cot=np.array([r.cot_j_per_m for r in res]), achieved=np.array([r.mean_vx for r in res]))
    paths = plots.plot_cot_vs_speed({1.0: curve}, str(tmp_path / "cot")) + plots.plot_gait_diagram(
        ro.contacts[0], ro.dt, str(tmp_path / "gait"), command_speed=ro.command[0, :, 0])
    assert paths == tuple(str(tmp_path / f) for f in ("cot.png", "cot.svg", "gait.png", "gait.svg"))
    for path in paths[::2]:
        with open(path, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    # the CoT panel shows the summaries' finite CoTs at their commands (v_x 0.5 and 0.0, sorted);
    # the velocity panel the mean v_x over the last second of each rollout
    ax_cot, ax_vel = figures[0].axes
    cmd, cot = np.array([0.0, 0.5]), np.array([res[1].cot_j_per_m, res[0].cot_j_per_m])
    ok = np.isfinite(cot)
    np.testing.assert_allclose(ax_cot.get_lines()[0].get_xydata(), np.stack([cmd[ok], cot[ok]], 1), rtol=1e-6)
    start = int(round(1.0 / ro.dt))
    achieved = ro.lin_vel[::-1, start:, 0].mean(axis=1)
    np.testing.assert_allclose(ax_vel.get_lines()[0].get_xydata(), np.stack([cmd, achieved], 1), rtol=1e-5, atol=1e-7)
    # the gait diagram: the held 0.5 m/s command on top, and per foot stance bars that add up to
    # the rollout's stance time of that foot
    ax_cmd, ax_feet = figures[1].axes
    np.testing.assert_allclose(ax_cmd.get_lines()[0].get_ydata(), 0.5)
    bars = [coll for coll in ax_feet.collections if len(coll.get_paths())]
    stance = {j: 0.0 for j in range(4)}
    for coll in bars:
        for p in coll.get_paths():
            row = int(round(p.vertices[:, 1].mean()))
            stance[3 - row] += np.ptp(p.vertices[:, 0])
    np.testing.assert_allclose([stance[j] for j in range(4)], ro.contacts[0].sum(axis=0) * ro.dt, atol=1e-9)
