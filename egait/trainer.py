"""The host loop: calls the jitted train function, logs, checkpoints, resumes.

One run trains P ≥ 1 policies at once — the product of variants, α_en values and seeds —
as one vmapped program (the paper's α ablation on one GPU; a comparison of training
variants that differ only in per-policy fields, `egait.config.PER_POLICY_FIELDS`).
Layout of a run directory:

    RUN_DIR/
      config.json            the TrainConfig, the variants, α and seeds, the policy names
      checkpoint.npz         the whole (stacked) TrainState, written atomically
      <policy>/              one per policy ("." when P = 1)
        metrics.jsonl        one JSON line per log: iteration, env steps, wall time, metrics
        events.out.tfevents.*  the same metrics for TensorBoard
        policy.npz           the latest PolicyParams of this policy, its own config and its
                             observation sizes (read by `egait.policy_io.load_policy`)
        train_state.npz      this policy's TrainState without its env states and Adam
                             moments (≈ 5 MB for go1-flat): the portable checkpoint
        snapshots/policy_<iteration>.npz   periodic copies, stamped with the wall time

`train(cfg, RUN_DIR)` starts a new run, in a new or empty directory only (`overwrite=True`
deletes a run that is there). `resume(RUN_DIR)` continues the experiment config.json
records, unchanged but for a larger `total_steps`: from checkpoint.npz with the same
curriculum, optimizer state, env states and keys, the continued run is the run that was
never stopped. Where checkpoint.npz is absent (a run carried to another machine with only
its small files, `egait.run_pack`), it continues from every policy's train_state.npz
instead: parameters, normalizers, learning rate, curriculum, keys and counters carry on;
the envs start fresh episodes and Adam its moment estimates.
Checkpoints with NaN or infinite values are neither written nor resumed from.

The loop knows the environment only through `egait.env_interface.Environment`: `make_env`
builds it from the run's env config (default `go1_env`, the MJX Go1), and `progress_fn`
receives a `Progress` after every logged call (default `print_progress`).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import sys
import threading
import time
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from egait import checkpoint
from egait import networks as nw
from egait import ppo
from egait.config import EnvConfig, TrainConfig, check_same_program
from egait.env_interface import Environment
# policy files live in egait.policy_io; importable from here as before
from egait.policy_io import Policy, load_policy, policy_template, save_policy  # noqa: F401


# ---------------------------------------------------------------------------------------------
# logging


class MetricsLogger:
    """Appends metrics to `metrics.jsonl` and, when tensorboardX is installed, to TensorBoard
    event files in the same directory.

    Args:
      resume_at: (iteration, env steps) of the state a resumed run continues from: rows
        logged after it (by a run killed between two checkpoints) are dropped from the JSONL
        and purged from TensorBoard, so that the log goes on from that state without repeats.
    """

    def __init__(self, directory: str, resume_at: tuple[int, float] | None = None):
        os.makedirs(directory, exist_ok=True)
        self.path = os.path.join(directory, "metrics.jsonl")
        purge_step = None
        if resume_at is not None and os.path.isfile(self.path):
            # read (and a torn last line reported) by `resume` before the compile
            kept = [r for r in read_metrics(self.path, warn=False) if r.get("iteration", 0) <= resume_at[0]]
            checkpoint.atomic_write(self.path, "".join(json.dumps(r) + "\n" for r in kept).encode())
            purge_step = int(resume_at[1]) + 1
        self._file = open(self.path, "ab", buffering=0)  # each row goes to the file whole, or not at all
        try:
            from tensorboardX import SummaryWriter

            self._tb = SummaryWriter(directory, flush_secs=10, purge_step=purge_step)
        except ImportError:  # JSONL stays the record; TensorBoard is optional
            self._tb = None

    def log(self, step: int, metrics: dict) -> None:
        record = {"env_steps": int(step), **{k: _to_py(v) for k, v in metrics.items()}}
        _append_whole(self._file, (json.dumps(record) + "\n").encode())
        if self._tb is not None:
            for k, v in metrics.items():
                if isinstance(v, (int, float, np.floating, np.integer)):
                    self._tb.add_scalar(k, float(v), int(step))

    def close(self) -> None:
        self._file.close()
        if self._tb is not None:
            self._tb.close()


def _append_whole(f, data: bytes) -> None:
    """Appends `data` to the unbuffered file `f`; where the write fails (a full disk, a file-size
    limit) the part written is cut off again, so that no torn row stays behind."""
    start = f.seek(0, os.SEEK_END)
    try:
        view = memoryview(data)
        while view:
            view = view[f.write(view):]
    except OSError:
        f.truncate(start)
        raise


def _to_py(v):
    v = np.asarray(v)
    return v.item() if v.ndim == 0 else v.tolist()


def read_metrics(path: str, warn: bool = True) -> list[dict]:
    """Reads a metrics.jsonl (a file or a policy directory), one dict per row.

    A last line that is not a JSON object (an append cut short by a kill or a full disk) is
    skipped, with a warning on stderr (unless not `warn`); such a line anywhere before the
    last is refused.

    Raises:
      RunError: a line before the last is not a JSON object (one line naming the file and
        the line number).
    """
    if os.path.isdir(path):
        path = os.path.join(path, "metrics.jsonl")
    with open(path, "rb") as f:
        lines = [(n, line) for n, line in enumerate(f.read().split(b"\n"), 1) if line.strip()]
    rows = []
    for i, (n, line) in enumerate(lines):
        row = _metrics_row(line)
        if row is not None:
            rows.append(row)
        elif i == len(lines) - 1:
            if warn:
                print(f"warning: {path}: its last line ({n}) is torn (an interrupted append): skipped",
                      file=sys.stderr, flush=True)
        else:
            raise RunError(f"{path}: line {n} is not a JSON row ({line[:40]!r}…): the log is damaged before its "
                           "last line; remove or repair that line")
    return rows


def _metrics_row(line: bytes) -> dict | None:
    """A metrics.jsonl line as its row, or None where it is not a JSON object."""
    try:
        row = json.loads(line)
    except ValueError:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        return None
    return row if isinstance(row, dict) else None


# ---------------------------------------------------------------------------------------------
# the environment and the progress report


EnvFactory = Callable[[EnvConfig], Environment]


def go1_env(config: EnvConfig) -> Environment:
    """The default environment: `egait.env.Env` (MJX, imported here, not before)."""
    from egait.env import Env

    return Env(config)


@dataclasses.dataclass(frozen=True)
class Progress:
    """What the loop reports after a logged train call (to `train`'s `progress_fn`).

    Attributes:
      iteration, total_iterations: train steps done and to do (per policy).
      env_steps: env steps done per policy.
      steps_per_s: env steps per policy per second of training since the compile.
      metrics: per policy, the row just written to its metrics.jsonl.
      config: the run's TrainConfig.
      bar: the tqdm progress bar, or None (`progress=False`).
      limit_s: seconds left until the run's time limit (`max_minutes`), or None.
    """

    iteration: int
    total_iterations: int
    env_steps: float
    steps_per_s: float
    metrics: list[dict]
    config: TrainConfig
    bar: Any
    limit_s: float | None = None


ProgressFn = Callable[[Progress], None]


def print_progress(p: Progress) -> None:
    """The default report of the first policy: the progress bar's postfix, or one line per
    log without a bar. Shows the return, the learning rate and, where the env logs them,
    the Go1's velocity-tracking term f_lin (unscaled, in [0, 1]) and the curriculum's reach."""
    r = p.metrics[0]
    eta = "?"
    if p.steps_per_s > 0:  # where the time limit ends the run first, the eta says so
        eta_s, limited = _eta(p)
        eta = _fmt_duration(eta_s) + (" (time limit)" if limited else "")
    go1 = "reward/tracking_lin_vel" in r and "curriculum/max_vx" in r
    f_lin = r["reward/tracking_lin_vel"] / p.config.env.control_dt if go1 else None
    if p.bar is None:
        go1_part = f"  f_lin {f_lin:.3f}  v_x max {r['curriculum/max_vx']:.1f}" if go1 else ""
        print(f"iter {p.iteration:6d}  steps {p.env_steps:.3g}  {p.steps_per_s:,.0f} steps/s  eta {eta}  "
              f"return {r['episode/return']:.3f}{go1_part}  lr {r['ppo/learning_rate']:.1e}  wall {r['wall_s']:.0f} s",
              flush=True)
    else:
        postfix = {"steps/s": f"{p.steps_per_s:,.0f}", "eta": eta, "ret": f"{r['episode/return']:.2f}"}
        if go1:
            postfix.update({"f_lin": f"{f_lin:.3f}", "vx_max": f"{r['curriculum/max_vx']:.1f}"})
        p.bar.set_postfix(postfix, refresh=False)


def _eta(p: Progress) -> tuple[float, bool]:
    """(seconds until the run ends, whether its time limit ends it), for steps_per_s > 0:
    its remaining iterations at the measured rate, or the time limit where that comes first."""
    rest = (p.total_iterations - p.iteration) * p.config.steps_per_iteration / p.steps_per_s
    if p.limit_s is None or rest <= p.limit_s:
        return rest, False
    return max(0.0, p.limit_s), True


# ---------------------------------------------------------------------------------------------
# the loop


def policy_names(alphas: Sequence[float], seeds: Sequence[int], variants: Sequence[str] | None = None) -> list[str]:
    """Directory names of a run's policies, in the order of its policy axis (variant-major,
    then α, then seed)."""
    per_variant = ["."] if len(alphas) * len(seeds) == 1 else [f"alpha_{a:g}_seed_{s}" for a in alphas
                                                                  for s in seeds]
    if not variants:
        return per_variant
    return [v if n == "." else f"{v}_{n}" for v in variants for n in per_variant]


@dataclasses.dataclass(frozen=True)
class PolicySpec:
    """One policy of a run: its directory name, its own config, α_en and seed."""

    name: str
    config: TrainConfig
    alpha: float
    seed: int


def with_alpha_seed(cfg: TrainConfig, alpha: float, seed: int) -> TrainConfig:
    """`cfg` with α_en and the seed of one policy written into it."""
    return dataclasses.replace(cfg, seed=seed, env=dataclasses.replace(
        cfg.env, reward=dataclasses.replace(cfg.env.reward, energy=alpha)))


def policy_specs(cfg: TrainConfig, alphas: Sequence[float] | None = None, seeds: Sequence[int] | None = None,
                 variants: dict[str, TrainConfig] | None = None) -> list[PolicySpec]:
    """The policies of a run: variants × α × seeds (see `train`), each with its own config
    (α_en and seed written into it). Raises ValueError for a variant that cannot share the
    base config's program, or for bad names."""
    variant_cfgs = {None: cfg} if not variants else dict(variants)
    for vname, vcfg in variant_cfgs.items():
        if vname is not None:
            if not isinstance(vname, str) or not vname or "/" in vname or vname.startswith("."):
                raise ValueError(f"train: variant names must be non-empty directory names, got {vname!r}")
            if not isinstance(vcfg, TrainConfig):
                raise ValueError(f"train: variant {vname!r} must be a TrainConfig, got {type(vcfg).__name__}")
            check_same_program(cfg, vcfg, f"variant {vname!r}")
    specs = []
    for vname, vcfg in variant_cfgs.items():
        v_alphas = [vcfg.env.reward.energy] if alphas is None else [float(a) for a in alphas]
        v_seeds = [vcfg.seed] if seeds is None else [int(s) for s in seeds]
        names = policy_names(v_alphas, v_seeds, None if vname is None else [vname])
        pairs = [(a, s) for a in v_alphas for s in v_seeds]
        for n, (a, sd) in zip(names, pairs):
            specs.append(PolicySpec(name=n, config=with_alpha_seed(vcfg, a, sd), alpha=a, seed=sd))
    if len({s.name for s in specs}) != len(specs):
        raise ValueError(f"train: policy names repeat: {[s.name for s in specs]} (repeated α or seeds?)")
    return specs


