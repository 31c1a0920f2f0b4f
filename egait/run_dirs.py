"""Run directories: claiming one, what it records, what a resume continues from.

    RUN_DIR/
      config.json            the TrainConfig, the variants, α and seeds, the policy names
      checkpoint.npz         the whole (stacked) TrainState, written atomically
      <policy>/              one per policy ("." when P = 1)
        metrics.jsonl        one JSON line per log: iteration, env steps, wall time, metrics
                             (`egait.train_log`)
        events.out.tfevents.*  the same metrics for TensorBoard
        policy.npz           the latest PolicyParams of this policy, its own config and its
                             observation sizes (read by `egait.policy_io.load_policy`)
        train_state.npz      this policy's TrainState without its env states and Adam
                             moments (≈ 5 MB for go1-flat): the portable checkpoint
        snapshots/policy_<iteration>.npz   periodic copies, stamped with the wall time

A new run claims a new or empty directory only (`claim_run_dir`; with `overwrite`, one
that holds a run is deleted first). A resume continues the experiment config.json records,
unchanged but for a larger `total_steps` (`resume_record`): from checkpoint.npz, or, where
that is absent (a run carried to another machine with only its small files,
`egait.run_pack`), from every policy's train_state.npz (`portable_state`,
`restore_portable`). Checkpoints with NaN or infinite values are neither written
(`finite_on_host`) nor resumed from (`restore_train_state`). Every refusal is a `RunError`
of one line, found before anything compiles.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from operator import itemgetter
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from egait import checkpoint, ppo
from egait import networks as nw
from egait.config import TrainConfig
from egait.env_interface import Environment
from egait.policy_axis import PolicySpec, policy_specs
from egait.policy_io import save_policy

# ---------------------------------------------------------------------------------------------
# the run directory and its record


CONFIG_NAME = "config.json"
CHECKPOINT_NAME = "checkpoint.npz"


class RunError(ValueError):
    """A run directory that cannot be used as asked: it holds no run, its checkpoint is
    missing or not finite, a resume would shorten it. The message is one line."""


class RunExists(RunError):
    """`train` into a directory that already holds a run (or other files)."""


class RunFinished(Exception):
    """`resume` of a run that has already trained its total_steps: there is nothing to do."""

    def __init__(self, run_dir: str, iteration: int, env_steps: float, total_steps: int):
        super().__init__(f"{run_dir} is finished: {iteration} iterations, {env_steps:.6g} env steps of its "
                         f"total_steps {total_steps}")
        self.run_dir, self.iteration, self.env_steps, self.total_steps = run_dir, iteration, env_steps, total_steps


@dataclasses.dataclass(frozen=True)
class RunRecord:
    """What RUN_DIR/config.json records: the experiment that a resume continues."""

    config: TrainConfig
    alphas: list[float] | None  # None when every policy is a named variant
    seeds: list[int] | None
    variants: dict[str, TrainConfig] | None
    policies: list[str]
    # where a warm-started run's parameters came from and what was carried
    # (`egait.warm_start.Carry.record`); None for a run started fresh
    init_from: dict | None = None

    def specs(self) -> list[PolicySpec]:
        """The run's policies, in the order of its policy axis (`policy_axis.policy_specs`)."""
        return policy_specs(self.config, self.alphas, self.seeds, self.variants)

    def with_total_steps(self, total_steps: int) -> "RunRecord":
        """The same experiment trained to `total_steps` env steps per policy."""
        variants = {k: v.replace(total_steps=total_steps) for k, v in self.variants.items()} if self.variants else None
        return dataclasses.replace(self, config=self.config.replace(total_steps=total_steps), variants=variants)

    def to_json(self) -> str:
        """config.json's text."""
        return json.dumps({"config": self.config.to_dict(), "alphas": self.alphas, "seeds": self.seeds,
                           "policies": self.policies,
                           "variants": {k: v.to_dict() for k, v in self.variants.items()} if self.variants else None,
                           **({"init_from": self.init_from} if self.init_from is not None else {})},
                          indent=2)


