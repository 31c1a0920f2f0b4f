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
        policy.npz           the latest PolicyParams of this policy and its own config
        train_state.npz      this policy's TrainState without its env states (a few MB):
                             the portable checkpoint
        snapshots/policy_<iteration>.npz   periodic copies, stamped with the wall time

`train(..., resume=True)` continues from checkpoint.npz with the same curriculum, optimizer
state, env states and keys: the continued run is the run that was never stopped. Where
checkpoint.npz is absent (a run carried to another machine with only its small files), it
continues from every policy's train_state.npz instead: parameters, optimizer state,
curriculum, keys and counters carry on, and the envs start fresh episodes.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from egait import checkpoint
from egait import networks as nw
from egait import ppo
from egait.config import TrainConfig, check_same_program
from egait.env import Env


# ---------------------------------------------------------------------------------------------
# logging


class MetricsLogger:
    """Appends metrics to `metrics.jsonl` and, when tensorboardX is installed, to TensorBoard
    event files in the same directory."""

    def __init__(self, directory: str):
        os.makedirs(directory, exist_ok=True)
        self.path = os.path.join(directory, "metrics.jsonl")
        self._file = open(self.path, "a")
        try:
            from tensorboardX import SummaryWriter

            self._tb = SummaryWriter(directory, flush_secs=10)
        except ImportError:  # JSONL stays the record; TensorBoard is optional
            self._tb = None

    def log(self, step: int, metrics: dict) -> None:
        record = {"env_steps": int(step), **{k: _to_py(v) for k, v in metrics.items()}}
        self._file.write(json.dumps(record) + "\n")
        self._file.flush()
        if self._tb is not None:
            for k, v in metrics.items():
                if isinstance(v, (int, float, np.floating, np.integer)):
                    self._tb.add_scalar(k, float(v), int(step))

    def close(self) -> None:
        self._file.close()
        if self._tb is not None:
            self._tb.close()


def _to_py(v):
    v = np.asarray(v)
    return v.item() if v.ndim == 0 else v.tolist()


def read_metrics(path: str) -> list[dict]:
    """Reads a metrics.jsonl (a file or a policy directory)."""
    if os.path.isdir(path):
        path = os.path.join(path, "metrics.jsonl")
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


# ---------------------------------------------------------------------------------------------
# policies


@dataclasses.dataclass(frozen=True)
class Policy:
    """A trained policy: networks, parameters, the config it was trained with, metadata."""

    nets: nw.Networks
    params: nw.PolicyParams
    config: TrainConfig
    metadata: dict

    def act(self, obs):
        """Deterministic action for obs [..., obs_size]."""
        return nw.make_policy(self.nets, self.params, deterministic=True)(obs)


def policy_template(cfg: TrainConfig) -> tuple[nw.Networks, nw.PolicyParams]:
    from egait.obs import ObsSpec
    from egait.robots import get_robot
    from egait.env import critic_obs_size

    robot = get_robot(cfg.env.robot)
    spec = ObsSpec.for_joints(robot.num_joints, cfg.env.history_len)
    nets = nw.make_networks(robot.num_joints, cfg.network)
    params = jax.eval_shape(lambda k: nw.init_params(k, nets, spec.size, critic_obs_size(cfg.env, spec.step_size)),
                            jax.random.PRNGKey(0))
    params = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), params)
    return nets, params


def save_policy(path: str, params: nw.PolicyParams, cfg: TrainConfig, **metadata) -> str:
    """Writes PolicyParams with the TrainConfig it belongs to (policy.npz, a few MB)."""
    return checkpoint.save(path, params, {"config": cfg.to_dict(), **metadata})


def load_policy(path: str) -> Policy:
    """Loads `policy.npz`, or the `policy.npz` inside a policy/run directory."""
    if os.path.isdir(path):
        path = os.path.join(path, "policy.npz")
    meta = checkpoint.read_metadata(path)
    cfg = TrainConfig.from_dict(meta["config"])
    nets, template = policy_template(cfg)
    params, meta = checkpoint.restore(path, template)
    return Policy(nets=nets, params=jax.tree.map(jnp.asarray, params), config=cfg, metadata=meta)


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


def _stacked_init(env: Env, nets: nw.Networks, cfg: TrainConfig, specs: Sequence[PolicySpec]) -> ppo.TrainState:
    """One TrainState per policy, stacked on a leading policy axis.

    Initialized one policy at a time (one compiled init, called P times): a vmapped
    orthogonal initializer runs a batched QR that can stall XLA's CPU backend."""
    init = jax.jit(lambda k, ep, knobs: ppo.init_train_state(env, nets, cfg, k, env_params=ep).replace(knobs=knobs))
    states = [init(jax.random.PRNGKey(s.seed), env.default_params(config=s.config.env),
                   ppo.knobs_from_config(s.config)) for s in specs]
    return jax.tree.map(lambda *xs: jnp.stack(xs), *states)


PORTABLE_NAME = "train_state.npz"


def _portable(ts: ppo.TrainState) -> ppo.TrainState:
    """A TrainState without its env states (the part worth carrying between machines)."""
    return ts.replace(env_state=None)


