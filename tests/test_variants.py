"""Training variants side by side in one program, and the portable per-policy checkpoint:
a run of two Go1 variants (observation normalizers on / off, two reset distributions),
resumed on "another machine" from the small per-policy files alone."""

import dataclasses
import json
import os

import jax
import numpy as np
import optax
import pytest

from egait import checkpoint, policy_axis, ppo, presets, run_dirs, run_pack, train_log, trainer
from egait import networks as nw
from egait.config import TrainConfig
from egait.policy_axis import PER_POLICY_FIELDS, check_same_program

BASE = presets.cpu_smoke().replace(ppo=presets.cpu_smoke().ppo.replace(num_envs=8, minibatches=2),
                                   total_steps=8 * 24 * 2)


VARIANTS = {"norm": policy_axis.get_variant("norm_nominal")(BASE), "raw": policy_axis.get_variant("raw_released")(BASE)}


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
        assert pol.metadata["alpha"] == vcfg.env.reward.alpha and pol.metadata["iteration"] == 2


def test_normalizers_follow_each_variant(run):
    root, _ = run
    norm = trainer.load_policy(str(root / "run" / "norm")).params
    raw = trainer.load_policy(str(root / "run" / "raw")).params
    assert float(norm.obs_norm.count) == 2 * 8 * 24 and float(norm.critic_norm.count) == 2 * 8 * 24
    # never updated: the identity, exactly as an empty normalizer
    assert float(raw.obs_norm.count) == 0.0 and float(raw.critic_norm.count) == 0.0
    np.testing.assert_array_equal(np.asarray(raw.obs_norm.mean), 0.0)
    rows = train_log.read_metrics(str(root / "run" / "raw"))
    assert all(r["normalizer/obs_max_std"] == pytest.approx(1.0, abs=1e-4) for r in rows)
    assert train_log.read_metrics(str(root / "run" / "norm"))[-1]["normalizer/obs_max_std"] > 1.1


def test_portable_checkpoint_is_small_and_restores_everything_but_the_envs_and_adam(run):
    root, r = run
    from egait.env import Env

    env = Env(BASE.env)
    nets = nw.make_networks(env.action_size, BASE.network)
    specs = policy_axis.policy_specs(BASE, variants=VARIANTS)
    fresh = ppo.init_stacked_train_state(env, nets, BASE, [s.config for s in specs])
    full, _ = checkpoint.restore(str(root / "run" / "checkpoint.npz"), fresh)
    restored = run_dirs.restore_portable(env, fresh, r.policy_dirs)
    for part in ("params", "env_params", "iteration", "env_steps", "knobs"):
        for x, y in zip(jax.tree.leaves(getattr(restored, part)), jax.tree.leaves(getattr(full, part))):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    np.testing.assert_array_equal(np.asarray(ppo.learning_rate(restored)), np.asarray(ppo.learning_rate(full)))
    np.testing.assert_array_equal(np.asarray(restored.knobs.update_normalizers), [True, False])
    # Adam starts afresh: the moment estimates of a new run (zeros), not the trained ones
    moments = lambda ts: [optax.tree_utils.tree_get(ts.opt_state, k) for k in ("mu", "nu")]
    assert max(float(np.abs(np.asarray(m)).max()) for m in jax.tree.leaves(moments(full))) > 0
    for x, y in zip(jax.tree.leaves(moments(restored)), jax.tree.leaves(moments(fresh))):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    # fresh episodes: every env at step 0
    np.testing.assert_array_equal(np.asarray(restored.env_state.step), 0)
    # the go1-flat networks' portable state: about 5 MB, so that four policies and what they
    # need travel in one ~20 MB pack
    cfg = presets.go1_flat()
    nets = nw.make_networks(12, cfg.network)
    small = cfg.replace(ppo=cfg.ppo.replace(num_envs=4))
    shapes = jax.eval_shape(lambda k: run_dirs.portable_state(ppo.init_train_state(Env(cfg.env), nets, small, k)),
                            jax.random.PRNGKey(0))
    nbytes = sum(int(np.prod(x.shape)) * x.dtype.itemsize for x in jax.tree.leaves(shapes))
    params = sum(int(np.prod(x.shape)) * x.dtype.itemsize for x in jax.tree.leaves(shapes["params"]))
    assert params < nbytes < params + 1e6 and 4e6 < nbytes < 6e6