def read_run(run_dir: str) -> RunRecord:
    """The RunRecord of RUN_DIR/config.json. Raises RunError for a directory that does not
    exist or holds no readable run."""
    path = os.path.join(run_dir, CONFIG_NAME)
    if not os.path.isdir(run_dir):
        raise RunError(f"{run_dir} does not exist" if not os.path.exists(run_dir) else f"{run_dir} is not a directory")
    if not os.path.isfile(path):
        raise RunError(f"{run_dir} holds no run ({CONFIG_NAME} is missing)")
    try:
        with open(path) as f:
            saved = json.load(f)
        return RunRecord(config=TrainConfig.from_dict(saved["config"]), alphas=saved["alphas"], seeds=saved["seeds"],
                         variants={k: TrainConfig.from_dict(v) for k, v in (saved.get("variants") or {}).items()}
                         or None, policies=list(saved["policies"]), init_from=saved.get("init_from"))
    except (ValueError, KeyError, TypeError) as e:  # JSONDecodeError is a ValueError
        raise RunError(f"{path} is not a readable run record: {e}") from None


def write_record(run_dir: str, record: RunRecord) -> str:
    """Writes `record` to RUN_DIR/config.json, atomically; returns the path."""
    return checkpoint.atomic_write(os.path.join(run_dir, CONFIG_NAME), record.to_json().encode())


def policy_dirs(run_dir: str, record: RunRecord) -> list[str]:
    """The directories of the run's policies, in the order of its policy axis."""
    return [os.path.normpath(os.path.join(run_dir, n)) for n in record.policies]


def resume_record(run_dir: str, total_steps: int | None) -> tuple[RunRecord, bool]:
    """(the experiment a resume of `run_dir` continues, whether it extends the saved one).

    A resume continues config.json as it is; the one thing it may change is `total_steps`
    (env steps per policy), and only upwards: None keeps the saved one.

    Raises:
      RunError: `run_dir` holds no readable run, or `total_steps` is not a whole number ≥ the
        saved one.
    """
    record = read_run(run_dir)
    saved_total = record.config.total_steps
    if total_steps is not None:
        if not isinstance(total_steps, (int, np.integer)) or total_steps < saved_total:
            raise RunError(f"total_steps {total_steps!r} is below the run's {saved_total}: a resume can only "
                           "extend a run")
        record = record.with_total_steps(int(total_steps))
    return record, record.config.total_steps != saved_total


def claim_run_dir(run_dir: str, overwrite: bool) -> None:
    """Makes `run_dir` ready for a new run: creates it, or, with `overwrite`, deletes the run
    it holds. Refuses (RunExists) a directory that holds anything unless `overwrite`, and a
    non-empty one that holds no run even then."""
    if os.path.exists(run_dir) and not os.path.isdir(run_dir):
        raise RunExists(f"{run_dir} is a file, not a run directory")
    if os.path.isdir(run_dir) and os.listdir(run_dir):
        is_run = os.path.isfile(os.path.join(run_dir, CONFIG_NAME))
        if not is_run:
            raise RunExists(f"{run_dir} is not empty and holds no run ({CONFIG_NAME} is missing): "
                                     "egait neither writes into nor deletes it")
        if not overwrite:
            raise RunExists(f"{run_dir} already holds a run: resume it, or train with overwrite=True "
                                     "to delete it and start over")
        shutil.rmtree(run_dir)
    try:
        os.makedirs(run_dir, exist_ok=True)
    except OSError as e:  # a read-only parent: said here, before anything compiles
        raise RunError(f"{run_dir} cannot be made: {e.strerror or e}") from None
    check_writable(run_dir, [])


def saved_iteration(run_dir: str, record: RunRecord) -> int:
    """The iteration (train steps per policy) a resume starts from: checkpoint.npz's, else the policies' common
    train_state.npz iteration. Raises RunError when there is nothing consistent to resume."""
    try:
        ckpt = os.path.join(run_dir, CHECKPOINT_NAME)
        if os.path.isfile(ckpt):
            return _header_iteration(ckpt)
    except checkpoint.CheckpointError as e:
        raise RunError(str(e)) from None
    paths = [os.path.join(run_dir, n, PORTABLE_NAME) for n in record.policies]
    missing = [p for p in paths if not os.path.isfile(p)]
    if missing:
        raise RunError(f"{run_dir} has nothing to resume from: {CHECKPOINT_NAME} is missing and so is "
                       f"{missing[0]}" + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""))
    return portable_iteration(run_dir, paths)


