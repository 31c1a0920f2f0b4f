"""ONNX export: parity with the JAX policy, metadata, every source form, the refusal to keep a
failing file, and loading without JAX."""

import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("onnxruntime")

import egait
from egait import export, policy_io, presets
from egait import networks as nw
from egait.config import NoiseConfig
from egait.hw.onnx_policy import open_policy
from egait.obs import ObsSpec
from egait.robots import GO1


@pytest.fixture(scope="module")
def trained_like():
    """A cpu-smoke policy with randomized weights and a normalizer that has seen data, so the
    export must reproduce non-trivial statistics (an untouched normalizer is the identity)."""
    cfg = presets.cpu_smoke()
    nets, template = policy_io.policy_template(cfg)
    spec = ObsSpec.for_joints(12, cfg.env.history_len)
    params = nw.init_params(jax.random.PRNGKey(3), nets, spec.size, template.critic_norm.mean.shape[0])
    data = jax.random.normal(jax.random.PRNGKey(4), (512, spec.size)) * 2.0 + 0.5
    params = params.replace(obs_norm=nw.update_normalizer(params.obs_norm, data))
    return params, cfg, nets


def _reference(nets, params, obs):
    with jax.default_matmul_precision("highest"):
        return np.asarray(nw.make_policy(nets, params, deterministic=True)(jnp.asarray(obs)))


def test_parity_on_1000_random_observations(trained_like, tmp_path):
    params, cfg, nets = trained_like
    path = export.to_onnx((params, cfg), str(tmp_path / "p.onnx"))
    pol = open_policy(path)
    rng = np.random.default_rng(0)
    mean, std = np.asarray(params.obs_norm.mean), np.asarray(params.obs_norm.std)
    obs = (mean + std * rng.normal(0, 3, (1000, mean.size))).astype(np.float32)  # clip exercised too
    out = pol(obs)
    assert out.shape == (1000, 12) and out.dtype == np.float32
    assert np.max(np.abs(out - _reference(nets, params, obs))) <= 1e-5
    # a single observation gives a single action
    np.testing.assert_allclose(pol(obs[0]), out[0], atol=1e-6)


def test_metadata_carries_what_a_runner_needs(trained_like, tmp_path):
    params, cfg, _ = trained_like
    pol = open_policy(export.to_onnx((params, cfg), str(tmp_path / "p.onnx")))
    m = pol.metadata
    assert pol.obs_spec == ObsSpec.for_joints(12, cfg.env.history_len)
    assert m["joint_names"] == list(GO1.joint_names)
    np.testing.assert_allclose(m["default_pose"], GO1.default_pose)
    assert (m["kp"], m["kd"], m["action_scale"], m["hip_scale"]) == (GO1.kp, GO1.kd, GO1.action_scale, GO1.hip_scale)
    np.testing.assert_allclose(m["torque_limits"], GO1.torque_limits)
    assert m["control_dt"] == pytest.approx(0.02)
    assert m["robot"] == "go1" and m["egait_version"] == egait.__version__
    assert m["config_hash"] == export.config_hash(cfg.to_dict())
    assert set(export.METADATA_KEYS) <= set(m)
    assert os.stat(pol.path).st_mode & 0o044 == 0o044  # readable by the runner's user, not owner-only


@pytest.mark.parametrize("noise", [NoiseConfig(joint_pos=0.02, joint_vel=0.7, gravity=0.0), NoiseConfig(enabled=False)])
def test_metadata_records_the_noise_the_policy_trained_with(trained_like, tmp_path, noise):
    params, cfg, _ = trained_like
    cfg = cfg.replace(env=cfg.env.replace(noise=noise))
    spec = open_policy(export.to_onnx((params, cfg), str(tmp_path / "p.onnx"), check=False)).obs_spec
    on = noise.enabled
    want = {"gravity": noise.gravity * on, "command": 0.0, "joint_pos": noise.joint_pos * on,
            "joint_vel": noise.joint_vel * on, "action": 0.0, "last_action": 0.0}
    assert {t.name: t.noise for t in spec.terms} == want
    # the layout and scales are those of the policy's observation, whatever the noise
    assert [(t.name, t.size, t.scale) for t in spec.terms] == [
        (t.name, t.size, t.scale) for t in ObsSpec.for_joints(12, cfg.env.history_len).terms]


def test_every_source_form_gives_the_same_graph(trained_like, tmp_path):
    params, cfg, _ = trained_like
    run = tmp_path / "run"
    policy_io.save_policy(str(run / "policy.npz"), jax.device_get(params), cfg, alpha=1.0)
    obs = np.random.default_rng(1).normal(size=(16, ObsSpec.for_joints(12, cfg.env.history_len).size))
    outs = [open_policy(export.to_onnx(src, str(tmp_path / f"{i}.onnx")))(obs)
            for i, src in enumerate([(params, cfg), str(run), str(run / "policy.npz"),
                                     policy_io.load_policy(str(run))])]
    for o in outs[1:]:
        np.testing.assert_allclose(o, outs[0], atol=1e-6)


def test_failing_parity_check_leaves_no_file(trained_like, tmp_path):
    params, cfg, _ = trained_like
    path = tmp_path / "p.onnx"
    with pytest.raises(RuntimeError, match="parity"):
        export.to_onnx((params, cfg), str(path), tolerance=-1.0)  # no error can pass a negative bound
    assert os.listdir(tmp_path) == []  # neither the file nor a temporary of it


