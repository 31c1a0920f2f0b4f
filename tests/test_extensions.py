"""Research code's own reward terms, observation terms and env classes (`egait.extensions`):
one registration each, named by import path in the config, isolated between configs, and the
logged episode return as PPO optimizes it."""

import collections
import dataclasses
import json
import math
import os
import sys
import textwrap
import uuid

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct
from test_ppo import PointMass, PointState, small_config
from test_rewards import hand_inputs

from egait import extensions as ext
from egait import networks as nw
from egait import overrides, ppo
from egait import rewards as rw
from egait.config import EnvConfig, RewardConfig, TrainConfig

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TRUNK = "examples.trunk_height"  # the README's example module


def module(tmp_path, source: str, monkeypatch) -> str:
    """Writes `source` as a module of a fresh name in `tmp_path` (on sys.path); its name."""
    name = f"ext_{uuid.uuid4().hex[:8]}"
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(source))
    monkeypatch.syspath_prepend(str(tmp_path))
    return name


# ---------------------------------------------------------------------------------------------
# reward terms


def test_a_term_of_the_example_enters_the_paper_composition():
    # hand_inputs: base height 0.31 m, so f = (0.31 − 0.30)² = 1e-4 and, at the registered scale
    # −10, the reward is the one without the term times exp(−10 · 1e-4)
    cfg = RewardConfig()
    terms = rw.registry((TRUNK,))
    plain, plain_terms = rw.compute_reward(hand_inputs(), cfg, jnp.asarray(1.0))
    reward, logged = rw.compute_reward(hand_inputs(), cfg, jnp.asarray(1.0), terms)
    assert float(reward) == pytest.approx(float(plain) * math.exp(-10.0 * 1e-4), rel=1e-6)
    assert float(logged["trunk_height"]) == pytest.approx(-10.0 * 1e-4, rel=1e-5)  # s·f: not times dt
    assert float(logged["aux"]) == pytest.approx(float(plain_terms["aux"]) - 1e-3, rel=1e-5)
    assert rw.term_names(cfg, terms)[-2:] == ("trunk_height", "aux")
    # another scale from the config, and 0 turns it off
    scaled = RewardConfig(term_scales=(("trunk_height", -20.0),))
    assert float(rw.compute_reward(hand_inputs(), scaled, jnp.asarray(1.0), terms)[0]) == pytest.approx(
        float(plain) * math.exp(-20.0 * 1e-4), rel=1e-6)
    off = RewardConfig(term_scales=(("trunk_height", 0.0),))
    assert "trunk_height" not in rw.term_names(off, terms)
    assert float(rw.compute_reward(hand_inputs(), off, jnp.asarray(1.0), terms)[0]) == float(plain)


def test_a_positive_term_is_summed_with_the_motion_terms(tmp_path, monkeypatch):
    name = module(tmp_path, """
        from egait.rewards import RewardTerm
        REWARD_TERMS = (RewardTerm("upright", lambda x, cfg: -x.projected_gravity[..., 2], positive=True, scale=0.5),)
    """, monkeypatch)
    terms = rw.registry((name,))
    plain, logged0 = rw.compute_reward(hand_inputs(), RewardConfig(), jnp.asarray(1.0))
    reward, logged = rw.compute_reward(hand_inputs(), RewardConfig(), jnp.asarray(1.0), terms)
    # hand_inputs: g_z = −0.97, so f = 0.97; R = dt·(Σ_pos + 0.5·0.97)·exp(aux)
    dt = hand_inputs().dt
    pos = sum(float(v) for k, v in logged0.items() if k in rw.positive_terms(RewardConfig())) / dt
    assert float(reward) == pytest.approx(dt * (pos + 0.5 * 0.97) * math.exp(float(logged0["aux"])), rel=1e-5)
    assert float(logged["upright"]) == pytest.approx(dt * 0.5 * 0.97, rel=1e-5)
    assert float(plain) < float(reward)


def test_importing_a_module_changes_no_other_config(tmp_path, monkeypatch):
    name = module(tmp_path, """
        from egait.rewards import RewardTerm
        REWARD_TERMS = (RewardTerm("hip_splay", lambda x, cfg: x.joint_pos[..., 0] ** 2, scale=-1.0),)
    """, monkeypatch)
    __import__(name)
    assert "hip_splay" in rw.registry((name,))
    # a config that does not name the module computes what it computed before the import
    assert dict(rw.registry(())) == dict(rw.TERMS) and "hip_splay" not in rw.term_names(RewardConfig())
    with pytest.raises(ValueError, match="RewardConfig.aux_scales: unknown term 'hip_splay'.*term_scales"):
        RewardConfig(aux_scales=(("hip_splay", -1.0),))
    with pytest.raises(ValueError, match=r"RewardConfig.term_scales: unknown term 'hip_splay'; the terms of "
                                         r"EnvConfig.extensions \[\] are \[\]"):
        EnvConfig(reward=RewardConfig(term_scales=(("hip_splay", -2.0),)))
    cfg = EnvConfig(extensions=(name,), reward=RewardConfig(term_scales=(("hip_splay", -2.0),)))
    with pytest.raises(ValueError, match=r"term_scales\['hip_splay'\] must be ≤ 0 \('hip_splay' is a penalty\), got 1"):
        cfg.replace(reward=RewardConfig(term_scales=(("hip_splay", 1.0),)))


