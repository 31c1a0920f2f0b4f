"""Warm start: a new run's policy parameters carried over from a trained policy where the shapes allow.

`read_source(PATH)` reads a trained policy: a policy directory (its train_state.npz, else its
policy.npz), a train_state.npz or a policy.npz; the config it was trained with comes from the
policy.npz beside it. `carry(source, cfg, fresh)` gives a new run's PolicyParams, group by group:

  actor, critic, estimator: every parameter whose path and shape match is carried over. The
    input layer (the first Dense kernel) is matched by input: the inputs the source also had
    (the same observation entry, by history step, term and index; the same estimated term)
    carry their rows, and new inputs (an observation that grew, the estimate an actor reads
    beside its history) start at zero, so that the carried network computes what the source
    did until training moves them; a network the source lacks (the estimator) is fresh.
  log_std: carried where the action size matches.
  obs_norm, critic_norm: the statistics of the entries the source had are carried (with its
    sample count); new entries start at mean 0, variance 1 (the identity).

The optimizer states, the learning rate, the curriculum, env states and counters are the new
run's own (fresh): nothing of them is read. `Carry.lines` says, one line per group, what was
carried and what is fresh; `egait.trainer.train(..., init_from=PATH)` prints them and records
them in config.json (`Carry.record`), so that a resume continues the run without carrying
anything again and a reader of the run knows where its parameters came from.
"""

from __future__ import annotations

import dataclasses
import os

import jax
import numpy as np

from egait import checkpoint
from egait import networks as nw
from egait.config import TrainConfig
from egait.env import critic_obs_spec, policy_obs_spec
from egait.obs import ObsSpec
from egait.policy_io import load_policy, policy_template

POLICY_NAME = "policy.npz"
TRAIN_STATE_NAME = "train_state.npz"  # egait.run_dirs.PORTABLE_NAME
NETWORKS = ("actor", "critic", "estimator")
NORMALIZERS = {"obs_norm": "policy", "critic_norm": "critic"}


@dataclasses.dataclass(frozen=True)
class Source:
    """A trained policy to start from: the file read, its config, its parameters (numpy), and
    the iteration and env steps it had trained (None where its file does not say)."""

    path: str
    config: TrainConfig
    params: nw.PolicyParams
    iteration: int | None
    env_steps: float | None


def _portable_params(path: str, template: nw.PolicyParams) -> nw.PolicyParams:
    """The PolicyParams inside a train_state.npz (`egait.run_dirs.portable_state`): a dict whose
    key "params" sorts last, so its leaves are the file's last ones, in flatten order."""
    leaves, treedef = jax.tree.flatten(template)
    with np.load(path) as f:
        names = sorted(k for k in f.files if k.startswith("leaf_"))
        if len(names) < len(leaves):
            raise checkpoint.CheckpointError(f"{path}: {len(names)} arrays, fewer than the policy's {len(leaves)}")
        out = []
        for name, t in zip(names[len(names) - len(leaves):], leaves):
            x = f[name]
            if x.shape != t.shape or x.dtype != t.dtype:
                raise checkpoint.CheckpointError(f"{path}: {name} is {x.dtype}{list(x.shape)}, the policy of its "
                                                 f"config expects {t.dtype}{list(t.shape)}")
            out.append(np.asarray(x))
    return jax.tree.unflatten(treedef, out)


def read_source(path: str) -> Source:
    """The trained policy at `path`: a policy directory (its train_state.npz, else its
    policy.npz), a train_state.npz, or a policy.npz.

    Raises:
      FileNotFoundError: no such file, or a train_state.npz without the policy.npz beside it.
      checkpoint.CheckpointError: a file that is not an egait policy or train state, or
        whose parameters are not finite.
    """
    if os.path.isdir(path):
        state = os.path.join(path, TRAIN_STATE_NAME)
        path = state if os.path.isfile(state) else os.path.join(path, POLICY_NAME)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"init-from: {path} does not exist")
    policy_file = os.path.join(os.path.dirname(path), POLICY_NAME)
    is_policy = "config" in checkpoint.read_metadata(path)
    if not is_policy and not os.path.isfile(policy_file):
        raise FileNotFoundError(f"init-from: {policy_file} is missing (its config says what {path} holds)")
    policy = load_policy(path if is_policy else policy_file)
    meta = checkpoint.read_metadata(path)
    if is_policy:
        params = jax.tree.map(np.asarray, policy.params)
    else:
        _, template = policy_template(policy.config, {"obs_size": policy.params.obs_norm.mean.shape[0],
                                                      "critic_obs_size": policy.params.critic_norm.mean.shape[0],
                                                      "action_size": policy.params.log_std.shape[0]})
        params = _portable_params(path, template)
        bad = checkpoint.non_finite_leaves(params)
        if bad:
            raise checkpoint.CheckpointError(f"{path} holds non-finite parameters ({', '.join(bad[:3])})")
    iteration, env_steps = meta.get("iteration"), meta.get("env_steps")
    return Source(path=path, config=policy.config, params=params,
                  iteration=None if iteration is None else int(iteration),
                  env_steps=None if env_steps is None else float(env_steps))


# ---------------------------------------------------------------------------------------------
# inputs by name


def obs_labels(spec: ObsSpec) -> list[tuple]:
    """A name for every entry of the flattened observation of `spec` (oldest step first):
    (history step counted from the newest, term name, index in the term); a critic layout
    (history 1) has (0, term, index)."""
    step = [(t.name, i) for t in spec.terms for i in range(t.size)]
    return [(spec.history_len - 1 - h, *e) for h in range(spec.history_len) for e in step]


