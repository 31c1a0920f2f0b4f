"""The host loop: calls the jitted train function, logs, checkpoints, resumes.

One run trains P ≥ 1 policies at once — the product of variants, α_en values and seeds —
as one vmapped program (the paper's α ablation on one GPU; a comparison of training
variants that differ only in per-policy fields: `egait.policy_axis`). What a run directory
holds, and what a resume continues from, is `egait.run_dirs`; what the loop logs and shows,
and its time budget, `egait.train_log`.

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
builds it from the run's env config (default `mjx_env`, the MJX env of the robot it names, of
the env class its extension modules name if one does: `egait.extensions`, so that a CLI resume
rebuilds a run's own env from config.json), and `progress_fn` receives a `train_log.Progress`
after every logged call (default `train_log.print_progress`). The logged episode statistics are
PPO's own (`ppo.Episodes`: the last 100 finished episodes, summed from the rewards it trains on).
"""

from __future__ import annotations

import dataclasses
import os
import time
from operator import itemgetter
from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from egait import checkpoint, ppo, run_dirs, warm_start
from egait import networks as nw
from egait.config import TrainConfig

# the env factories are importable from here as before
from egait.env_interface import EnvFactory, Environment, mjx_env  # noqa: F401
from egait.policy_axis import PolicySpec, policy_specs

# policy files live in egait.policy_io; importable from here as before
from egait.policy_io import Policy, load_policy, policy_template, save_policy  # noqa: F401
from egait.run_dirs import CHECKPOINT_NAME, CONFIG_NAME, RunError, RunFinished, RunRecord
from egait.train_log import (
    CompileStatus,
    MetricsLogger,
    Progress,
    ProgressFn,
    TimeBudget,
    call_size,
    check_logs,
    episode_row,
    print_progress,
    progress_bar,
    run_times,
)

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
    wall_s: float  # this launch's, compile included
    compile_s: float
    steps_per_s: float
    last_metrics: list[dict]
    finished: bool  # trained its total_steps (False: stopped by max_minutes)
    total_steps: int
    wall_s_total: float = 0.0  # over every launch of the run (the pieces of a resumed run), compiles included
    compile_s_total: float = 0.0

    def episode_return(self, i: int = 0) -> float | None:
        """Policy i's logged episode return at the end: the mean of its last finished
        episodes (`train_log.episode_row`); None before any has ended."""
        return self.last_metrics[i].get("episode/return") if self.last_metrics else None