def test_a_config_names_its_modules_in_json_and_on_the_command_line():
    sets = [overrides.parse(f"env.extensions={TRUNK}"), overrides.parse("env.reward.term_scales.trunk_height=-20")]
    cfg = overrides.apply(TrainConfig(), sets)
    assert cfg.env.extensions == (TRUNK,) and cfg.env.reward.term_scales == (("trunk_height", -20.0),)
    assert TrainConfig.from_dict(json.loads(cfg.to_json())) == cfg
    with pytest.raises(overrides.OverrideError, match="term_scales: unknown term 'trunk_hight'"):
        overrides.apply(TrainConfig(), [sets[0], overrides.parse("env.reward.term_scales.trunk_hight=-20")])


@pytest.mark.parametrize("source, message", [
    ("REWARD_TERMS = 'trunk_height'", r"\.REWARD_TERMS must be a tuple of RewardTerm, got str"),
    ("REWARD_TERMS = (lambda x, cfg: 0.0,)", r"\.REWARD_TERMS: every entry must be an egait RewardTerm"),
    ("from egait.rewards import RewardTerm\nREWARD_TERMS = (RewardTerm('torques', lambda x, c: 0.0),)",
     "reward term 'torques' is a built-in term"),
    ("ENV = 3", r"\.ENV must be an env class"),
    ("raise RuntimeError('broken')", r"cannot import 'ext_\w+' \(RuntimeError: broken\)"),
])
def test_a_bad_module_is_refused_in_one_line(tmp_path, monkeypatch, source, message):
    name = module(tmp_path, source, monkeypatch)
    with pytest.raises(ValueError, match=message) as e:
        rw.registry((name,))
    assert "\n" not in str(e.value)


def test_import_paths_and_the_current_directory(tmp_path, monkeypatch):
    for bad in ("my-terms", "a..b", ""):
        with pytest.raises(ext.ExtensionError, match="is not an import path"):
            ext.import_module(bad)
    with pytest.raises(ext.ExtensionError, match=r"cannot import 'no_such_mod_x' \(ModuleNotFoundError"):
        EnvConfig(extensions=("no_such_mod_x",))
    with pytest.raises(ext.ExtensionError, match="names a module twice"):
        EnvConfig(extensions=(TRUNK, TRUNK))
    # a module beside where the command runs is found without PYTHONPATH, sys.path untouched
    name = f"cwd_{uuid.uuid4().hex[:8]}"
    (tmp_path / f"{name}.py").write_text("ENV = dict\n")
    monkeypatch.chdir(tmp_path)
    path_before = list(sys.path)
    try:
        assert ext.load((name,)).env is dict
        assert sys.path == path_before
    finally:
        sys.modules.pop(name, None)
    two = module(tmp_path, "ENV = list\n", monkeypatch)
    with pytest.raises(ext.ExtensionError, match="both name an ENV"):
        ext.load((name, two))
    sys.modules.pop(name, None)


# ---------------------------------------------------------------------------------------------
# the logged episode return: PPO's own sums, over the last finished episodes


def test_episode_record_against_a_python_loop():
    rng = np.random.default_rng(0)
    B, T = 40, 60
    rewards = rng.normal(size=(T, B)).astype(np.float32)
    done = rng.random((T, B)) < 0.15
    done[7] = True  # every env at once: more than the window's share in one step
    length = rng.integers(1, 50, size=(T, B))
    fell = done & (rng.random((T, B)) < 0.5)
    step = jax.jit(lambda e, r, d, n, f: e.after_step(r, d, n, f))
    record = ppo.Episodes.zeros(B)
    window, running = collections.deque(maxlen=ppo.EPISODE_WINDOW), np.zeros(B)
    for t in range(T):
        record = step(record, rewards[t], done[t], jnp.where(done[t], length[t], 0), fell[t])
        running += rewards[t]
        for b in np.flatnonzero(done[t]):  # ended episodes in env order, as the record files them
            window.append((running[b], length[t, b], float(fell[t, b])))
        running[done[t]] = 0.0
        m = jax.device_get(record.means())
        assert m["episode/window"] == len(window)
        np.testing.assert_allclose(m["episode/return"], np.mean([w[0] for w in window]), rtol=1e-5, atol=1e-6)
        assert m["episode/length"] == pytest.approx(np.mean([w[1] for w in window]))
        assert m["episode/fall_fraction"] == pytest.approx(np.mean([w[2] for w in window]))
    np.testing.assert_allclose(np.asarray(record.running_return), running, rtol=1e-5, atol=1e-5)
    assert int(record.count) == int(done.sum())