def save_portable(policy_dir: str, ts_one: ppo.TrainState, metadata: dict) -> str:
    """Writes one policy's TrainState less its env states to POLICY_DIR/train_state.npz."""
    return checkpoint.save(os.path.join(policy_dir, PORTABLE_NAME), _portable(ts_one), metadata)


def restore_portable(env: Env, stacked_template: ppo.TrainState, dirs: Sequence[str]) -> ppo.TrainState:
    """The stacked TrainState rebuilt from every policy's train_state.npz: parameters,
    optimizer state, env parameters (curriculum), knobs, counters and keys as saved; fresh
    env states (new episodes, reset from the restored env parameters with a key split off
    the restored one)."""
    one = jax.tree.map(lambda x: x[0], _portable(stacked_template))
    restored = []
    for d in dirs:
        path = os.path.join(d, PORTABLE_NAME)
        if not os.path.isfile(path):
            raise FileNotFoundError(f"resume: {path} is missing (neither checkpoint.npz nor every policy's "
                                    f"{PORTABLE_NAME} is there)")
        restored.append(jax.tree.map(jnp.asarray, checkpoint.restore(path, one)[0]))
    num_envs = jax.tree.leaves(stacked_template.env_state)[0].shape[1]

    def fresh_envs(ts):
        k_env, k_run = jax.random.split(ts.key)
        es = jax.vmap(env.reset, in_axes=(None, 0))(ts.env_params, jax.random.split(k_env, num_envs))
        return ts.replace(env_state=es, key=k_run)

    states = [jax.jit(fresh_envs)(r) for r in restored]
    return jax.tree.map(lambda *xs: jnp.stack(xs), *states)


@dataclasses.dataclass
class TrainResult:
    run_dir: str
    policy_dirs: list[str]
    iterations: int
    env_steps: float
    wall_s: float
    compile_s: float
    steps_per_s: float
    last_metrics: list[dict]