def test_bad_sources_and_foreign_models_are_clear_errors(tmp_path):
    with pytest.raises(TypeError, match="source must be"):
        export.to_onnx(42, str(tmp_path / "x.onnx"))
    import onnx
    from onnx import TensorProto, helper

    g = helper.make_graph([helper.make_node("Identity", ["obs"], ["actions"])], "g",
                          [helper.make_tensor_value_info("obs", TensorProto.FLOAT, [1, 2])],
                          [helper.make_tensor_value_info("actions", TensorProto.FLOAT, [1, 2])])
    foreign = str(tmp_path / "foreign.onnx")
    onnx.save(helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)]), foreign)
    with pytest.raises(ValueError, match="not an egait policy"):
        open_policy(foreign)


def test_build_onnx_checks_its_inputs(tmp_path):
    meta = export.robot_metadata(GO1, ObsSpec.for_joints(12, 2), 0.02, 10.0, "x")
    w = [(np.zeros((108, 4), np.float32), np.zeros(4, np.float32)), (np.zeros((4, 12)), np.zeros(12))]
    with pytest.raises(ValueError, match="inputs"):
        export.build_onnx(w, np.zeros(100), np.ones(100), meta, str(tmp_path / "a.onnx"))
    with pytest.raises(ValueError, match="missing"):
        export.build_onnx(w, np.zeros(108), np.ones(108), {"robot": "go1"}, str(tmp_path / "b.onnx"))


def test_load_and_run_without_jax(trained_like, tmp_path):
    params, cfg, _ = trained_like
    path = export.to_onnx((params, cfg), str(tmp_path / "p.onnx"))
    obs = np.random.default_rng(2).normal(size=(3, 1620)).astype(np.float32)
    np.save(tmp_path / "obs.npy", obs)
    code = (
        "import sys; sys.modules['jax'] = None; sys.modules['flax'] = None\n"
        "import numpy as np, json\n"
        "from egait import export\n"
        f"p = export.load({str(path)!r})\n"  # the reader, as export.load (README) names it
        f"print(json.dumps(p(np.load({str(tmp_path / 'obs.npy')!r})).tolist()))\n"
        "assert 'jax' not in sys.modules or sys.modules['jax'] is None\n"
    )
    env = dict(os.environ, PYTHONPATH=os.path.dirname(os.path.dirname(os.path.abspath(export.__file__))))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    np.testing.assert_allclose(np.array(json.loads(out.stdout)), open_policy(path)(obs), atol=1e-6)


def test_a_file_exported_before_the_actuator_and_estimator_entries_loads_with_their_defaults(tmp_path):
    """The one place that reads an entry an old file lacks is PolicyMetadata: "pd" and no
    estimator, typed fields of the loaded policy (no reader supplies its own default)."""
    import onnx

    spec = ObsSpec.for_joints(12, 2)
    meta = export.robot_metadata(GO1, spec, 0.02, 10.0, "x")
    path = export.build_onnx([(np.zeros((spec.size, 12), np.float32), np.zeros(12, np.float32))],
                             np.zeros(spec.size), np.ones(spec.size), meta, str(tmp_path / "new.onnx"))
    model = onnx.load(path)
    old = {p.key: p.value for p in model.metadata_props
           if p.key not in ("actuator", "estimated_terms", "estimated_ranges", "policy_sha256")}
    del model.metadata_props[:]
    onnx.helper.set_model_props(model, old)
    onnx.save(model, str(tmp_path / "old.onnx"))
    pol = open_policy(str(tmp_path / "old.onnx"))
    assert "actuator" not in pol.metadata
    assert (pol.actuator, pol.estimated_terms, pol.estimated_ranges) == ("pd", (), ())
    assert pol.typed_metadata.obs_spec == pol.obs_spec == spec


def test_the_reading_side_imports_nothing_of_the_writing_side():
    """egait.export writes and re-exports the reader as `load` (README); the reader
    (egait.hw.onnx_policy, egait.hw.policy_file) imports neither egait.export nor JAX."""
    import ast

    assert export.load is open_policy
    root = os.path.dirname(os.path.abspath(export.__file__))
    for name in ("onnx_policy.py", "policy_file.py"):
        tree = ast.parse(open(os.path.join(root, "hw", name)).read())
        imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        assert not {m for m in imported if m and m.split(".")[0] in ("jax", "onnx") or m == "egait.export"}, name
    code = "import sys, egait.hw.onnx_policy; print(sorted(m for m in sys.modules if m.split('.')[0] == 'jax'))"
    env = dict(os.environ, PYTHONPATH=os.path.dirname(root))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stderr


def test_the_script_refuses_an_existing_out_unless_force(trained_like, tmp_path, capsys):
    """examples/export.py: a second export to the same file is refused (the file as it was),
    --force replaces it."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("example_export", os.path.join(
        os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "examples", "export.py"))
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    params, cfg, _ = trained_like
    policy_io.save_policy(str(tmp_path / "policy.npz"), params, cfg)
    assert script.main([str(tmp_path)]) == 0
    out = tmp_path / "policy.onnx"
    before = out.read_bytes()
    out.write_bytes(b"the user's own edit")
    with pytest.raises(SystemExit) as e:
        script.main([str(tmp_path)])
    assert e.value.code == 2 and out.read_bytes() == b"the user's own edit"
    assert capsys.readouterr().err.strip().splitlines()[-1].endswith(
        f"argument --out: {out} exists: pass --force to replace it, or choose another --out")
    assert script.main([str(tmp_path), "--force"]) == 0
    assert out.read_bytes() == before  # the same policy exports to the same bytes