def portable_iteration(run_dir: str, paths: Sequence[str]) -> int:
    """The iteration that every policy's train_state.npz (`paths`, in `run_dir`) records, the
    same in all. Raises RunError for an unreadable file, a header whose iteration is not a
    whole number ≥ 0, or policies at different iterations."""
    try:
        its = {p: _header_iteration(p) for p in paths}
    except checkpoint.CheckpointError as e:
        raise RunError(str(e)) from None
    if len(set(its.values())) > 1:
        raise RunError(f"{run_dir}: the policies' {PORTABLE_NAME} are at different iterations "
                       f"({', '.join(f'{os.path.relpath(p, run_dir)}: {i}' for p, i in its.items())})")
    return next(iter(its.values()))


def _header_iteration(path: str) -> int:
    """The `iteration` a checkpoint's header records. Raises RunError unless it is a whole
    number ≥ 0."""
    value = checkpoint.read_metadata(path).get("iteration")
    if not (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
        raise RunError(f"{path}: its header's iteration must be a whole number ≥ 0, got {value!r}: the file was "
                       "not written by egait or was changed")
    return value


def check_writable(run_dir: str, dirs: Sequence[str]) -> None:
    """Raises RunError unless the run directory and every policy directory (or, where one is
    still to be made, the run directory) can be written: checked before the compile."""
    for d in [run_dir, *dirs]:
        if os.path.isdir(d) and not os.access(d, os.W_OK | os.X_OK):
            raise RunError(f"{d} is not writable: a run writes its checkpoints and logs there; make it writable "
                           "or copy the run elsewhere")


# ---------------------------------------------------------------------------------------------
# the portable state: train_state.npz


PORTABLE_NAME = "train_state.npz"


def _without_envs(ts: ppo.TrainState) -> ppo.TrainState:
    """A TrainState without its env states: what must be finite before anything is written."""
    return ts.replace(env_state=None)


def portable_state(ts: ppo.TrainState) -> dict:
    """What train_state.npz keeps of one policy's TrainState (≈ 5 MB for go1-flat): its
    parameters (networks and normalizers), the KL-adapted learning rate, env parameters
    (the curriculum), PPO knobs, key and counters. Not kept: the env states, which a
    resume replaces with fresh episodes, and Adam's moment estimates (twice the
    parameters' size), which a resume starts afresh: the file then fits, four policies
    together, what one machine can carry to another."""
    return {"params": ts.params, "learning_rate": ppo.learning_rate(ts), "env_params": ts.env_params,
            "knobs": ts.knobs, "key": ts.key, "iteration": ts.iteration, "env_steps": ts.env_steps}


def save_portable(policy_dir: str, ts_one: ppo.TrainState, metadata: dict) -> str:
    """Writes `portable_state` of one policy's TrainState to POLICY_DIR/train_state.npz."""
    return checkpoint.save(os.path.join(policy_dir, PORTABLE_NAME), portable_state(ts_one), metadata)


# EnvParams fields added after runs were first saved (per-policy settings of the friction rule,
# torque clip and curriculum mean): a state saved without them is restored with its config's values
ADDED_ENV_PARAMS = ("friction_rule", "torque_limits", "full_period_steps")


def _env_params(tree):
    return tree.env_params if isinstance(tree, ppo.TrainState) else tree["env_params"]


def _with_env_params(tree, env_params):
    return tree.replace(env_params=env_params) if isinstance(tree, ppo.TrainState) else {**tree,
                                                                                           "env_params": env_params}


def restore_saved(path: str, template, added) -> tuple:
    """`checkpoint.restore(path, template)` of a TrainState or a `portable_state` dict; a file
    saved before ADDED_ENV_PARAMS existed is restored without them, which are then taken from
    `added` (EnvParams of the run's configs, shaped as the template's env parameters).
    Raises checkpoint.CheckpointError where neither structure matches (the first's message)."""
    try:
        return checkpoint.restore(path, template)
    except checkpoint.CheckpointError as first:
        ep = _env_params(template)
        if not all(hasattr(ep, f) for f in ADDED_ENV_PARAMS):
            raise
        try:
            tree, meta = checkpoint.restore(path, _with_env_params(template, ep.replace(
                **{f: None for f in ADDED_ENV_PARAMS})))
        except checkpoint.CheckpointError:
            raise first from None
    # (a template of shapes only gives shapes: its reader needs no env parameters)
    ep = _env_params(tree).replace(**{f: getattr(added, f) if isinstance(getattr(added, f), jax.ShapeDtypeStruct)
                                      else np.asarray(getattr(added, f)) for f in ADDED_ENV_PARAMS})
    return _with_env_params(tree, ep), meta


def _row_of(stacked, i: int):
    """Policy `i` of a stacked pytree (of arrays, or of `jax.ShapeDtypeStruct`s: their shapes)."""
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype) if isinstance(x, jax.ShapeDtypeStruct)
                        else x[i], stacked)