class HalfReward(PointMass):
    """PointMass whose step halves the reward after the env's own bookkeeping: its done_return
    is the unhalved one, the return PPO trains on is half."""

    def step(self, params, state, action):
        nxt = super().step(params, state, action)
        return nxt.replace(reward=0.5 * nxt.reward)


def test_logged_return_is_the_return_ppo_optimizes():
    env, cfg = HalfReward(), small_config(num_envs=8, horizon=60)
    nets = nw.make_networks(env.action_size, cfg.network)
    params = nw.init_params(jax.random.PRNGKey(0), nets, env.obs_size, env.critic_obs_size)
    ep = env.default_params()
    es = jax.vmap(env.reset, in_axes=(None, 0))(ep, jax.random.split(jax.random.PRNGKey(1), 8))
    run = jax.jit(lambda e, s: ppo.rollout(env, nets, params, e, s, jax.random.PRNGKey(2), 60))
    _, _, trs, _, record = run(ep, es)
    reward, done = np.asarray(trs.reward), np.asarray(trs.terminated | trs.truncated)
    ended, running = [], np.zeros(8)
    for t in range(60):
        running += reward[t]
        ended += list(running[done[t]])
        running[done[t]] = 0.0
    assert len(ended) >= 8  # 60 steps end every env's first episode (50 steps at most)
    m = jax.device_get(record.means())
    assert m["episode/return"] == pytest.approx(np.mean(ended[-ppo.EPISODE_WINDOW:]), rel=1e-5)


def test_a_checkpoint_from_before_the_episode_record_resumes(tmp_path):
    from egait import checkpoint, run_dirs, train_log

    env, cfg = PointMass(), small_config(num_envs=8, horizon=5)
    nets = nw.make_networks(env.action_size, cfg.network)
    ts = jax.jit(lambda k: ppo.init_train_state(env, nets, cfg, k))(jax.random.PRNGKey(3))
    ts = ts.replace(episodes=ts.episodes.replace(count=jnp.asarray(7, jnp.int32)))
    checkpoint.save(str(tmp_path / "old.npz"), ts.replace(episodes=None), {"iteration": 0})  # as written before
    template = jax.eval_shape(lambda: ts)
    restored = run_dirs._restore_checkpoint(str(tmp_path / "old.npz"), template)
    for a, b in zip(jax.tree.leaves(restored.replace(episodes=None)), jax.tree.leaves(ts.replace(episodes=None))):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert int(restored.episodes.count) == 0 and restored.episodes.running_return.shape == (8,)
    checkpoint.save(str(tmp_path / "new.npz"), ts, {"iteration": 0})
    assert int(run_dirs._restore_checkpoint(str(tmp_path / "new.npz"), template).episodes.count) == 7
    # a row from before any episode ended logs no return (not 0)
    assert train_log.episode_row({"episode/return": 0.0, "episode/window": 0.0, "x": 1.0}) == {
        "episode/window": 0.0, "x": 1.0}
    assert train_log.episode_row({"episode/return": 2.5, "episode/window": 3.0})["episode/return"] == 2.5


@struct.dataclass
class BonusState(PointState):
    bonus: jax.Array = None


class ExtraField(PointMass):
    """An env whose step adds a field its reset lacks."""

    def step(self, params, state, action):
        nxt = super().step(params, state, action)
        return BonusState(**{f.name: getattr(nxt, f.name) for f in dataclasses.fields(nxt)}, bonus=jnp.zeros(()))


def test_a_step_that_adds_a_field_is_refused_while_tracing():
    env, cfg = ExtraField(), small_config(num_envs=4, horizon=2)
    nets = nw.make_networks(env.action_size, cfg.network)
    ts = jax.eval_shape(lambda k: ppo.init_train_state(env, nets, cfg, k), jax.random.PRNGKey(0))
    with pytest.raises(ppo.EnvStateMismatch, match=r"env state: the step adds \['\.bonus'\] \(step vs reset") as e:
        jax.eval_shape(ppo.make_train_step(env, nets, cfg), ts)
    assert "\n" not in str(e.value)


