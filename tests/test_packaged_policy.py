"""The trained Go1 policy shipped in egait/policies/go1_flat: its files agree with each other,
and it walks in C MuJoCo (a different simulator build than the MJX it was trained in)."""

import json
import os

import numpy as np
import pytest

from egait import export, policies, robots
from egait.config import TrainConfig
from egait.hw.onnx_policy import open_policy

pytest.importorskip("onnxruntime")
pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def onnx_policy():
    return open_policy(policies.onnx_path("go1_flat"))


def test_lookup_and_unknown_names():
    assert "go1_flat" in policies.names()
    d = policies.directory("go1_flat")
    for f in ("policy.onnx", "policy.npz", "config.json", "metrics.jsonl", "README.md"):
        assert os.path.isfile(os.path.join(d, f)), f
    with pytest.raises(ValueError, match="policy name must be one of"):
        policies.directory("go2_stairs")


def test_onnx_matches_the_jax_parameters_and_config(onnx_policy):
    from egait import trainer

    pol = trainer.load_policy(policies.directory("go1_flat"))
    with open(os.path.join(policies.directory("go1_flat"), "config.json")) as f:
        assert TrainConfig.from_dict(json.load(f)["config"]) == pol.config
    assert onnx_policy.metadata["config_hash"] == export.config_hash(pol.metadata["config"])
    assert onnx_policy.metadata["joint_names"] == list(robots.GO1.joint_names)
    obs = np.random.default_rng(0).normal(0.0, 1.0, (64, onnx_policy.obs_dim)).astype(np.float32)
    assert np.max(np.abs(onnx_policy(obs) - np.asarray(pol.act(obs)))) <= 1e-4  # default matmul precision
    assert pol.config.env.reward.alpha == 1.0


@pytest.mark.parametrize("vx", [1.0, 1.5])
def test_it_walks_in_c_mujoco(onnx_policy, vx):
    from egait import sim2sim

    log = sim2sim.run_policy(onnx_policy, [vx, 0.0, 0.0], seconds=6.0)
    assert not log.fell
    late = log.time >= 2.0
    achieved = float(np.mean(log.base_lin_vel_body[late, 0]))
    assert 0.8 * vx <= achieved <= 1.25 * vx, achieved
    c = log.contacts[late]
    assert (c.any(axis=0) & ~c.all(axis=0)).all()  # every foot lifts and lands: it steps, not slides