def train(cfg: TrainConfig, run_dir: str, *, alphas: Sequence[float] | None = None, seeds: Sequence[int] | None = None,
          variants: dict[str, TrainConfig] | None = None, resume: bool = False, max_minutes: float | None = None,
          snapshot_every_s: float | None = None, progress: bool = True, devices=None) -> TrainResult:
    """Trains `len(variants) * len(alphas) * len(seeds)` policies in one program.

    Args:
      cfg: the run's config (ignored on resume: the saved config.json is used, except that
        `total_steps` may be raised to train longer).
      run_dir: the run directory (created).
      alphas: α_en values (default: each variant's own).
      seeds: seeds (default: each variant's own).
      variants: name → TrainConfig differing from `cfg` only in PER_POLICY_FIELDS (e.g. the
        reset distribution or observation normalization), trained side by side; policy
        directories are then named after the variant (default: just `cfg`).
      resume: continue from RUN_DIR/checkpoint.npz, or, where that is absent, from every
        policy's train_state.npz (see the module docstring).
      max_minutes: stop (with a checkpoint) after this much wall time.
      snapshot_every_s: also keep a policy snapshot every this many seconds (for
        time-to-target measurements).
      progress: show a tqdm progress bar.
      devices: devices to shard the envs over (default: all visible).
    """
    t_launch = time.time()
    os.makedirs(run_dir, exist_ok=True)
    cfg_path = os.path.join(run_dir, "config.json")
    ckpt_path = os.path.join(run_dir, "checkpoint.npz")
    if resume:
        if not os.path.isfile(cfg_path):
            raise FileNotFoundError(f"resume: {cfg_path} is missing: {run_dir} is not a run directory")
        with open(cfg_path) as f:
            saved = json.load(f)
        total = cfg.total_steps

        def with_total(c: TrainConfig) -> TrainConfig:
            return dataclasses.replace(c, total_steps=max(total, c.total_steps))

        cfg = with_total(TrainConfig.from_dict(saved["config"]))
        alphas, seeds = saved["alphas"], saved["seeds"]
        variants = {k: with_total(TrainConfig.from_dict(v)) for k, v in (saved.get("variants") or {}).items()} or None
    if not variants:  # a plain run records its α and seeds as lists; variants keep their own unless given
        alphas = [cfg.env.reward.energy] if alphas is None else [float(a) for a in alphas]
        seeds = [cfg.seed] if seeds is None else [int(s) for s in seeds]
    specs = policy_specs(cfg, alphas, seeds, variants)
    names = [s.name for s in specs]
    if resume and names != saved["policies"]:
        raise ValueError(f"resume: {cfg_path} lists policies {saved['policies']}, its settings give {names}")
    with open(cfg_path, "w") as f:
        json.dump({"config": cfg.to_dict(), "alphas": alphas, "seeds": seeds, "policies": names,
                   "variants": {k: v.to_dict() for k, v in variants.items()} if variants else None}, f, indent=2)

    env = Env(cfg.env)
    nets = nw.make_networks(env.action_size, cfg.network)
    ts = _stacked_init(env, nets, cfg, specs)
    dirs = [os.path.normpath(os.path.join(run_dir, n)) for n in names]
    if resume and os.path.isfile(ckpt_path):
        restored, _ = checkpoint.restore(ckpt_path, ts)
        ts = jax.tree.map(jnp.asarray, restored)
    elif resume:
        ts = restore_portable(env, ts, dirs)
    mesh = ppo.env_mesh(devices)
    ts = ppo.shard_train_state(ts, mesh, policy_axis=True)
    train_fn = ppo.make_train_fn(env, nets, cfg, num_policies=len(names))

    loggers = [MetricsLogger(d) for d in dirs]
    iters_per_call = cfg.steps_per_call
    start_iter = int(np.asarray(ts.iteration)[0])
    total_iters = cfg.num_iterations
    calls = max(0, -(-(total_iters - start_iter) // iters_per_call))
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=calls * iters_per_call * cfg.steps_per_iteration, unit="step", unit_scale=True,
                   dynamic_ncols=True, desc=os.path.basename(os.path.abspath(run_dir)))
    compile_s = 0.0
    t_train0 = None
    steps_done = 0
    last_snapshot = time.time()
    metrics_host: list[dict] = [{} for _ in names]

    device = jax.devices()[0].device_kind  # stamped on policies: timings mean nothing without it

    def write_policies(filename: str, portable: bool = False) -> None:
        """Writes every policy of the current state to POLICY_DIR/filename, stamped (and,
        with `portable`, its train_state.npz)."""
        iteration, env_steps = int(np.asarray(ts.iteration)[0]), float(np.asarray(ts.env_steps)[0])
        for i, (d, spec) in enumerate(zip(dirs, specs)):
            stamp = dict(alpha=spec.alpha, seed=spec.seed, iteration=iteration, env_steps=env_steps,
                         wall_s=time.time() - t_launch, device=device)
            save_policy(os.path.join(d, filename), jax.tree.map(lambda x: x[i], ts.params), spec.config, **stamp)
            if portable:
                save_portable(d, jax.tree.map(lambda x: x[i], _portable(ts)), stamp)

    try:
        for call in range(calls):
            t0 = time.time()
            ts, metrics = train_fn(ts)
            if call == 0:
                jax.block_until_ready(ts)
                compile_s = time.time() - t0
                t_train0 = time.time()
            else:
                steps_done += iters_per_call * cfg.steps_per_iteration
            last = call == calls - 1
            out_of_time = max_minutes is not None and time.time() - t_launch > 60 * max_minutes
            if call % cfg.log_every == 0 or last or out_of_time:
                m = jax.device_get(metrics)
                iteration = int(np.asarray(ts.iteration)[0])
                env_steps = float(np.asarray(ts.env_steps)[0])
                elapsed = time.time() - t_train0 if call > 0 else 0.0
                sps = steps_done / elapsed if elapsed > 0 else 0.0
                for i, lg in enumerate(loggers):
                    row = {k: float(np.asarray(v)[i]) for k, v in m.items()}
                    row.update({"iteration": iteration, "wall_s": time.time() - t_launch, "train/steps_per_s": sps,
                                "train/compile_s": compile_s})
                    metrics_host[i] = row
                    lg.log(env_steps, row)
                r = metrics_host[0]
                f_lin = r["reward/tracking_lin_vel"] / cfg.env.control_dt  # the unscaled term, in [0, 1]
                if bar is None:
                    print(f"iter {iteration:6d}  steps {env_steps:.3g}  {sps / 1e3:.0f}k steps/s  "
                          f"return {r['episode/return']:.3f}  f_lin {f_lin:.3f}  v_x max {r['curriculum/max_vx']:.1f}"
                          f"  lr {r['ppo/learning_rate']:.1e}  wall {r['wall_s']:.0f} s", flush=True)
                else:
                    bar.set_postfix({"sps": f"{sps / 1e3:.0f}k", "ret": f"{r['episode/return']:.2f}",
                                     "f_lin": f"{f_lin:.3f}", "vx_max": f"{r['curriculum/max_vx']:.1f}"},
                                    refresh=False)
            if bar is not None:
                bar.update(iters_per_call * cfg.steps_per_iteration)
            if snapshot_every_s is not None and time.time() - last_snapshot >= snapshot_every_s:
                last_snapshot = time.time()
                write_policies(os.path.join("snapshots", f"policy_{int(np.asarray(ts.iteration)[0]):06d}.npz"))
            if (call + 1) % cfg.checkpoint_every == 0 or last or out_of_time:
                checkpoint.save(ckpt_path, ts, {"iteration": int(np.asarray(ts.iteration)[0])})
                write_policies("policy.npz", portable=True)
            if out_of_time:
                break
    finally:
        if bar is not None:
            bar.close()
        for lg in loggers:
            lg.close()
    wall = time.time() - t_launch
    elapsed = time.time() - t_train0 if t_train0 else 0.0
    return TrainResult(run_dir=run_dir, policy_dirs=dirs, iterations=int(np.asarray(ts.iteration)[0]),
                       env_steps=float(np.asarray(ts.env_steps)[0]), wall_s=wall, compile_s=compile_s,
                       steps_per_s=steps_done / elapsed if elapsed > 0 else 0.0, last_metrics=metrics_host)