def input_labels(cfg: TrainConfig) -> dict[str, list[tuple]]:
    """The named inputs of each network of a policy trained with `cfg`: the actor reads the
    observation history, then the estimate of each estimated term; the estimator the
    history; the critic the privileged observation. Also the normalizers' entries."""
    policy = obs_labels(policy_obs_spec(cfg.env))
    critic = obs_labels(critic_obs_spec(cfg.env))
    estimate = [("estimate", t) for t in cfg.network.estimator.terms]
    return {"actor": policy + estimate, "estimator": policy, "critic": critic, "policy": policy}


def _index_map(new: list[tuple], old: list[tuple]) -> np.ndarray:
    """[len(new)] int: where each of `new` sits in `old`, −1 where it does not."""
    where = {label: i for i, label in enumerate(old)}
    return np.array([where.get(label, -1) for label in new], np.int64)


def _take_rows(old: np.ndarray, index: np.ndarray, fill: np.ndarray) -> np.ndarray:
    """`fill` with row r replaced by old[index[r]] wherever index[r] ≥ 0."""
    out = np.array(fill, copy=True)
    have = index >= 0
    out[have] = old[index[have]]
    return out


# ---------------------------------------------------------------------------------------------
# the carry


@dataclasses.dataclass(frozen=True)
class Carry:
    """What a warm start carried: the new PolicyParams, one line per group, and the record
    config.json keeps (`record`)."""

    params: nw.PolicyParams
    lines: tuple[str, ...]
    record: dict


def _carry_network(name: str, old: dict, new: dict, index: np.ndarray) -> tuple[dict, str]:
    """One network's parameters (flax dicts, numpy): carried by path and shape, its input layer
    by input (`index`, new input → old input or −1; new inputs at zero)."""
    if not old:
        return new, f"fresh: {name} (the source has none)"
    flat_old = dict(jax.tree_util.tree_flatten_with_path(old)[0])
    paths, treedef = jax.tree_util.tree_flatten_with_path(new)
    out, carried, fresh, note = [], 0, [], ""
    for path, leaf in paths:
        src = flat_old.get(path)
        key = jax.tree_util.keystr(path)
        if key.endswith("['Dense_0']['kernel']") and src is not None and src.shape[1] == leaf.shape[1]:
            out.append(_take_rows(src, index, np.zeros_like(leaf)))
            kept = int(np.sum(index >= 0))
            note = f"; input layer: {kept} of {len(index)} inputs carried" + (
                f", {len(index) - kept} new at zero" if kept < len(index) else "")
            carried += 1
        elif src is not None and src.shape == leaf.shape:
            out.append(np.asarray(src))
            carried += 1
        else:
            out.append(np.asarray(leaf))
            fresh.append(key)
    word = "carried" if not fresh else ("fresh" if not carried else "partly carried")
    line = f"{word}: {name}, {carried} of {len(paths)} arrays{note}"
    if fresh:
        line += f"; fresh: {', '.join(fresh[:3])}{' ...' if len(fresh) > 3 else ''}"
    return jax.tree_util.tree_unflatten(treedef, out), line


def _carry_normalizer(name: str, old: nw.Normalizer, new: nw.Normalizer, index: np.ndarray
                      ) -> tuple[nw.Normalizer, str]:
    """A normalizer's statistics carried for the entries the source had (its count too); new
    entries at mean 0 and variance 1 (m2 = count)."""
    count = np.asarray(old.count)
    mean = _take_rows(np.asarray(old.mean), index, np.zeros(len(index), np.float32))
    m2 = _take_rows(np.asarray(old.m2), index, np.full(len(index), count, np.float32))
    kept = int(np.sum(index >= 0))
    norm = nw.Normalizer(count=count, mean=mean.astype(np.float32), m2=m2.astype(np.float32),
                         updates=np.asarray(old.updates))
    extra = f", {len(index) - kept} new at mean 0, variance 1" if kept < len(index) else ""
    return norm, f"carried: {name}, {kept} of {len(index)} entries ({count:.4g} samples){extra}"


def carry(source: Source, cfg: TrainConfig, fresh: nw.PolicyParams) -> Carry:
    """The PolicyParams of a new run of `cfg` started from `source` (see the module docstring).

    Args:
      fresh: the new run's own fresh PolicyParams (one policy; what is not carried is kept).
    Returns:
      the Carry: params (numpy), lines, record.
    """
    fresh = jax.tree.map(np.asarray, fresh)
    old, new = input_labels(source.config), input_labels(cfg)
    lines, parts = [], {}
    for name in NETWORKS:
        parts[name], line = _carry_network(name, getattr(source.params, name), getattr(fresh, name),
                                           _index_map(new[name], old[name]))
        lines.append(line)
    if source.params.log_std.shape == fresh.log_std.shape:
        parts["log_std"] = np.asarray(source.params.log_std)
        lines.append(f"carried: log_std, std {np.exp(parts['log_std']).mean():.3g} on average")
    else:
        parts["log_std"] = fresh.log_std
        lines.append(f"fresh: log_std (action size {fresh.log_std.shape[0]}, the source's "
                     f"{source.params.log_std.shape[0]})")
    for name, inputs in NORMALIZERS.items():
        parts[name], line = _carry_normalizer(name, getattr(source.params, name), getattr(fresh, name),
                                              _index_map(new[inputs], old[inputs]))
        lines.append(line)
    lines.append("fresh: optimizer states and learning rate, curriculum, env states, counters")
    record = {"source": source.path, "source_iteration": source.iteration, "source_env_steps": source.env_steps,
              "source_alpha": source.config.env.reward.alpha, "groups": list(lines)}
    return Carry(params=nw.PolicyParams(**parts), lines=tuple(lines), record=record)
