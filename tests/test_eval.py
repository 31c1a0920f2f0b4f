"""The evaluation pipeline end to end: a random policy, 2 commands × 2 s in MJX, summaries,
gait labels, circle analysis and the report's plots."""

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


def test_command_builders():
    dt = 0.02
    ramp = ev.ramp_commands(dt, settle_s=1.0, v_max=2.5, accel=0.5, hold_s=1.0)
    assert ramp.shape == (1, int(round((1.0 + 5.0 + 1.0) / dt)), 3)
    assert ramp[0, 0, 0] == 0 and ramp[0, -1, 0] == pytest.approx(2.5)
    assert np.all(np.diff(ramp[0, :, 0]) >= -1e-7)
    c = ev.circle_commands(dt, settle_s=1.0)
    # 1 s at rest, then half a turn at 0.5 rad/s: 2π s, 314 steps
    assert c.shape == (1, 50 + 314, 3)
    assert np.all(c[0, :50] == 0) and np.all(c[0, 50:] == [1.0, 0.0, 0.5])


def _circle_rollout(xy, dt=0.02, settle=2, vx=None, wz=None, heading=None):
    """A Rollout of one env whose trunk is at `xy` [T, 2] from step `settle` on (at rest at
    xy[0] before), with the given trunk-frame v_x, ω_z and world heading over the turn."""
    xy = np.concatenate([np.repeat(np.asarray(xy[:1], float), settle, 0), xy])
    n = len(xy)
    yaw = np.zeros((1, n))
    if heading is not None:  # as the rollout records it, wrapped to (−π, π]
        yaw[0, settle:] = np.angle(np.exp(1j * heading))
    lin, ang = np.zeros((1, n, 3)), np.zeros((1, n, 3))
    lin[0, settle:, 0] = 0.0 if vx is None else vx
    ang[0, settle:, 2] = 0.0 if wz is None else wz
    return ev.Rollout(dt=dt, command=np.zeros((1, n, 3)), lin_vel=lin, ang_vel=ang,
                      position=np.concatenate([xy, np.full((n, 1), 0.3)], 1)[None], yaw=yaw,
                      power=np.zeros((1, n)), contacts=np.zeros((1, n, 4), bool), fallen=np.zeros((1, n), bool))


def test_the_circle_centre_is_predefined_from_the_spawn_pose(rollout):
    env, _ = rollout
    xy, yaw = ev.spawn_pose(env)
    np.testing.assert_allclose(xy, 0.0)
    assert yaw == 0.0
    # R = 1 / 0.5 = 2 m to the left of the spawn heading; to the right for a clockwise turn
    np.testing.assert_allclose(ev.circle_centre(1.0, 0.5), [0.0, 2.0])
    np.testing.assert_allclose(ev.circle_centre(1.0, -0.5), [0.0, -2.0])
    np.testing.assert_allclose(ev.circle_centre(1.0, 0.5, spawn_xy=(1.0, 1.0), spawn_yaw=np.pi / 2), [-1.0, 1.0],
                               atol=1e-12)