# ---------------------------------------------------------------------------------------------
# an observation term and an env class, in the MJX env, export and play

OBS_AND_ENV = """
    import jax.numpy as jnp
    from egait.env import Env
    from egait.obs import ObservationTerm

    def foot_height(env, data):
        return data.geom_xpos[env.layout.feet][:, 2] - jnp.asarray(env.layout.foot_radius)

    OBSERVATION_TERMS = (ObservationTerm("foot_height", 4, (2.0,) * 4, 0.0, foot_height),)

    class TaggedEnv(Env):
        tag = "research"

    ENV = TaggedEnv
"""


def test_an_observation_term_and_an_env_class(tmp_path, monkeypatch):
    from egait import env_interface, export, policy_io, sim2sim
    from egait.env import make_env
    from egait.hw.onnx_policy import open_policy

    name = module(tmp_path, OBS_AND_ENV, monkeypatch)
    cfg = EnvConfig(extensions=(name,), noise=EnvConfig().noise.replace(enabled=False))
    env = make_env(cfg)
    assert type(env).__name__ == "TaggedEnv" and env.tag == "research"
    assert type(env_interface.mjx_env(cfg)).__name__ == "TaggedEnv"
    assert env.obs_spec.name == "go1_released+foot_height" and env.obs_spec.step_size == 54 + 4
    assert env.obs_size == 30 * 58 and env.critic_spec.names[:7][-1] == "foot_height"
    state = env.reset(env.default_params(), jax.random.PRNGKey(0))
    feet = np.asarray(state.data.geom_xpos)[np.asarray(env.layout.feet)]
    expected = 2.0 * (feet[:, 2] - np.asarray(env.layout.foot_radius))  # scale 2, no noise
    np.testing.assert_allclose(np.asarray(state.obs_history[-1, 54:]), expected, rtol=1e-5, atol=1e-6)
    # a policy of that env exports (its file records the extended layout) and C MuJoCo says it cannot play it
    train_cfg = TrainConfig(env=cfg)
    nets = nw.make_networks(env.action_size, train_cfg.network)
    params = nw.init_params(jax.random.PRNGKey(0), nets, env.obs_size, env.critic_obs_size)
    policy_io.save_policy(str(tmp_path / "policy.npz"), params, train_cfg)
    export.to_onnx(str(tmp_path / "policy.npz"), str(tmp_path / "policy.onnx"))
    onnx = open_policy(str(tmp_path / "policy.onnx"))
    assert onnx.obs_spec.name == "go1_released+foot_height" and onnx.obs_dim == 30 * 58
    with pytest.raises(sim2sim.UnplayablePolicy, match=r"observes \['foot_height'\]"):
        sim2sim.Sim2Sim(onnx)


# ---------------------------------------------------------------------------------------------
# the README's commands: train --smoke with the example term, export, resume


def readme_commands() -> list[str]:
    """The command block of the README's own-term section, line by line."""
    text = open(os.path.join(REPO, "README.md")).read()
    block = text.split("Train with it, export it, resume it", 1)[1].split("```bash\n", 1)[1].split("```", 1)[0]
    return [line for line in block.splitlines() if line.strip()]


@pytest.mark.slow  # three processes and a Go1 train-step compile: 1–5 minutes on a 2-core CPU
def test_the_readme_trains_exports_and_resumes_a_term_of_ones_own(tmp_path):
    import shlex
    import subprocess

    from egait import train_log

    commands = readme_commands()
    assert [c.split()[1] for c in commands] == ["examples/train.py", "examples/export.py", "examples/train.py"]
    run_dir = tmp_path / "trunk"
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    outputs = []
    for line in commands:  # one train-step compile: the resume finds it in the session's compilation cache
        args = [str(run_dir) if a == "runs/trunk" else a for a in shlex.split(line)][1:]
        args += ["--no-progress"] if args[0].endswith("train.py") else []
        out = subprocess.run([sys.executable, *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=900)
        assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
        outputs.append(out.stdout)
    saved = json.loads((run_dir / "config.json").read_text())["config"]
    assert saved["env"]["extensions"] == [TRUNK]
    assert "done: 10 iterations" in outputs[0] and "done: 20 iterations" in outputs[2]
    assert "parity max" in outputs[1] and (run_dir / "policy.onnx").is_file()
    rows = train_log.read_metrics(str(run_dir))
    assert [r["iteration"] for r in rows] == list(range(1, 21))
    # logged as it enters the exponent: s·f = −10 (h − 0.3)², h within a few cm of 0.3 m standing
    assert all(-10.0 * 0.3 ** 2 <= r["reward/trunk_height"] < 0.0 for r in rows)
