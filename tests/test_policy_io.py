"""Policy files: the sizes and the observation layout stored beside the config, files without
them, loading without MJX or the trainer."""

import dataclasses
import json
import os
import subprocess
import sys

import jax
import numpy as np

from egait import checkpoint, policy_io, presets, trainer
from egait import networks as nw
from egait.config import NoiseConfig, TrainConfig

CFG = presets.cpu_smoke()
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _random_policy():
    nets, template = policy_io.policy_template(CFG)
    sizes = policy_io.param_sizes(template)
    params = nw.init_params(jax.random.PRNGKey(1), nets, sizes["obs_size"], sizes["critic_obs_size"])
    return jax.device_get(params)


def _assert_same(a, b):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_sizes_are_stored_and_equal_the_recomputed_ones(tmp_path):
    params = _random_policy()
    path = policy_io.save_policy(str(tmp_path / "policy.npz"), params, CFG, alpha=1.0)
    meta = checkpoint.read_metadata(path)
    # the Go1's: 30 steps of 54 values; 54 + the critic's extra terms; 12 joints
    assert meta["obs_size"] == 30 * 54 and meta["action_size"] == 12
    assert {k: meta[k] for k in policy_io.SIZE_KEYS} == policy_io.config_sizes(CFG)
    assert meta["alpha"] == 1.0 and TrainConfig.from_dict(meta["config"]) == CFG
    _assert_same(policy_io.load_policy(str(tmp_path)).params, params)


def test_files_without_sizes_still_load(tmp_path):
    params = _random_policy()
    path = str(tmp_path / "policy.npz")
    checkpoint.save(path, params, {"config": CFG.to_dict(), "alpha": 1.0})  # as written before sizes were stored
    pol = policy_io.load_policy(path)
    _assert_same(pol.params, params)
    assert pol.config == CFG and set(pol.metadata) == {"config", "alpha"}
    assert pol.obs_spec == policy_io.trained_obs_spec(CFG.env)  # built from the config, the one place


def test_the_observation_layout_is_stored_at_training_and_read_back(tmp_path):
    cfg = CFG.replace(env=CFG.env.replace(noise=NoiseConfig(joint_pos=0.02, joint_vel=0.7)))
    path = policy_io.save_policy(str(tmp_path / "policy.npz"), _random_policy(), cfg)
    spec = policy_io.trained_obs_spec(cfg.env)
    assert checkpoint.read_metadata(path)["obs_spec"] == json.loads(spec.to_json())
    assert {t.name: t.noise for t in spec.terms}["joint_vel"] == 0.7  # the noise it trained with
    # read back as stored, whatever the config says later
    pol = policy_io.load_policy(path)
    assert dataclasses.replace(pol, config=CFG).obs_spec == spec


def test_trainer_names_are_the_same_objects():
    assert (trainer.Policy, trainer.load_policy, trainer.save_policy, trainer.policy_template) == (
        policy_io.Policy, policy_io.load_policy, policy_io.save_policy, policy_io.policy_template)


def test_loading_a_policy_imports_neither_mjx_nor_the_trainer(tmp_path):
    path = policy_io.save_policy(str(tmp_path / "policy.npz"), _random_policy(), CFG)
    code = ("import sys; from egait import export, policy_io; p = policy_io.load_policy(sys.argv[1]); "
            "assert p.params.log_std.shape == (12,); "
            "print(sorted(m for m in ('mujoco', 'mujoco.mjx', 'egait.env', 'egait.trainer') if m in sys.modules))")
    env = dict(os.environ, PYTHONPATH=REPO, JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", code, path], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == "[]"