def _stacked_init(env: Environment, nets: nw.Networks, cfg: TrainConfig, specs: Sequence[PolicySpec]) -> ppo.TrainState:
    """One TrainState per policy, stacked on a leading policy axis.

    Initialized one policy at a time (one compiled init, called P times): a vmapped
    orthogonal initializer runs a batched QR that can stall XLA's CPU backend."""
    init = jax.jit(lambda k, ep, knobs: ppo.init_train_state(env, nets, cfg, k, env_params=ep).replace(knobs=knobs))
    states = [init(jax.random.PRNGKey(s.seed), env.default_params(config=s.config.env),
                   ppo.knobs_from_config(s.config)) for s in specs]
    return jax.tree.map(lambda *xs: jnp.stack(xs), *states)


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


def read_portable(stacked_template: ppo.TrainState, dirs: Sequence[str]) -> list[tuple[dict, dict]]:
    """(portable_state, metadata) of every policy's train_state.npz, as numpy arrays.

    Args:
      stacked_template: the run's stacked TrainState, as arrays or `jax.ShapeDtypeStruct`s.
    Raises:
      FileNotFoundError, checkpoint.CheckpointError.
    """
    one = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype), portable_state(stacked_template))
    out = []
    for d in dirs:
        path = os.path.join(d, PORTABLE_NAME)
        if not os.path.isfile(path):
            raise FileNotFoundError(f"resume: {path} is missing (neither checkpoint.npz nor every policy's "
                                    f"{PORTABLE_NAME} is there)")
        out.append(checkpoint.restore(path, one))
    return out