def read_portable(stacked_template: ppo.TrainState, dirs: Sequence[str]) -> list[tuple[dict, dict]]:
    """(portable_state, metadata) of every policy's train_state.npz, as numpy arrays (a file
    saved before ADDED_ENV_PARAMS existed gets the template's, `restore_saved`).

    Args:
      stacked_template: the run's stacked TrainState, as arrays (or `jax.ShapeDtypeStruct`s,
        for files that have every field).
    Raises:
      FileNotFoundError, checkpoint.CheckpointError.
    """
    one = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype), portable_state(stacked_template))
    out = []
    for i, d in enumerate(dirs):
        path = os.path.join(d, PORTABLE_NAME)
        if not os.path.isfile(path):
            raise FileNotFoundError(f"resume: {path} is missing (neither checkpoint.npz nor every policy's "
                                    f"{PORTABLE_NAME} is there)")
        out.append(restore_saved(path, one, _row_of(stacked_template.env_params, i)))
    return out


def restore_portable(env: Environment, fresh: ppo.TrainState, dirs: Sequence[str]) -> ppo.TrainState:
    """The stacked TrainState rebuilt from every policy's train_state.npz: what
    `portable_state` keeps, as saved; Adam's moments and the estimator's optimizer as in
    `fresh`; fresh env states (new episodes, reset from the restored env parameters with a
    key split off the restored one).

    Args:
      fresh: the run's stacked TrainState as a new run starts it (`ppo.init_stacked_train_state`).
    """
    saved = read_portable(fresh, dirs)
    num_envs = jax.tree.leaves(fresh.env_state)[0].shape[1]

    def carried_on(ts, p):
        k_env, k_run = jax.random.split(p["key"])
        es = jax.vmap(env.reset, in_axes=(None, 0))(p["env_params"], jax.random.split(k_env, num_envs))
        return ts.replace(params=p["params"], opt_state=ppo.with_learning_rate(ts.opt_state, p["learning_rate"]),
                          env_params=p["env_params"], knobs=p["knobs"], env_state=es, key=k_run,
                          iteration=p["iteration"], env_steps=p["env_steps"])

    step = jax.jit(carried_on)
    states = [step(jax.tree.map(itemgetter(i), fresh), jax.tree.map(jnp.asarray, p))
              for i, (p, _) in enumerate(saved)]
    return jax.tree.map(lambda *xs: jnp.stack(xs), *states)


# ---------------------------------------------------------------------------------------------
# what a resume continues from, and what is written