def train(cfg: TrainConfig, run_dir: str, *, alphas: Sequence[float] | None = None, seeds: Sequence[int] | None = None,
          variants: dict[str, TrainConfig] | None = None, overwrite: bool = False, max_minutes: float | None = None,
          snapshot_every_s: float | None = None, progress: bool = True, devices=None,
          make_env: EnvFactory | None = None, progress_fn: ProgressFn = print_progress,
          init_from: str | warm_start.Source | None = None) -> TrainResult:
    """Trains `len(variants) * len(alphas) * len(seeds)` policies in one program, in a new run.

    Args:
      cfg: the run's config.
      run_dir: the run directory: new or empty (created), or, with `overwrite`, one holding
        a run, which is deleted first.
      alphas: α_en values (default: each variant's own).
      seeds: seeds (default: each variant's own).
      variants: name → TrainConfig differing from `cfg` only in `policy_axis.PER_POLICY_FIELDS` (e.g. the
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
      make_env: builds the environment from `cfg.env` (default: `mjx_env`).
      progress_fn: called with a `Progress` after every logged train call (default: one
        line, or the progress bar's postfix, by `print_progress`).
      init_from: start every policy's parameters from this trained policy where the shapes
        allow (`egait.warm_start`: a policy directory, train_state.npz or policy.npz, or a
        read `warm_start.Source`); one line per carried / fresh group is printed and recorded
        in config.json ("init_from").
    Raises:
      RunExists: `run_dir` holds a run (and not `overwrite`), or files that are not a run.
      RunError: `init_from` is not a readable trained policy.
      ValueError: variants that cannot share one program, or policy names that repeat.
    """
    t_launch = time.time()
    source = init_from
    if isinstance(init_from, str):
        try:
            source = warm_start.read_source(init_from)
        except (FileNotFoundError, checkpoint.CheckpointError) as e:
            raise RunError(str(e)) from None
    plan = None if source is None else warm_start.carry(source, cfg, policy_template(cfg)[1])
    if plan is not None:
        print(f"egait: warm start from {source.path}", flush=True)
        for line in plan.lines:
            print(f"  {line}", flush=True)
    if not variants:  # a plain run records its α and seeds as lists; variants keep their own unless given
        alphas = [cfg.env.reward.alpha] if alphas is None else [float(a) for a in alphas]
        seeds = [cfg.seed] if seeds is None else [int(s) for s in seeds]
    specs = policy_specs(cfg, alphas, seeds, variants)
    record = RunRecord(config=cfg, alphas=None if alphas is None else list(alphas),
                       seeds=None if seeds is None else list(seeds), variants=dict(variants) if variants else None,
                       policies=[s.name for s in specs], init_from=None if plan is None else plan.record)
    run_dirs.claim_run_dir(run_dir, overwrite)
    run_dirs.write_record(run_dir, record)
    return _run(record, run_dir, t_launch, resuming=False, max_minutes=max_minutes,
                snapshot_every_s=snapshot_every_s, progress=progress, devices=devices, make_env=make_env,
                progress_fn=progress_fn, source=source)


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
    record, extended = run_dirs.resume_record(run_dir, total_steps)
    dirs = run_dirs.policy_dirs(run_dir, record)
    check_logs(dirs)
    iteration = run_dirs.saved_iteration(run_dir, record)
    if iteration >= record.config.num_iterations:
        raise RunFinished(run_dir, iteration, float(iteration * record.config.steps_per_iteration),
                          record.config.total_steps)
    run_dirs.check_writable(run_dir, dirs)
    return _run(record, run_dir, t_launch, resuming=True, record_changed=extended,
                max_minutes=max_minutes, snapshot_every_s=snapshot_every_s, progress=progress, devices=devices,
                make_env=make_env, progress_fn=progress_fn)


def _compiled(env: Environment, nets: nw.Networks, cfg: TrainConfig, specs: Sequence[PolicySpec],
              ts: ppo.TrainState | None, devices, source: warm_start.Source | None = None
              ) -> tuple[ppo.TrainState, Callable]:
    """(the stacked TrainState, sharded over `devices`; the compiled train function of one
    iteration). `ts` None: a new run's fresh state, one policy per spec, its parameters
    carried over from `source` where given (`warm_start.carry`)."""
    if ts is None:
        ts = ppo.init_stacked_train_state(env, nets, cfg, [s.config for s in specs])
        if source is not None:
            carried = [warm_start.carry(source, s.config, jax.tree.map(itemgetter(i), ts.params)).params
                       for i, s in enumerate(specs)]
            ts = ts.replace(params=jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *carried))
    ts = ppo.shard_train_state(ts, ppo.env_mesh(devices), policy_axis=True)
    # one iteration per jitted call: a host call of the loop dispatches as many as its size
    # (see `call_size`), so that calls can be sized by measured time
    train_fn = ppo.make_train_fn(env, nets, cfg.replace(steps_per_call=1), num_policies=len(specs))
    train_fn.lower(ts).compile()  # fills the jit cache: the first call of the loop only runs
    return ts, train_fn