def restore_portable(env: Environment, fresh: ppo.TrainState, dirs: Sequence[str]) -> ppo.TrainState:
    """The stacked TrainState rebuilt from every policy's train_state.npz: what
    `portable_state` keeps, as saved; Adam's moments and the estimator's optimizer as in
    `fresh`; fresh env states (new episodes, reset from the restored env parameters with a
    key split off the restored one).

    Args:
      fresh: the run's stacked TrainState as a new run starts it (`_stacked_init`).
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
    states = [step(jax.tree.map(lambda x: x[i], fresh), jax.tree.map(jnp.asarray, p))
              for i, (p, _) in enumerate(saved)]
    return jax.tree.map(lambda *xs: jnp.stack(xs), *states)


# ---------------------------------------------------------------------------------------------
# run directories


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

    def specs(self) -> list[PolicySpec]:
        return policy_specs(self.config, self.alphas, self.seeds, self.variants)

    def with_total_steps(self, total_steps: int) -> "RunRecord":
        """The same experiment trained to `total_steps` env steps per policy."""
        variants = {k: v.replace(total_steps=total_steps) for k, v in self.variants.items()} if self.variants else None
        return dataclasses.replace(self, config=self.config.replace(total_steps=total_steps), variants=variants)

    def to_json(self) -> str:
        return json.dumps({"config": self.config.to_dict(), "alphas": self.alphas, "seeds": self.seeds,
                           "policies": self.policies,
                           "variants": {k: v.to_dict() for k, v in self.variants.items()} if self.variants else None},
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
                         or None, policies=list(saved["policies"]))
    except (ValueError, KeyError, TypeError) as e:  # JSONDecodeError is a ValueError
        raise RunError(f"{path} is not a readable run record: {e}") from None


def _claim_run_dir(run_dir: str, overwrite: bool) -> None:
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
    _check_writable(run_dir, [])


def _saved_iteration(run_dir: str, record: RunRecord) -> int:
    """The iteration a resume starts from: checkpoint.npz's, else the policies' common
    train_state.npz iteration. Raises RunError when there is nothing consistent to resume."""
    try:
        ckpt = os.path.join(run_dir, CHECKPOINT_NAME)
        if os.path.isfile(ckpt):
            return _header_iteration(ckpt)
        paths = [os.path.join(run_dir, n, PORTABLE_NAME) for n in record.policies]
        missing = [p for p in paths if not os.path.isfile(p)]
        if missing:
            raise RunError(f"{run_dir} has nothing to resume from: {CHECKPOINT_NAME} is missing and so is "
                           f"{missing[0]}" + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""))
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


def _check_writable(run_dir: str, dirs: Sequence[str]) -> None:
    """Raises RunError unless the run directory and every policy directory (or, where one is
    still to be made, the run directory) can be written: checked before the compile."""
    for d in [run_dir, *dirs]:
        if os.path.isdir(d) and not os.access(d, os.W_OK | os.X_OK):
            raise RunError(f"{d} is not writable: a run writes its checkpoints and logs there; make it writable "
                           "or copy the run elsewhere")


def _check_logs(dirs: Sequence[str]) -> None:
    """Reads every policy's metrics.jsonl before the compile (a torn last line is skipped with a
    warning; a damaged line before it is a RunError)."""
    for d in dirs:
        path = os.path.join(d, "metrics.jsonl")
        if os.path.isfile(path):
            read_metrics(path)


def _restore(env: Environment, nets: nw.Networks, record: RunRecord, run_dir: str,
             dirs: Sequence[str]) -> ppo.TrainState:
    """The saved stacked TrainState (see `resume`). Raises RunError for a file that does not
    match the run's config or holds NaN or infinite parameters, optimizer state or env
    parameters."""
    cfg = record.config
    template = jax.eval_shape(lambda: _stacked_init(env, nets, cfg, record.specs()))  # shapes only: no compile
    ckpt = os.path.join(run_dir, CHECKPOINT_NAME)
    source = ckpt if os.path.isfile(ckpt) else f"{run_dir}'s {PORTABLE_NAME} files"
    try:
        if os.path.isfile(ckpt):
            ts = jax.tree.map(jnp.asarray, checkpoint.restore(ckpt, template)[0])
        else:
            ts = restore_portable(env, _stacked_init(env, nets, cfg, record.specs()), dirs)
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


# ---------------------------------------------------------------------------------------------
# the loop


@dataclasses.dataclass
class TrainResult:
    """What a call of `train` or `resume` did.

    `steps_per_s` is env steps per policy per second of training after the compile: the
    figure the progress bar and the `train/steps_per_s` metric show."""

    run_dir: str
    policy_dirs: list[str]
    iterations: int
    env_steps: float
    wall_s: float
    compile_s: float
    steps_per_s: float
    last_metrics: list[dict]
    finished: bool  # trained its total_steps (False: stopped by max_minutes)
    total_steps: int


def train(cfg: TrainConfig, run_dir: str, *, alphas: Sequence[float] | None = None, seeds: Sequence[int] | None = None,
          variants: dict[str, TrainConfig] | None = None, overwrite: bool = False, max_minutes: float | None = None,
          snapshot_every_s: float | None = None, progress: bool = True, devices=None,
          make_env: EnvFactory | None = None, progress_fn: ProgressFn = print_progress) -> TrainResult:
    """Trains `len(variants) * len(alphas) * len(seeds)` policies in one program, in a new run.

    Args:
      cfg: the run's config.
      run_dir: the run directory: new or empty (created), or, with `overwrite`, one holding
        a run, which is deleted first.
      alphas: α_en values (default: each variant's own).
      seeds: seeds (default: each variant's own).
      variants: name → TrainConfig differing from `cfg` only in PER_POLICY_FIELDS (e.g. the
        reset distribution or observation normalization), trained side by side; policy
        directories are then named after the variant (default: just `cfg`).
      overwrite: delete the run in `run_dir` and start over.
      max_minutes: stop (with a checkpoint) before the next train call would end past this
        much wall time from launch, compile included. Calls are sized by measured time: the
        first after the compile is one iteration, later ones as many iterations (up to
        `cfg.steps_per_call`) as fit in the time left. XLA cannot interrupt a compile or an
        iteration, so the limit holds to within the compile or one iteration.
      snapshot_every_s: also keep a policy snapshot every this many seconds (for
        time-to-target measurements).
      progress: show a tqdm progress bar.
      devices: devices to shard the envs over (default: all visible).
      make_env: builds the environment from `cfg.env` (default: `go1_env`).
      progress_fn: called with a `Progress` after every logged train call (default: one
        line, or the progress bar's postfix, by `print_progress`).
    Raises:
      RunExists: `run_dir` holds a run (and not `overwrite`), or files that are not a run.
      ValueError: variants that cannot share one program, or policy names that repeat.
    """
    t_launch = time.time()
    if not variants:  # a plain run records its α and seeds as lists; variants keep their own unless given
        alphas = [cfg.env.reward.energy] if alphas is None else [float(a) for a in alphas]
        seeds = [cfg.seed] if seeds is None else [int(s) for s in seeds]
    specs = policy_specs(cfg, alphas, seeds, variants)
    record = RunRecord(config=cfg, alphas=None if alphas is None else list(alphas),
                       seeds=None if seeds is None else list(seeds), variants=dict(variants) if variants else None,
                       policies=[s.name for s in specs])
    _claim_run_dir(run_dir, overwrite)
    checkpoint.atomic_write(os.path.join(run_dir, CONFIG_NAME), record.to_json().encode())
    return _run(record, run_dir, t_launch, resuming=False, max_minutes=max_minutes,
                snapshot_every_s=snapshot_every_s, progress=progress, devices=devices, make_env=make_env,
                progress_fn=progress_fn)


def resume(run_dir: str, *, total_steps: int | None = None, max_minutes: float | None = None,
           snapshot_every_s: float | None = None, progress: bool = True, devices=None,
           make_env: EnvFactory | None = None, progress_fn: ProgressFn = print_progress) -> TrainResult:
    """Continues the run in `run_dir` exactly as it was saved (config.json).

    From checkpoint.npz, the continued run is the run that was never stopped; where that is
    absent, from every policy's train_state.npz (see the module docstring). Metrics rows
    logged after the checkpoint (by a run killed between checkpoints) are dropped, so the
    log continues from the state the run continues from.

    Args:
      total_steps: train on to this many env steps per policy (≥ the saved total_steps;
        default: the saved one). config.json records it with the first new checkpoint.
      max_minutes, snapshot_every_s, progress, devices, make_env, progress_fn: as for `train`
        (`make_env` must build the env the run was trained with).
    Raises:
      RunError: `run_dir` does not exist or holds no run, `total_steps` is below the saved
        one, there is no checkpoint, it is broken (empty, torn, a bad CRC, a header that does
        not match its state) or not finite anywhere, a metrics.jsonl is damaged before its
        last line, or a directory of the run is not writable: all found before the compile,
        and nothing is written then.
      RunFinished: the run has trained its total_steps already.
      OSError: a file could not be written while training (a full disk, a file-size limit):
        each file is written whole or not at all (the checkpoints atomically, the metrics
        row by row), so the run resumes from its last checkpoint.
    """
    t_launch = time.time()
    record = read_run(run_dir)
    saved_total = record.config.total_steps
    if total_steps is not None:
        if not isinstance(total_steps, (int, np.integer)) or total_steps < saved_total:
            raise RunError(f"total_steps {total_steps!r} is below the run's {saved_total}: a resume can only "
                           "extend a run")
        record = record.with_total_steps(int(total_steps))
    dirs = [os.path.normpath(os.path.join(run_dir, n)) for n in record.policies]
    _check_logs(dirs)
    iteration = _saved_iteration(run_dir, record)
    if iteration >= record.config.num_iterations:
        raise RunFinished(run_dir, iteration, float(iteration * record.config.steps_per_iteration),
                          record.config.total_steps)
    _check_writable(run_dir, dirs)
    return _run(record, run_dir, t_launch, resuming=True, record_changed=record.config.total_steps != saved_total,
                max_minutes=max_minutes, snapshot_every_s=snapshot_every_s, progress=progress, devices=devices,
                make_env=make_env, progress_fn=progress_fn)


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


@dataclasses.dataclass(frozen=True)
class TimeBudget:
    """The wall-time limit of a run, counted from its launch (the compile included).

    `allows(call_s)` says whether one more train call, expected to take `call_s`, ends within
    the limit; `iterations(iteration_s)` how many iterations of `iteration_s` seconds still
    fit: the run stops before a call that would end past it rather than after. XLA cannot
    interrupt a compile or an iteration, so a compile or a first iteration longer than the
    limit still overruns it."""

    t_launch: float  # time.time() at launch
    max_minutes: float | None  # None: no limit

    def passed(self, now: float) -> bool:
        return self.max_minutes is not None and now > self.t_launch + 60.0 * self.max_minutes

    def allows(self, call_s: float, now: float) -> bool:
        return not self.passed(now + call_s)

    def left_s(self, now: float) -> float | None:
        """Seconds until the limit (≤ 0 once passed); None without a limit."""
        return None if self.max_minutes is None else self.t_launch + 60.0 * self.max_minutes - now

    def iterations(self, iteration_s: float, now: float, most: int) -> int:
        """How many iterations of `iteration_s` seconds end within the limit, at most `most`."""
        left = self.left_s(now)
        if left is None:
            return most
        return max(0, min(most, int(left // max(iteration_s, 1e-9))))


class _CompileStatus:
    """Says what the run does before its first train step, when the progress bar would sit
    at 0 % for 25–40 s: 'compiling… 12 s' on the bar, refreshed once a second by a daemon
    thread (or one line before and after without a bar), and that the time limit passed if
    it did (XLA cannot interrupt a compile)."""

    def __init__(self, bar, desc: str, budget: TimeBudget):
        self.bar, self.desc, self.budget = bar, desc, budget
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._tick, daemon=True)

    def _line(self) -> str:
        late = self.budget.passed(time.time())
        return (f"{self.desc} compiling… {time.time() - self.t0:.0f} s"
                + (" (time limit passed: stopping once compiled)" if late else ""))

    def _tick(self):
        # once a second on a terminal; a log file gets a line each refresh, so less often
        interval = 1.0 if getattr(self.bar.fp, "isatty", lambda: False)() else 10.0
        while not self._stop.wait(interval):
            self.bar.set_description_str(self._line())

    def __enter__(self):
        self.t0 = time.time()
        if self.bar is None:
            print(f"{self.desc}: compiling the train step…", flush=True)
        else:
            self.bar.set_description_str(self._line())
            self._thread.start()
        return self

    def __exit__(self, *exc):
        if self.bar is None:
            if exc[0] is None:
                late = " (the time limit passed: stopping)" if self.budget.passed(time.time()) else ""
                print(f"{self.desc}: compiled in {time.time() - self.t0:.0f} s{late}", flush=True)
        else:
            self._stop.set()
            self._thread.join()
            self.bar.set_description_str(self.desc)


def _call_size(iteration_s: float | None, left: int, most: int, budget: TimeBudget) -> int:
    """Iterations in the next host call: one while their time is unknown (the first call
    after the compile), then as many as `most` (`steps_per_call`) that are still to do and
    end within the time limit; 0 stops the run."""
    if left <= 0:
        return 0
    if iteration_s is None:
        return 1
    return budget.iterations(iteration_s, time.time(), min(most, left))


def _fmt_duration(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


def _run(record: RunRecord, run_dir: str, t_launch: float, *, resuming: bool, record_changed: bool = False,
         max_minutes: float | None, snapshot_every_s: float | None, progress: bool, devices,
         make_env: EnvFactory | None, progress_fn: ProgressFn) -> TrainResult:
    """The host loop of `train` and `resume`: restore or init, compile, train, log, checkpoint."""
    cfg = record.config
    make_env = go1_env if make_env is None else make_env
    specs = record.specs()
    names = [s.name for s in specs]
    if names != record.policies:
        raise RunError(f"{os.path.join(run_dir, CONFIG_NAME)} lists policies {record.policies}, its settings "
                       f"give {names}")
    ckpt_path = os.path.join(run_dir, CHECKPOINT_NAME)
    dirs = [os.path.normpath(os.path.join(run_dir, n)) for n in names]
    budget = TimeBudget(t_launch, max_minutes)
    env = make_env(cfg.env)
    nets = nw.make_networks(env.action_size, cfg.network)
    ts = _restore(env, nets, record, run_dir, dirs) if resuming else None

    spi, ipc = cfg.steps_per_iteration, cfg.steps_per_call
    start_iter = int(np.asarray(ts.iteration)[0]) if resuming else 0
    total_iters = cfg.num_iterations
    desc = os.path.basename(os.path.abspath(run_dir))
    bar = None
    if progress:
        from tqdm.auto import tqdm

        # the rate shown is egait's own (postfix), not tqdm's, whose clock includes the compile
        bar = tqdm(total=total_iters * spi, initial=start_iter * spi, unit="step", unit_scale=True,
                   dynamic_ncols=True, desc=desc, bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} "
                                                             "steps [{elapsed}{postfix}]")
    loggers = []
    try:
        t_compile0 = time.time()
        with _CompileStatus(bar, desc, budget):
            if ts is None:
                ts = _stacked_init(env, nets, cfg, specs)
            ts = ppo.shard_train_state(ts, ppo.env_mesh(devices), policy_axis=True)
            # one iteration per jitted call: a host call of the loop dispatches as many as its
            # size (see `_call_size`), so that calls can be sized by measured time
            train_fn = ppo.make_train_fn(env, nets, cfg.replace(steps_per_call=1), num_policies=len(names))
            train_fn.lower(ts).compile()  # fills the jit cache: the first call below only runs
        compile_s = time.time() - t_compile0
        resume_at = (start_iter, float(np.asarray(ts.env_steps)[0])) if resuming else None
        loggers = [MetricsLogger(d, resume_at=resume_at) for d in dirs]
        device = jax.devices()[0].device_kind  # stamped on policies: timings mean nothing without it
        state = {"saved_iteration": start_iter if resuming else None, "record_changed": record_changed}

        def write_policies(host: ppo.TrainState, filename: str, portable: bool = False) -> None:
            """Writes every policy of `host` to POLICY_DIR/filename, stamped (and, with
            `portable`, its train_state.npz)."""
            iteration, env_steps = int(host.iteration[0]), float(host.env_steps[0])
            for i, (d, spec) in enumerate(zip(dirs, specs)):
                stamp = dict(alpha=spec.alpha, seed=spec.seed, iteration=iteration, env_steps=env_steps,
                             wall_s=time.time() - t_launch, device=device)
                save_policy(os.path.join(d, filename), jax.tree.map(lambda x: x[i], host.params), spec.config, **stamp)
                if portable:
                    save_portable(d, jax.tree.map(lambda x: x[i], host), stamp)

        def save_checkpoint(ts) -> None:
            host = finite_on_host(ts, state["saved_iteration"])
            if state["record_changed"]:  # a resume that extends total_steps: recorded once it has trained
                checkpoint.atomic_write(os.path.join(run_dir, CONFIG_NAME), record.to_json().encode())
                state["record_changed"] = False
            checkpoint.save(ckpt_path, host, {"iteration": int(host.iteration[0])})
            write_policies(host, "policy.npz", portable=True)
            state["saved_iteration"] = int(host.iteration[0])

        t_train0 = time.time()
        steps_done, sps, iteration_s = 0, 0.0, None
        last_snapshot = time.time()
        metrics_host: list[dict] = [{} for _ in names]
        iteration, call, logged = start_iter, 0, None

        def log_metrics(ts, metrics) -> None:
            """One metrics row per policy for the state `ts`, and the progress report."""
            nonlocal logged
            m = jax.device_get(metrics)
            env_steps = float(np.asarray(ts.env_steps)[0])
            for i, lg in enumerate(loggers):
                row = {k: float(np.asarray(v)[i]) for k, v in m.items()}
                row.update({"iteration": iteration, "wall_s": time.time() - t_launch, "train/steps_per_s": sps,
                            "train/compile_s": compile_s})
                metrics_host[i] = row
                lg.log(env_steps, row)
            progress_fn(Progress(iteration=iteration, total_iterations=total_iters, env_steps=env_steps,
                                 steps_per_s=sps, metrics=list(metrics_host), config=cfg, bar=bar,
                                 limit_s=budget.left_s(time.time())))
            logged = iteration

        # the compile may have used up the time: then no call at all
        size = 0 if budget.passed(time.time()) else _call_size(None, total_iters - iteration, ipc, budget)
        while size > 0:
            t0 = time.time()
            for _ in range(size):
                ts, metrics = train_fn(ts)
            jax.block_until_ready(ts.iteration)
            iteration_s = (time.time() - t0) / size
            steps_done += size * spi
            sps = steps_done / max(time.time() - t_train0, 1e-9)
            iteration = int(np.asarray(ts.iteration)[0])
            last = iteration >= total_iters
            out_of_time = not last and _call_size(iteration_s, total_iters - iteration, ipc, budget) == 0
            if call % cfg.log_every == 0 or last or out_of_time:
                log_metrics(ts, metrics)
            if bar is not None:
                bar.update(size * spi)
            if snapshot_every_s is not None and time.time() - last_snapshot >= snapshot_every_s:
                last_snapshot = time.time()
                write_policies(finite_on_host(ts.replace(env_state=None), state["saved_iteration"]),
                               os.path.join("snapshots", f"policy_{iteration:06d}.npz"))
            if (call + 1) % cfg.checkpoint_every == 0 or last or out_of_time:
                save_checkpoint(ts)
            # sized after the log and checkpoint writes, which take their own time
            call, size = call + 1, _call_size(iteration_s, total_iters - iteration, ipc, budget)
        if state["saved_iteration"] != iteration:  # stopped by the time limit before a checkpoint
            if call > 0 and logged != iteration:
                log_metrics(ts, metrics)
            save_checkpoint(ts)
    finally:
        if bar is not None:
            bar.close()
        for lg in loggers:
            lg.close()
    iterations = int(np.asarray(ts.iteration)[0])
    return TrainResult(run_dir=run_dir, policy_dirs=dirs, iterations=iterations,
                       env_steps=float(np.asarray(ts.env_steps)[0]), wall_s=time.time() - t_launch,
                       compile_s=compile_s, steps_per_s=sps, last_metrics=metrics_host,
                       finished=iterations >= total_iters, total_steps=cfg.total_steps)
