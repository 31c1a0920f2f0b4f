"""ONNX export of the deterministic actor (observation normalizer and estimator included).

The graph is written directly with `onnx.helper` from numpy weights: Sub/Div/Clip for the
normalizer, then MatMul/Add/Elu per hidden layer, MatMul/Add for the action mean. A policy
with an estimator is one graph too: the estimator's MLP reads the normalized history, and
the actor reads [normalized history, estimate] (Concat).

  input  `obs`      float32 [batch, obs_dim]
  output `actions`  float32 [batch, num_joints]
  output `estimate` float32 [batch, num_estimated]   (only with an estimator; for logging)

Metadata props (all JSON strings) carry what a runner needs to use the policy correctly:
`obs_spec`, `joint_names`, `default_pose`, `action_scale`, `hip_scale`, `joint_action_scale`,
`kp`, `kd`, `control_dt`, `torque_limits`, `joint_lower`, `joint_upper`, `action_clip`, `robot`, `egait_version`,
`config_hash`, `weights_sha256` (the hash of the graph, operators and weights),
`policy_sha256` (the hash of the graph, the opset imports and every other metadata entry:
what the runner checks before it acts on any of it), and `actuator` (the actuator model
the policy trained with, egait.actuator) and `estimated_terms` (names of the estimate's
entries, each scaled to [−1, 1] over its training range `estimated_ranges`). `obs_spec` is
the layout the policy trained on, as its policy file recorded it (`egait.policy_io.Policy.obs_spec`).
`build_onnx` refuses metadata the runner would refuse (`egait.hw.policy_file.PolicyMetadata`),
so that no such file is written, and writes through `egait.atomic_file.atomic_write`.

This module writes; reading a policy file back is `egait.hw.onnx_policy.open_policy` (numpy
and onnxruntime only), also importable here as `load`. `build_onnx` imports only numpy, onnx,
egait.atomic_file, egait.obs and egait.hw, so that the robot computer (no JAX) can use it;
`to_onnx` imports JAX lazily.
"""

from __future__ import annotations

import hashlib
import json
import os
from typing import Any, Mapping, Sequence

import numpy as np

import egait
from egait.atomic_file import atomic_write
from egait.hw.onnx_policy import open_policy as load  # noqa: F401 (the reader, for code that imports it here)
from egait.hw.policy_file import POLICY_HASH_KEY, WEIGHTS_KEY, PolicyMetadata, policy_sha256, weights_sha256
from egait.obs import ObsSpec

OPSET = 17
PARITY_TOL = 1e-5

METADATA_KEYS = (
    "obs_spec",
    "joint_names",
    "default_pose",
    "action_scale",
    "hip_scale",
    "joint_action_scale",
    "kp",
    "kd",
    "control_dt",
    "torque_limits",
    "action_clip",
    "robot",
    "egait_version",
    "config_hash",
)