def test_circle_error_each_step_from_the_predefined_circle():
    steps = 314  # π / 0.5 rad/s / 0.02 s
    theta = np.arange(steps) * np.pi / (steps - 1)
    # drifted 0.2 m to the right while settling, then a semicircle of radius 2.2 about the
    # predefined centre (0, 2): 0.2 m off the 2 m circle at every step
    wide = np.stack([2.2 * np.sin(theta), 2.0 - 2.2 * np.cos(theta)], 1)
    # heading along the tangent, θ; turned past ±π (unwrapped)
    r = ev.circle_result(_circle_rollout(wide, vx=0.95, wz=0.5, heading=theta + 0.1), settle_s=0.04)
    np.testing.assert_allclose(r.centre, [0.0, 2.0])
    np.testing.assert_allclose(r.error, 0.2, atol=1e-12)
    assert r.accumulated == pytest.approx(0.2 * 314)
    np.testing.assert_allclose(r.cumulative_error, 0.2 * np.arange(1, 315), atol=1e-9)
    assert r.swept == pytest.approx(np.pi) and r.fit_radius == pytest.approx(2.2)
    np.testing.assert_allclose(r.fit[0], [0.0, 2.0], atol=1e-9)
    assert r.mean_vx == pytest.approx(0.95) and r.mean_wz == pytest.approx(0.5)
    d = r.to_dict()
    assert d["accumulated_error"] == r.accumulated and d["start_error_m"] == pytest.approx(0.2)
    assert d["swept_deg"] == pytest.approx(180.0) and d["fit_radius_m"] == pytest.approx(2.2)
    assert d["vx_over_wz_m"] == pytest.approx(1.9) and d["steps"] == 314
    assert d["start_heading_deg"] == pytest.approx(np.degrees(0.1)) and d["turned_deg"] == pytest.approx(180.0)
    assert d["fit_centre_offset_m"] == pytest.approx(0.0, abs=1e-9) and d["end_xy"] == pytest.approx([0.0, 4.2])

    # a straight walk along +x from the spawn point: d = √(x² + 2²), e = 0, 0.5, 3.2 m at
    # x = 0, 1.5, 4.8 m; Σ 3.7; it sweeps atan(4.8 / 2) about the centre and fits no circle
    line = np.array([[0.0, 0.0], [1.5, 0.0], [4.8, 0.0]])
    r = ev.circle_result(_circle_rollout(line), settle_s=0.04)
    np.testing.assert_allclose(r.error, [0.0, 0.5, 3.2], atol=1e-12)
    np.testing.assert_allclose(r.cumulative_error, [0.0, 0.5, 3.7], atol=1e-12)
    assert r.swept == pytest.approx(np.arctan(2.4)) and r.fit_radius == np.inf
    assert r.to_dict()["fit_radius_m"] is None

    # a start offset: drifted to (1.5, 0) while settling and standing there, 2.5 m from the
    # centre: 0.5 m every step. The centre does not follow the robot (it would be at (1.5, 2)
    # and the error 0 if the circle were drawn from where the turn starts).
    still = np.repeat([[1.5, 0.0]], 100, 0)
    r = ev.circle_result(_circle_rollout(still), settle_s=0.04)
    np.testing.assert_allclose(r.centre, [0.0, 2.0])
    assert r.accumulated == pytest.approx(50.0) and r.swept == 0.0
    # the clockwise circle of ω_z −0.5 has its centre at (0, −2): 2.5 m again
    assert ev.circle_result(_circle_rollout(still), settle_s=0.04, wz=-0.5).accumulated == pytest.approx(50.0)


@pytest.mark.slow
def test_circle_many_runs_every_policy_from_the_same_starts():
    from egait.config import TrainConfig
    from egait.policy_io import Policy

    cfg = TrainConfig()
    env = Env(cfg.env)
    nets = nw.make_networks(env.action_size, NetworkConfig(actor_hidden=(32,), critic_hidden=(32,)))
    make = lambda k: Policy(nets=nets, params=nw.init_params(jax.random.PRNGKey(k), nets, env.obs_size,
                                                             env.critic_obs_size), config=cfg, metadata={})
    # a fast turn (ω̂_z 5 rad/s: 0.63 s) after 0.1 s: two policies, the second twice, 2 starts each
    rs = ev.circle_many([make(0), make(1), make(0)], settle_s=0.1, vx=1.0, wz=5.0, starts=2)
    assert [len(r) for r in rs] == [2, 2, 2] and all(r.error.shape == (31,) for p in rs for r in p)
    np.testing.assert_array_equal(rs[0][0].trajectory, rs[2][0].trajectory)  # same params, same start
    np.testing.assert_array_equal(rs[0][1].trajectory, rs[2][1].trajectory)
    assert not np.array_equal(rs[0][0].trajectory, rs[0][1].trajectory)  # two starts
    np.testing.assert_allclose(rs[1][0].centre, [0.0, 0.2])  # 1 / 5 m to the left of the spawn pose
    with pytest.raises(ValueError, match="starts must be >= 1"):
        ev.circle_many([make(0)], starts=0)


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