def _run(record: RunRecord, run_dir: str, t_launch: float, *, resuming: bool, record_changed: bool = False,
         max_minutes: float | None, snapshot_every_s: float | None, progress: bool, devices,
         make_env: EnvFactory | None, progress_fn: ProgressFn, source: warm_start.Source | None = None
         ) -> TrainResult:
    """The host loop of `train` and `resume`: restore or init (from `source` where given),
    compile, train, log, checkpoint."""
    cfg = record.config
    make_env = mjx_env if make_env is None else make_env
    specs = record.specs()
    names = [s.name for s in specs]
    if names != record.policies:
        raise RunError(f"{os.path.join(run_dir, CONFIG_NAME)} lists policies {record.policies}, its settings "
                       f"give {names}")
    ckpt_path = os.path.join(run_dir, CHECKPOINT_NAME)
    dirs = run_dirs.policy_dirs(run_dir, record)
    budget = TimeBudget(t_launch, max_minutes)
    env = make_env(cfg.env)
    nets = nw.make_networks(env.action_size, cfg.network)
    ts = run_dirs.restore_train_state(env, nets, record, run_dir, dirs) if resuming else None

    spi, ipc = cfg.steps_per_iteration, cfg.steps_per_call
    start_iter = int(np.asarray(ts.iteration)[0]) if resuming else 0
    total_iters = cfg.num_iterations
    desc = os.path.basename(os.path.abspath(run_dir))
    bar = progress_bar(total_iters * spi, start_iter * spi, desc) if progress else None
    loggers = []
    try:
        t_compile0 = time.time()
        with CompileStatus(bar, desc, budget):
            ts, train_fn = _compiled(env, nets, cfg, specs, ts, devices, source)
        compile_s = time.time() - t_compile0
        resume_at = (start_iter, float(np.asarray(ts.env_steps)[0])) if resuming else None
        loggers = [MetricsLogger(d, resume_at=resume_at) for d in dirs]
        # the earlier launches' time, from the log as it continues (rows past the checkpoint dropped)
        before_wall, before_compile, before_launches = run_times(loggers[0].kept)
        wall_total = lambda: before_wall + time.time() - t_launch  # noqa: E731
        compile_total = before_compile + compile_s
        device = jax.devices()[0].device_kind  # stamped on policies: timings mean nothing without it
        state = {"saved_iteration": start_iter if resuming else None, "record_changed": record_changed}

        def write_policies(host: ppo.TrainState, filename: str, portable: bool = False) -> None:
            timing = {"wall_s": wall_total(), "compile_s": compile_total, "launches": before_launches + 1,
                      "device": device}
            run_dirs.write_policies(dirs, specs, host, filename, timing=timing, portable=portable,
                                    init_from=record.init_from)

        def save_checkpoint(ts) -> None:
            host = run_dirs.finite_on_host(ts, state["saved_iteration"])
            if state["record_changed"]:  # a resume that extends total_steps: recorded once it has trained
                run_dirs.write_record(run_dir, record)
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
                row = episode_row({k: float(np.asarray(v)[i]) for k, v in m.items()})
                row.update({"iteration": iteration, "wall_s": time.time() - t_launch, "train/steps_per_s": sps,
                            "train/compile_s": compile_s, "train/wall_s_total": wall_total(),
                            "train/compile_s_total": compile_total})
                metrics_host[i] = row
                lg.log(env_steps, row)
            progress_fn(Progress(iteration=iteration, total_iterations=total_iters, env_steps=env_steps,
                                 steps_per_s=sps, metrics=list(metrics_host), config=cfg, bar=bar,
                                 limit_s=budget.left_s(time.time())))
            logged = iteration

        # the compile may have used up the time: then no call at all
        size = 0 if budget.passed(time.time()) else call_size(None, total_iters - iteration, ipc, budget, time.time())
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
            out_of_time = not last and call_size(iteration_s, total_iters - iteration, ipc, budget, time.time()) == 0
            if call % cfg.log_every == 0 or last or out_of_time:
                log_metrics(ts, metrics)
            if bar is not None:
                bar.update(size * spi)
            if snapshot_every_s is not None and time.time() - last_snapshot >= snapshot_every_s:
                last_snapshot = time.time()
                write_policies(run_dirs.finite_on_host(ts.replace(env_state=None), state["saved_iteration"]),
                               os.path.join("snapshots", f"policy_{iteration:06d}.npz"))
            if (call + 1) % cfg.checkpoint_every == 0 or last or out_of_time:
                save_checkpoint(ts)
            # sized after the log and checkpoint writes, which take their own time
            call, size = call + 1, call_size(iteration_s, total_iters - iteration, ipc, budget, time.time())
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
                       finished=iterations >= total_iters, total_steps=cfg.total_steps,
                       wall_s_total=wall_total(), compile_s_total=compile_total)