def config_hash(config: Mapping[str, Any]) -> str:
    """Short, stable hash of a JSON-serializable config (sha256 of its sorted JSON, 16 hex)."""
    text = json.dumps(config, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def robot_metadata(robot, obs_spec: ObsSpec, control_dt: float, action_clip: float, cfg_hash: str,
                   actuator: str = "pd", estimated_terms: Sequence[str] = (),
                   estimated_ranges: Sequence[Sequence[float]] = ()) -> dict:
    """The metadata dict `build_onnx` writes, from an `egait.robots.Robot` (every value JSON).

    Args:
      obs_spec: the observation layout the policy reads (with its trained noise).
      control_dt: policy period (s). action_clip: |limit| of the raw action.
      cfg_hash: `config_hash` of the training config.
      actuator: the actuator model it trained with (egait.actuator.ACTUATORS).
      estimated_terms: [P] names of the estimator's outputs; estimated_ranges: [P] [lo, hi].
    """
    return {
        "actuator": actuator,
        "estimated_terms": list(estimated_terms),
        "estimated_ranges": [list(r) for r in estimated_ranges],
        "obs_spec": json.loads(obs_spec.to_json()),
        "joint_names": list(robot.joint_names),
        "default_pose": list(robot.default_pose),
        "action_scale": robot.action_scale,
        "hip_scale": robot.hip_scale,
        "joint_action_scale": list(robot.joint_action_scale),
        "kp": robot.kp,
        "kd": robot.kd,
        "control_dt": control_dt,
        "torque_limits": list(robot.torque_limits),
        "joint_lower": list(robot.joint_lower),
        "joint_upper": list(robot.joint_upper),
        "action_clip": action_clip,
        "robot": robot.name,
        "egait_version": egait.__version__,
        "config_hash": cfg_hash,
    }


def build_onnx(
    layers: Sequence[tuple[np.ndarray, np.ndarray]],
    obs_mean: np.ndarray,
    obs_std: np.ndarray,
    metadata: Mapping[str, Any],
    path: str,
    obs_clip: float = 10.0,
    estimator_layers: Sequence[tuple[np.ndarray, np.ndarray]] = (),
) -> str:
    """Writes an MLP policy with its observation normalizer (and estimator) as ONNX, atomically.

    Args:
      layers: the actor, [(W [in, out], b [out]), ...]; ELU after every layer but the last.
      obs_mean, obs_std: [obs_dim] normalizer statistics; the graph computes
        clip((obs − mean) / std, ±obs_clip) before the first layer.
      metadata: see module docstring; every value is stored as JSON.
      path: output file; written whole or not at all (`egait.atomic_file.atomic_write`).
      estimator_layers: the estimator MLP (same layout) on the normalized observation, or ();
        the actor's first layer then takes obs_dim + its output size inputs.
    Returns:
      path.
    Raises:
      ValueError: layer sizes that do not chain, a missing metadata entry, or an `obs_spec`
        whose size is not the normalizer's.
      egait.hw.policy_file.PolicyFileError (a ValueError): an entry the runner would refuse.
    """
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    obs_dim = int(np.asarray(obs_mean).shape[0])
    est_dim = int(estimator_layers[-1][0].shape[1]) if estimator_layers else 0
    if estimator_layers and estimator_layers[0][0].shape[0] != obs_dim:
        raise ValueError(f"estimator's first layer expects {estimator_layers[0][0].shape[0]} inputs, "
                         f"normalizer has {obs_dim}")
    if layers[0][0].shape[0] != obs_dim + est_dim:
        raise ValueError(f"first layer expects {layers[0][0].shape[0]} inputs, normalizer and estimator give "
                         f"{obs_dim} + {est_dim}")
    missing = [k for k in METADATA_KEYS if k not in metadata]
    if missing:
        raise ValueError(f"metadata is missing {missing}")
    # the runner's own checks, so that no file it would refuse (a Kp the LowCmd carries as 0 or
    # above the Go1's maximum, a default pose outside the joint range, …) is ever written
    typed = PolicyMetadata.from_dict(dict(metadata))
    if typed.obs_spec.size != obs_dim:
        raise ValueError(f"metadata obs_spec: must describe the normalizer's {obs_dim} values, "
                         f"it describes {typed.obs_spec.size}")
    act_dim = int(layers[-1][0].shape[1])

    inits = [
        numpy_helper.from_array(np.asarray(obs_mean, np.float32), "obs_mean"),
        numpy_helper.from_array(np.asarray(obs_std, np.float32), "obs_std"),
        numpy_helper.from_array(np.asarray(-obs_clip, np.float32), "clip_lo"),
        numpy_helper.from_array(np.asarray(obs_clip, np.float32), "clip_hi"),
    ]
    nodes = [
        helper.make_node("Sub", ["obs", "obs_mean"], ["centred"]),
        helper.make_node("Div", ["centred", "obs_std"], ["scaled"]),
        helper.make_node("Clip", ["scaled", "clip_lo", "clip_hi"], ["x0"]),
    ]

    def mlp(x, mlp_layers, prefix, output):
        for i, (w, b) in enumerate(mlp_layers):
            inits.extend([numpy_helper.from_array(np.asarray(w, np.float32), f"{prefix}W{i}"),
                          numpy_helper.from_array(np.asarray(b, np.float32), f"{prefix}b{i}")])
            last = i == len(mlp_layers) - 1
            nodes.append(helper.make_node("MatMul", [x, f"{prefix}W{i}"], [f"{prefix}mm{i}"]))
            out = output if last else f"{prefix}pre{i}"
            nodes.append(helper.make_node("Add", [f"{prefix}mm{i}", f"{prefix}b{i}"], [out]))
            if not last:
                nodes.append(helper.make_node("Elu", [f"{prefix}pre{i}"], [f"{prefix}h{i}"], alpha=1.0))
                x = f"{prefix}h{i}"

    outputs = [helper.make_tensor_value_info("actions", TensorProto.FLOAT, ["batch", act_dim])]
    actor_in = "x0"
    if estimator_layers:
        mlp("x0", estimator_layers, "est_", "estimate")
        nodes.append(helper.make_node("Concat", ["x0", "estimate"], ["actor_in"], axis=-1))
        actor_in = "actor_in"
        outputs.append(helper.make_tensor_value_info("estimate", TensorProto.FLOAT, ["batch", est_dim]))
    mlp(actor_in, layers, "", "actions")
    graph = helper.make_graph(
        nodes,
        "egait_actor",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", obs_dim])],
        outputs,
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="egait")
    model.ir_version = min(model.ir_version, 9)  # readable by older onnxruntime builds on robot computers
    helper.set_model_props(model, hashed_props(model.SerializeToString(), metadata))
    onnx.checker.check_model(model)
    return atomic_write(path, model.SerializeToString())  # mode 0644: the robot's runner may be another user


def hashed_props(model: bytes, metadata: Mapping[str, Any]) -> dict[str, str]:
    """The metadata props of a policy file (each value as JSON) with its two hashes:
    `weights_sha256` of the graph, and `policy_sha256` of the graph, the opset imports and
    every other entry, as the runner reads them back (`egait.hw.policy_file.policy_sha256`).

    Args:
      model: the serialized model; its graph and opset serialize the same with or without
        the metadata props.
    """
    props = {k: json.dumps(v) for k, v in metadata.items() if k != POLICY_HASH_KEY}
    props[WEIGHTS_KEY] = json.dumps(weights_sha256(model))
    decoded = {k: json.loads(v) for k, v in props.items()}  # what a reader decodes
    props[POLICY_HASH_KEY] = json.dumps(policy_sha256(model, decoded))
    return props


# ---------------------------------------------------------------------------------------------
# from a trained policy (needs JAX)


def _layers_from_flax(actor_params: Mapping) -> list[tuple[np.ndarray, np.ndarray]]:
    p = actor_params["params"]
    names = sorted(p, key=lambda n: int(n.split("_")[-1]))
    return [(np.asarray(p[n]["kernel"], np.float32), np.asarray(p[n]["bias"], np.float32)) for n in names]


def as_policy(source):
    """An `egait.policy_io.Policy` from what `to_onnx` accepts (see there)."""
    from egait import policy_io

    if isinstance(source, policy_io.Policy):
        return source
    if isinstance(source, (str, os.PathLike)):
        return policy_io.load_policy(os.fspath(source))
    if isinstance(source, tuple) and len(source) == 2:  # (PolicyParams, TrainConfig)
        params, cfg = source
        nets, _ = policy_io.policy_template(cfg, policy_io.param_sizes(params))
        return policy_io.Policy(nets=nets, params=params, config=cfg, metadata={})
    raise TypeError("to_onnx: source must be a run/policy directory, a policy.npz path, an egait.policy_io.Policy, "
                    f"or a (PolicyParams, TrainConfig) pair; got {type(source).__name__}")


def parity_error(policy, path: str, num_obs: int = 1000, seed: int = 0) -> float:
    """Max |ONNX − JAX| / max(1, max |JAX|) of the actions and the estimate over `num_obs` random
    observations (around the normalizer's statistics, wide enough to exercise its clip),
    computed on the CPU at full float32 precision."""
    import jax

    from egait import networks as nw

    norm = policy.params.obs_norm
    mean, std = np.asarray(norm.mean), np.asarray(norm.std)
    rng = np.random.default_rng(seed)
    obs = (mean + std * rng.normal(0.0, 3.0, (num_obs, mean.shape[0]))).astype(np.float32)
    cpu = jax.devices("cpu")[0]
    with jax.default_device(cpu), jax.default_matmul_precision("highest"):
        params = jax.device_put(policy.params, cpu)
        ref = np.asarray(jax.jit(lambda o: nw.action_mean(policy.nets, params, o))(obs))
        ref_est = np.asarray(jax.jit(lambda o: nw.estimate(policy.nets, params, o))(obs))
    onnx_policy = load(path)

    def error(out, want):
        # absolute up to 1, relative beyond: float32 sums over 1620 inputs at the clip carry
        # ~1e-6 of the output's size, and an estimate (or an action reading it) can reach 10
        return float(np.max(np.abs(out - want)) / max(1.0, float(np.max(np.abs(want))))) if want.size else 0.0

    err = max(error(onnx_policy(obs), ref), error(onnx_policy.estimate(obs), ref_est))
    return err


def to_onnx(source, path: str, *, check: bool = True, tolerance: float = PARITY_TOL) -> str:
    """Exports the deterministic actor with its observation normalizer to ONNX.

    Args:
      source: a run or policy directory, a policy.npz, an `egait.policy_io.Policy`, or a
        (PolicyParams, TrainConfig) pair.
      path: the .onnx file to write.
      check: run the parity check (onnxruntime vs JAX on 1000 random observations) and
        refuse to leave a file whose max abs error exceeds `tolerance`.
    Returns:
      path.
    Raises:
      RuntimeError: the parity check failed (the file is removed).
    """
    from egait.robots import get_robot

    policy = as_policy(source)
    cfg = policy.config
    robot = get_robot(cfg.env.robot)
    # the normalizer as the actor applies it (the identity, still clipped, when its statistics
    # were never updated: normalize_obs=False)
    norm = policy.params.obs_norm
    mean, std, clip = np.asarray(norm.mean), np.asarray(norm.std), cfg.network.obs_clip
    # the hash of the config as the policy recorded it, so that a policy's hash stays the same
    # when later versions add config fields
    recorded = policy.metadata.get("config", cfg.to_dict())
    terms = cfg.network.estimator.terms
    meta = robot_metadata(robot, policy.obs_spec, cfg.env.control_dt, cfg.env.action_clip, config_hash(recorded),
                          actuator=cfg.env.actuator, estimated_terms=terms,
                          estimated_ranges=[getattr(cfg.env.randomization, t) for t in terms])
    est_layers = _layers_from_flax(policy.params.estimator) if terms else ()
    build_onnx(_layers_from_flax(policy.params.actor), mean, std, meta, path, obs_clip=float(clip),
               estimator_layers=est_layers)
    if check:
        err = parity_error(policy, path)
        if not err <= tolerance:
            os.remove(path)
            raise RuntimeError(f"to_onnx: parity check failed, max |onnx - jax| = {err:.3g} > {tolerance:g}; "
                               f"{path} was not kept")
    return path