def restore_train_state(env: Environment, nets: nw.Networks, record: RunRecord, run_dir: str,
             dirs: Sequence[str]) -> ppo.TrainState:
    """The saved stacked TrainState of the run in `run_dir` (see `egait.trainer.resume`):
    checkpoint.npz's, else rebuilt from the train_state.npz of every policy in `dirs`.
    Raises RunError for a file that does not match the run's config or holds NaN or
    infinite parameters, optimizer state or env parameters."""
    cfg = record.config
    configs = [s.config for s in record.specs()]
    template = jax.eval_shape(lambda: ppo.init_stacked_train_state(env, nets, cfg, configs))  # shapes only: no compile
    ckpt = os.path.join(run_dir, CHECKPOINT_NAME)
    source = ckpt if os.path.isfile(ckpt) else f"{run_dir}'s {PORTABLE_NAME} files"
    try:
        if os.path.isfile(ckpt):
            added = jax.tree.map(lambda *xs: np.stack(xs), *[env.default_params(config=c.env) for c in configs])
            ts = jax.tree.map(jnp.asarray, _restore_checkpoint(ckpt, template, added))
        else:
            ts = restore_portable(env, ppo.init_stacked_train_state(env, nets, cfg, configs), dirs)
    except (checkpoint.CheckpointError, FileNotFoundError) as e:
        raise RunError(str(e)) from None
    # the whole state: a NaN in an env state (not reset by the env) would stop every resume as
    # "training diverged", naming the wrong cause
    bad = checkpoint.non_finite_leaves(ts)
    if bad:
        portable = all(os.path.isfile(os.path.join(d, PORTABLE_NAME)) for d in dirs)
        other = "" if not os.path.isfile(ckpt) else (
            f"; move it aside and resume again: the policies' {PORTABLE_NAME} continue the run without it (fresh "
            "episodes)" if portable else f" (and not every policy has a {PORTABLE_NAME} to resume from instead)")
        raise RunError(f"{source} holds non-finite values in {', '.join(bad[:3])}"
                       f"{f' and {len(bad) - 3} more leaves' if len(bad) > 3 else ''}: refusing to resume from it"
                       + other)
    iterations = set(np.asarray(ts.iteration).reshape(-1).tolist())
    if os.path.isfile(ckpt) and iterations != {_header_iteration(ckpt)}:
        raise RunError(f"{ckpt}: its header records iteration {_header_iteration(ckpt)}, its state "
                       f"{sorted(iterations)}: the file was not written by egait or was changed")
    return ts


def _restore_checkpoint(path: str, template: ppo.TrainState, added=None) -> ppo.TrainState:
    """checkpoint.npz into `template` (`restore_saved`: a file saved before ADDED_ENV_PARAMS
    takes them from `added`, EnvParams of the run's configs; None for an env without them).
    One written before `TrainState.episodes` existed resumes with an
    empty episode record: the episodes running at the resume count their return from there,
    and the logged episode means start again from the episodes that end after it."""
    try:
        return restore_saved(path, template, added)[0]
    except checkpoint.CheckpointError as first:
        try:
            ts = restore_saved(path, template.replace(episodes=None), added)[0]
        except checkpoint.CheckpointError:
            raise first from None
    return ts.replace(episodes=jax.tree.map(lambda t: np.zeros(t.shape, t.dtype), template.episodes))


def finite_on_host(ts: ppo.TrainState, saved_iteration: int | None) -> ppo.TrainState:
    """`ts` on the host, to be written. Raises FloatingPointError, before anything is written,
    if its parameters, optimizer state or env parameters hold a NaN or an infinity (the
    training diverged): the last checkpoint, of `saved_iteration`, stays as it was."""
    host = jax.device_get(ts)
    bad = checkpoint.non_finite_leaves(_without_envs(host))
    if bad:
        raise FloatingPointError(
            f"training diverged at iteration {int(np.asarray(host.iteration).reshape(-1)[0])}: "
            f"{', '.join(bad[:3])} not finite; nothing was written (the last checkpoint, iteration "
            f"{saved_iteration}, is kept)")
    return host


def write_policies(dirs: Sequence[str], specs: Sequence[PolicySpec], host: ppo.TrainState, filename: str, *,
                   timing: dict, portable: bool = False, init_from: dict | None = None) -> None:
    """Writes every policy of the stacked TrainState `host` (on the host, [P, ...] leaves) to
    POLICY_DIR/filename (`dirs[i]` for policy i), stamped with its α, seed, iteration, env
    steps, the number of policies of the program (`policies_in_program`, which share its
    wall time and device), `timing` ({"wall_s": the run's training wall time so far over all
    its launches, compiles included (s), "compile_s": of which compiling, "launches": how many
    pieces so far, "device": the device kind}) and, for a warm-started run, `init_from`
    (`RunRecord.init_from`: the env steps are the run's own, the source's are there); with
    `portable`, also its train_state.npz."""
    iteration, env_steps = int(host.iteration[0]), float(host.env_steps[0])
    for i, (d, spec) in enumerate(zip(dirs, specs)):
        stamp = dict(alpha=spec.alpha, seed=spec.seed, iteration=iteration, env_steps=env_steps,
                     policies_in_program=len(dirs), **timing, **({} if init_from is None else {"init_from": init_from}))
        save_policy(os.path.join(d, filename), jax.tree.map(itemgetter(i), host.params), spec.config, **stamp)
        if portable:
            save_portable(d, jax.tree.map(itemgetter(i), host), stamp)
