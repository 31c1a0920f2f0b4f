"""Training variants side by side in one program, and the portable per-policy checkpoint:
a run of two Go1 variants (observation normalizers on / off, two reset distributions),
resumed on "another machine" from the small per-policy files alone."""

import dataclasses
import json
import os
import shutil

import jax
import numpy as np
import pytest

from egait import checkpoint, ppo, presets, trainer
from egait.config import PER_POLICY_FIELDS, TrainConfig, check_same_program

BASE = presets.cpu_smoke().replace(ppo=presets.cpu_smoke().ppo.replace(num_envs=8, minibatches=2),
                                   total_steps=8 * 24 * 2)


VARIANTS = {"norm": presets.get_variant("norm_nominal")(BASE), "raw": presets.get_variant("raw_released")(BASE)}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("variants")
    r = trainer.train(BASE, str(root / "run"), variants=VARIANTS, progress=False)
    return root, r


def test_policies_are_named_after_variants_and_keep_their_configs(run):
    root, r = run
    assert [os.path.basename(d) for d in r.policy_dirs] == ["norm", "raw"]
    saved = json.loads((root / "run" / "config.json").read_text())
    assert saved["policies"] == ["norm", "raw"]
    assert {k: TrainConfig.from_dict(v) for k, v in saved["variants"].items()} == VARIANTS
    for name, vcfg in VARIANTS.items():
        pol = trainer.load_policy(str(root / "run" / name))
        assert pol.config == vcfg
        assert pol.metadata["alpha"] == vcfg.env.reward.energy and pol.metadata["iteration"] == 2


def test_normalizers_follow_each_variant(run):
    root, _ = run
    norm = trainer.load_policy(str(root / "run" / "norm")).params
    raw = trainer.load_policy(str(root / "run" / "raw")).params
    assert float(norm.obs_norm.count) == 2 * 8 * 24 and float(norm.critic_norm.count) == 2 * 8 * 24
    # never updated: the identity, exactly as an empty normalizer
    assert float(raw.obs_norm.count) == 0.0 and float(raw.critic_norm.count) == 0.0
    np.testing.assert_array_equal(np.asarray(raw.obs_norm.mean), 0.0)
    rows = trainer.read_metrics(str(root / "run" / "raw"))
    assert all(r["normalizer/obs_max_std"] == pytest.approx(1.0, abs=1e-4) for r in rows)
    assert trainer.read_metrics(str(root / "run" / "norm"))[-1]["normalizer/obs_max_std"] > 1.1


def test_portable_checkpoint_is_small_and_restores_everything_but_the_envs(run):
    root, r = run
    from egait.env import Env

    env = Env(BASE.env)
    full, _ = checkpoint.restore(str(root / "run" / "checkpoint.npz"), trainer._stacked_init(
        env, trainer.nw.make_networks(env.action_size, BASE.network), BASE,
        trainer.policy_specs(BASE, variants=VARIANTS)))
    restored = trainer.restore_portable(env, jax.tree.map(np.asarray, full), r.policy_dirs)
    for part in ("params", "opt_state", "env_params", "iteration", "env_steps", "knobs"):
        for x, y in zip(jax.tree.leaves(getattr(restored, part)), jax.tree.leaves(getattr(full, part))):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    np.testing.assert_array_equal(np.asarray(restored.knobs.update_normalizers), [True, False])
    # fresh episodes: every env at step 0
    np.testing.assert_array_equal(np.asarray(restored.env_state.step), 0)
    # the go1-flat networks' portable checkpoint fits a 16 MB file
    cfg = presets.go1_flat()
    nets = trainer.nw.make_networks(12, cfg.network)
    small = cfg.replace(ppo=cfg.ppo.replace(num_envs=4))
    shapes = jax.eval_shape(lambda k: ppo.init_train_state(Env(cfg.env), nets, small, k).replace(env_state=None),
                            jax.random.PRNGKey(0))
    nbytes = sum(int(np.prod(x.shape)) * x.dtype.itemsize for x in jax.tree.leaves(shapes))
    assert 10e6 < nbytes < 16e6


def test_resume_from_the_portable_files_alone(run, tmp_path):
    root, r = run
    carried = tmp_path / "carried"
    shutil.copytree(root / "run", carried, ignore=shutil.ignore_patterns("checkpoint.npz", "policy.npz",
                                                                         "events.out.*"))
    before = {n: trainer.load_policy(str(root / "run" / n)).params for n in VARIANTS}
    r2 = trainer.resume(str(carried), total_steps=8 * 24 * 4, progress=False)
    assert r2.iterations == 4
    for n in VARIANTS:
        assert [row["iteration"] for row in trainer.read_metrics(str(carried / n))] == [1, 2, 3, 4]
        after = trainer.load_policy(str(carried / n))
        assert after.metadata["iteration"] == 4 and after.config == VARIANTS[n].replace(total_steps=8 * 24 * 4)
        assert not np.allclose(np.asarray(after.params.log_std), np.asarray(before[n].log_std))
    assert float(trainer.load_policy(str(carried / "raw")).params.obs_norm.count) == 0.0


def test_variants_that_cannot_share_a_program_are_refused():
    other = BASE.replace(env=BASE.env.replace(sim_dt=0.004))
    with pytest.raises(ValueError, match=r"variant 'fast' differs from the base config in env\.sim_dt"):
        trainer.policy_specs(BASE, variants={"fast": other})
    with pytest.raises(ValueError, match="variant names must be non-empty directory names"):
        trainer.policy_specs(BASE, variants={"a/b": BASE})
    # every per-policy field may differ
    ok = BASE
    for path, value in zip(PER_POLICY_FIELDS, (3, 0.3, (0.8, 1.2), 0.05, False)):
        ok = _set(ok, path.split("."), value)
    assert ok != BASE
    check_same_program(BASE, ok)
    specs = trainer.policy_specs(BASE, alphas=[0.0, 1.0], variants={"a": BASE, "b": ok})
    assert [s.name for s in specs] == ["a_alpha_0_seed_0", "a_alpha_1_seed_0", "b_alpha_0_seed_3", "b_alpha_1_seed_3"]
    assert [s.config.env.reward.energy for s in specs] == [0.0, 1.0, 0.0, 1.0]


def _set(cfg, path, value):
    if len(path) == 1:
        return dataclasses.replace(cfg, **{path[0]: value})
    return dataclasses.replace(cfg, **{path[0]: _set(getattr(cfg, path[0]), path[1:], value)})
