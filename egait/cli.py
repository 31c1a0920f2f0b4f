"""What the example scripts share on the command line: argparse value types that say what a
flag allows, starting or resuming a run with its refusals reported as flag errors, and what
is printed after training. Standard library only at import (JAX loads when a run starts).

Every bad value is reported as argparse reports its own: `PROG: error: argument FLAG: what
is allowed, got VALUE`, exit code 2, no traceback.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
from typing import NoReturn


def _plain(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def number(lo: float | None = None, hi: float | None = None, *, above: bool = False, whole: bool = False):
    """An argparse `type`: a finite number in [lo, hi] ((lo, hi] with `above`); with `whole`,
    a whole number (written 3, 3.0 or 2e8), returned as an int."""
    kind = "whole number" if whole else "finite number"
    bounds = [f"{'>' if above else '≥'} {_plain(lo)}" if lo is not None else "",
              f"≤ {_plain(hi)}" if hi is not None else ""]
    allowed = f"a {kind} {' and '.join(b for b in bounds if b)}".rstrip()

    def parse(text: str):
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        ok = (math.isfinite(value) and (lo is None or (value > lo if above else value >= lo))
              and (hi is None or value <= hi) and (not whole or value == int(value)))
        if not ok:
            raise argparse.ArgumentTypeError(f"must be {allowed}, got {text!r}")
        return int(value) if whole else value

    parse.__name__ = kind  # what argparse would name it
    return parse


def fail(parser: argparse.ArgumentParser, flag: str, message: str) -> NoReturn:
    """Exits as argparse does for a bad value: `PROG: error: argument FLAG: MESSAGE`, code 2."""
    parser.error(f"argument {flag}: {message}")


def refuse_with_resume(parser: argparse.ArgumentParser, args: argparse.Namespace, experiment_flags, run_dir: str,
                       other_flags=()) -> None:
    """Fails naming the flags given with --resume that would change the saved experiment
    (`experiment_flags`, given when not None) or make no sense with it (`other_flags`,
    given when true)."""
    given = [f for f in experiment_flags if getattr(args, f[2:].replace("-", "_")) is not None]
    if given:
        fail(parser, "--resume", f"{', '.join(given)} would change the saved experiment: a resume continues "
                                 f"{os.path.join(run_dir, 'config.json')} as it is (only --total-steps, "
                                 "--max-minutes, --snapshot-every and --no-progress apply)")
    for flag in other_flags:
        if getattr(args, flag[2:].replace("-", "_")):
            fail(parser, flag, f"not with --resume (the run continues in {run_dir})")


def start_run(parser: argparse.ArgumentParser, cfg, run_dir: str, *, force: bool, exists_hint: str, **train_args):
    """`egait.trainer.train`, a directory that already holds a run (or other files) reported
    as a --run-dir error; `exists_hint` says what the script can do with that run instead."""
    from egait import trainer

    try:
        return trainer.train(cfg, run_dir, overwrite=force, **train_args)
    except trainer.RunExists as e:
        if os.path.isfile(os.path.join(run_dir, "config.json")):
            fail(parser, "--run-dir", f"{run_dir} already holds a run: {exists_hint}, or choose a new --run-dir")
        fail(parser, "--run-dir", str(e))
    except trainer.RunError as e:  # e.g. a read-only directory, found before the compile
        fail(parser, "--run-dir", str(e))
    except OSError as e:
        write_failed(parser, e, run_dir)


def resume_run(parser: argparse.ArgumentParser, flag: str, run_dir: str, total_steps: int | None, **options):
    """`egait.trainer.resume`, its refusals reported as errors of `flag` (or --total-steps).
    Returns None, having said so, when the run is finished already."""
    import jax

    from egait import trainer

    try:
        record = trainer.read_run(run_dir)
    except trainer.RunError as e:
        fail(parser, flag, str(e))
    cfg = record.config
    if total_steps is not None and total_steps < cfg.total_steps:
        fail(parser, "--total-steps", f"must be ≥ the run's total_steps {cfg.total_steps} (a resume only extends a "
                                      f"run; --max-minutes stops it earlier), got {total_steps}")
    n = len(record.policies)
    print(f"egait: resuming {run_dir} as saved: {n} {'policy' if n == 1 else 'policies'} of {cfg.ppo.num_envs} envs, "
          f"α_en {record.alphas or sorted({v.env.reward.energy for v in record.variants.values()})}, on "
          f"{jax.default_backend()} ({len(jax.devices())} device(s))", flush=True)
    if total_steps is not None and total_steps > cfg.total_steps:
        print(f"extending the run: total_steps {cfg.total_steps} → {total_steps}", flush=True)
    try:
        return trainer.resume(run_dir, total_steps=total_steps, **options)
    except trainer.RunFinished as e:
        print(f"{e}: nothing to do; pass --total-steps above {e.total_steps} to train it further")
        return None
    except trainer.RunError as e:
        fail(parser, flag, str(e))
    except OSError as e:
        write_failed(parser, e, run_dir)


def write_failed(parser: argparse.ArgumentParser, error: OSError, run_dir: str) -> NoReturn:
    """Exits 1 with one line for a file that could not be written while training (a full disk,
    a file-size limit): every file is written whole or not at all, so what was saved before
    stays as it was and a resume goes on from it."""
    where = error.filename or run_dir
    parser.exit(1, f"{parser.prog}: error: cannot write {where} ({error.strerror or error}): training stopped; every "
                   f"file is as it was before that write (resume {run_dir} once there is room)\n")


def check_num_envs(parser: argparse.ArgumentParser, num_envs: int) -> None:
    """Fails unless the envs split evenly over the visible devices (the env batch is sharded)."""
    import jax

    n = len(jax.devices())
    if num_envs % n:
        fail(parser, "--num-envs", f"must be divisible by the {n} visible devices, got {num_envs}")


def output_path(parser: argparse.ArgumentParser, flag: str, path: str) -> str:
    """Creates the directory an output file goes into; fails naming `flag` where it cannot
    be (a file stands in the way) or `path` is a directory."""
    if os.path.isdir(path):
        fail(parser, flag, f"{path} is a directory; give a file name")
    try:
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    except OSError as e:
        fail(parser, flag, f"cannot create the directory of {path}: {e.strerror or e}")
    return path


def typed_path(path: str) -> str:
    """`path` as a user would type it here: relative to the current directory when inside
    it, else absolute."""
    rel = os.path.relpath(path)
    return os.path.abspath(path) if rel.startswith("..") else rel


def command(*words) -> str:
    """A shell command line of `words` (paths quoted where they need it)."""
    return " ".join(shlex.quote(str(w)) for w in words)


def train_summary(result) -> str:
    """The closing line of a run (an `egait.trainer.TrainResult`): how far it got, how fast
    (the steps/s of the progress bar and of the `train/steps_per_s` metric), and how its first
    policy does."""
    state = "finished" if result.finished else "stopped by --max-minutes; --resume goes on"
    speed = f"then {result.steps_per_s:,.0f} env steps/s per policy" if result.steps_per_s > 0 else "no train step ran"
    line = (f"done: {result.iterations} iterations, {result.env_steps:.3g} env steps per policy in "
            f"{result.wall_s:.0f} s ({state}; compile {result.compile_s:.0f} s, {speed})")
    m = result.last_metrics[0]
    if m:
        line += f"; episode return {m['episode/return']:.3f}, curriculum v_x ≤ {m['curriculum/max_vx']:.1f} m/s"
    return line


def next_steps(examples_dir: str, policy_dirs: list[str], resume: list[str], finished: bool,
               total_steps: int, run_dir: str) -> str:
    """The lines printed after training: export the (first) policy, play it, reproduce the
    paper's figures from a sweep, and resume (to train longer when finished, else to go on).

    Args:
      examples_dir: the directory of the example scripts (paths are printed relative to the
        current directory, as the user would type them).
      policy_dirs: the run's policy directories.
      resume: the resume command of the calling script, without --total-steps.
      finished: whether the run trained its total_steps.
      total_steps: the run's total env steps per policy.
    """
    script = lambda name: typed_path(os.path.join(examples_dir, name))
    first = policy_dirs[0]
    onnx, video = os.path.join(first, "policy.onnx"), os.path.join(first, "play.mp4")
    others = f"   (and likewise for the other {len(policy_dirs) - 1})" if len(policy_dirs) > 1 else ""
    play = command("python", script("play.py"), "--policy", onnx, "--vx", "1.0", "--video", video)
    lines = ["next steps:",
             f"  export to ONNX:  {command('python', script('export.py'), first)}{others}",
             f"  watch it walk:   {play}"]
    if len(policy_dirs) > 1:
        lines.append(f"  the report:      {command('python', script('reproduce.py'), run_dir)}")
    if finished:
        lines.append(f"  train longer:    {command(*resume, '--total-steps', 2 * total_steps)}")
    else:
        lines.append(f"  continue:        {command(*resume)}")
    return "\n".join(lines)