def test_a_run_resumes_in_a_fresh_directory_from_its_pack_alone(run, tmp_path):
    # what one machine carries to another: the pack (config.json and per policy its metrics,
    # policy and portable state), unpacked in a fresh directory; the resume reads the portable
    # state alone (no checkpoint.npz, and the policy files removed before it), and each variant
    # goes on as its own run
    root, r = run
    pack_dir, fresh_dir = tmp_path / "pack", tmp_path / "elsewhere" / "run"
    written = run_pack.pack(str(root / "run"), str(pack_dir))
    assert sorted(os.listdir(pack_dir)) == ["config.json", "norm.zip", "raw.zip"] == sorted(map(os.path.basename,
                                                                                                   written))
    with pytest.raises(run_pack.PackError, match="config.json exists"):
        run_pack.pack(str(root / "run"), str(pack_dir))  # nothing of the first pack is replaced
    run_pack.unpack(str(pack_dir), str(fresh_dir))
    before = {}
    for n in VARIANTS:
        assert sorted(os.listdir(fresh_dir / n)) == ["metrics.jsonl", "policy.npz", "train_state.npz"]
        a, b = trainer.load_policy(str(root / "run" / n)), trainer.load_policy(str(fresh_dir / n))
        assert a.config == b.config and a.metadata["iteration"] == b.metadata["iteration"] == 2
        for x, y in zip(jax.tree.leaves(a.params), jax.tree.leaves(b.params)):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
        assert (fresh_dir / n / "metrics.jsonl").read_bytes() == (root / "run" / n / "metrics.jsonl").read_bytes()
        before[n] = b.params
        os.remove(fresh_dir / n / "policy.npz")
    assert not (fresh_dir / "checkpoint.npz").exists()
    r2 = trainer.resume(str(fresh_dir), total_steps=8 * 24 * 4, progress=False)
    assert r2.iterations == 4
    for n in VARIANTS:
        assert [row["iteration"] for row in train_log.read_metrics(str(fresh_dir / n))] == [1, 2, 3, 4]
        after = trainer.load_policy(str(fresh_dir / n))
        assert after.metadata["iteration"] == 4 and after.config == VARIANTS[n].replace(total_steps=8 * 24 * 4)
        assert not np.allclose(np.asarray(after.params.log_std), np.asarray(before[n].log_std))
    assert float(trainer.load_policy(str(fresh_dir / "raw")).params.obs_norm.count) == 0.0
    with pytest.raises(run_pack.PackError, match="not a new or empty directory"):
        run_pack.unpack(str(pack_dir), str(fresh_dir))


def test_a_pack_with_missing_or_foreign_members_is_refused(run, tmp_path):
    import zipfile

    root, _ = run
    pack_dir = tmp_path / "pack"
    run_pack.pack(str(root / "run"), str(pack_dir))
    with zipfile.ZipFile(pack_dir / "raw.zip", "a") as z:
        z.writestr("../../escape.txt", "x")
    with pytest.raises(run_pack.PackError, match=r"raw\.zip holds .*escape.*, a pack archive holds exactly"):
        run_pack.unpack(str(pack_dir), str(tmp_path / "a"))
    os.remove(pack_dir / "raw.zip")
    with pytest.raises(run_pack.PackError, match=r"raw\.zip is missing"):
        run_pack.unpack(str(pack_dir), str(tmp_path / "b"))
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists() and not (tmp_path / "escape.txt").exists()


def test_variants_that_cannot_share_a_program_are_refused():
    other = BASE.replace(env=BASE.env.replace(sim_dt=0.004))
    with pytest.raises(ValueError, match=r"variant 'fast' differs from the base config in env\.sim_dt"):
        policy_axis.policy_specs(BASE, variants={"fast": other})
    with pytest.raises(ValueError, match="variant names must be non-empty directory names"):
        policy_axis.policy_specs(BASE, variants={"a/b": BASE})
    # every per-policy field may differ
    ok = BASE
    for path, value in zip(PER_POLICY_FIELDS, (3, 0.3, (0.8, 1.2), 0.05, False)):
        ok = _set(ok, path.split("."), value)
    assert ok != BASE
    check_same_program(BASE, ok)
    specs = policy_axis.policy_specs(BASE, alphas=[0.0, 1.0], variants={"a": BASE, "b": ok})
    assert [s.name for s in specs] == ["a_alpha_0_seed_0", "a_alpha_1_seed_0", "b_alpha_0_seed_3", "b_alpha_1_seed_3"]
    assert [s.config.env.reward.alpha for s in specs] == [0.0, 1.0, 0.0, 1.0]


def _set(cfg, path, value):
    if len(path) == 1:
        return dataclasses.replace(cfg, **{path[0]: value})
    return dataclasses.replace(cfg, **{path[0]: _set(getattr(cfg, path[0]), path[1:], value)})
