"""What the example scripts share on the command line: argparse value types that say what a
flag allows, starting or resuming a run with its refusals reported as flag errors, and what
is printed after training. Standard library only at import (JAX loads when a run starts).

Every bad value is reported as argparse reports its own: `PROG: error: argument FLAG: what
is allowed, got VALUE`, exit code 2, no traceback.
"""

from __future__ import annotations

import argparse
import errno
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


class OneLineParser(argparse.ArgumentParser):
    """argparse whose refusal is its one line `PROG: error: MESSAGE` (exit code 2), without
    the usage block above it: for the robot-side commands, where the reason is the line an
    operator at the robot reads."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def fail(parser: argparse.ArgumentParser, flag: str, message: str) -> NoReturn:
    """Exits as argparse does for a bad value: `PROG: error: argument FLAG: MESSAGE`, code 2."""
    parser.error(f"argument {flag}: {message}")


def set_flag(parser: argparse.ArgumentParser) -> None:
    """Adds `--set PATH=VALUE` (repeatable): any TrainConfig field (`egait.overrides`)."""
    def parse(text: str):
        from egait import overrides

        try:
            return overrides.parse(text)
        except overrides.OverrideError as e:
            raise argparse.ArgumentTypeError(str(e)) from None

    parse.__name__ = "PATH=VALUE"
    parser.add_argument("--set", dest="set", action="append", type=parse, default=None, metavar="PATH=VALUE",
                        help="set any TrainConfig field, e.g. --set env.terrain=rough_slope --set "
                             "ppo.learning_rate=3e-4 --set env.reward.aux_scales.orientation=0 (repeatable)")


def apply_sets(parser: argparse.ArgumentParser, cfg, sets, taken: dict[str, str] | None = None):
    """`cfg` with the --set overrides applied (`egait.overrides.apply`); a bad one, or one of a
    field that another given flag sets (`taken`: path → that flag), is a --set error."""
    from egait import overrides

    for o in sets or ():
        for path, flag in (taken or {}).items():
            if o.path == path:
                fail(parser, "--set", f"{o.spelled}: {flag} sets {path} too; give it once")
    try:
        return overrides.apply(cfg, sets or ())
    except overrides.OverrideError as e:
        fail(parser, "--set", str(e))


def flag_name(flag: str) -> str:
    """The argparse attribute of a flag: --num-envs → num_envs."""
    return flag[2:].replace("-", "_")


def blame(changes, flags_of_path) -> dict[str, list]:
    """Groups the changed fields [(path, saved, given)] by the flag that changes them
    (`flags_of_path(path)` → the flag, as the user typed it)."""
    out: dict[str, list] = {}
    for change in changes:
        out.setdefault(flags_of_path(change[0]), []).append(change)
    return out


def set_of(path: str, sets) -> str | None:
    """The --set among `sets` (Overrides) that changes the field `path` (or a field inside
    it, or the entry it names), as the user typed it; None if none does."""
    for o in sets or ():
        if path == o.path or path.startswith(o.path + ".") or o.path.startswith(path + "."):
            return f"--set {o.spelled}"
    return None


def _change_text(changes) -> str:
    shown = ", ".join(f"{p} {_short(a)} → {_short(b)}" for p, a, b in changes[:3])
    return shown + (f" and {len(changes) - 3} more" if len(changes) > 3 else "")


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def refuse_with_resume(parser: argparse.ArgumentParser, args: argparse.Namespace, run_dir: str,
                       changes: dict[str, list], other_flags=()) -> None:
    """Fails naming the flags given with --resume that would change the saved experiment
    (`changes`: flag → the fields it changes, [(path, saved, given)]; a flag equal to the
    saved experiment changes none and is accepted) or make no sense with it (`other_flags`,
    given when true)."""
    changes = {f: c for f, c in changes.items() if c}
    if changes:
        what = "; ".join(f"{flag} ({_change_text(c)})" for flag, c in changes.items())
        fail(parser, "--resume", f"{what} would change the saved experiment: a resume continues "
                                 f"{os.path.join(run_dir, 'config.json')} as it is (only --total-steps, "
                                 "--max-minutes, --snapshot-every and --no-progress apply)")
    for flag in other_flags:
        if getattr(args, flag_name(flag)):
            fail(parser, flag, f"not with --resume (the run continues in {run_dir})")


def saved_run(parser: argparse.ArgumentParser, flag: str, run_dir: str):
    """The `egait.run_dirs.RunRecord` of the run in `run_dir`; a directory without a readable
    run is an error of `flag`."""
    from egait import run_dirs

    try:
        return run_dirs.read_run(run_dir)
    except run_dirs.RunError as e:
        fail(parser, flag, str(e))


def start_run(parser: argparse.ArgumentParser, cfg, run_dir: str, *, force: bool, exists_hint: str, **train_args):
    """`egait.trainer.train`, a directory that already holds a run (or other files) reported
    as a --run-dir error; `exists_hint` says what the script can do with that run instead."""
    from egait import run_dirs, trainer
    from egait.env_interface import EnvStateMismatch

    try:
        return trainer.train(cfg, run_dir, overwrite=force, **train_args)
    except EnvStateMismatch as e:  # an env of research code's own, refused before the compile
        parser.exit(1, f"{parser.prog}: error: {e}\n")
    except run_dirs.RunExists as e:
        if os.path.isfile(os.path.join(run_dir, "config.json")):
            fail(parser, "--run-dir", f"{run_dir} already holds a run: {exists_hint}, or choose a new --run-dir")
        fail(parser, "--run-dir", str(e))
    except run_dirs.RunError as e:  # e.g. a read-only directory, found before the compile
        fail(parser, "--run-dir", str(e))
    except OSError as e:
        write_failed(parser, e, run_dir)


def resume_run(parser: argparse.ArgumentParser, flag: str, run_dir: str, total_steps: int | None, **options):
    """`egait.trainer.resume`, its refusals reported as errors of `flag` (or --total-steps).
    Returns None, having said so, when the run is finished already."""
    import jax

    from egait import run_dirs, trainer

    record = saved_run(parser, flag, run_dir)
    cfg = record.config
    if total_steps is not None and total_steps < cfg.total_steps:
        fail(parser, "--total-steps", f"must be ≥ the run's total_steps {cfg.total_steps} (a resume only extends a "
                                      f"run; --max-minutes stops it earlier), got {total_steps}")
    n = len(record.policies)
    print(f"egait: resuming {run_dir} as saved: {n} {'policy' if n == 1 else 'policies'} of {cfg.ppo.num_envs} envs, "
          f"α_en {record.alphas or sorted({v.env.reward.alpha for v in record.variants.values()})}, on "
          f"{jax.default_backend()} ({len(jax.devices())} device(s))", flush=True)
    if total_steps is not None and total_steps > cfg.total_steps:
        print(f"extending the run: total_steps {cfg.total_steps} → {total_steps}", flush=True)
    from egait.env_interface import EnvStateMismatch

    try:
        return trainer.resume(run_dir, total_steps=total_steps, **options)
    except EnvStateMismatch as e:
        parser.exit(1, f"{parser.prog}: error: {e}\n")
    except run_dirs.RunFinished as e:
        print(f"{e}: nothing to do; pass --total-steps above {e.total_steps} to train it further")
        return None
    except run_dirs.RunError as e:
        fail(parser, flag, str(e))
    except OSError as e:
        write_failed(parser, e, run_dir)


def write_failed(parser: argparse.ArgumentParser, error: OSError, run_dir: str) -> NoReturn:
    """Exits 1 with one line for a file that could not be written while training: which, why
    (a full disk or a file-size limit: no room; EPERM, EACCES, EROFS: no permission), and what
    is true of `run_dir`: every file is written whole or not at all, so a run that saved a
    checkpoint resumes from it as it was, and one that failed before its first has nothing
    to resume and starts over."""
    where = error.filename or run_dir
    when = ("once the run directory may be written (permission)"
            if error.errno in (errno.EPERM, errno.EACCES, errno.EROFS) else "once there is room")
    if _resumable(run_dir):
        then = f"every file is as it was before that write (resume {run_dir} {when})"
    else:
        again = "with --force " if os.path.isdir(run_dir) and os.listdir(run_dir) else ""
        then = f"nothing was saved to resume from: run the same command again {again}{when} (it starts over)"
    parser.exit(1, f"{parser.prog}: error: cannot write {where} ({error.strerror or error}): training stopped; "
                   f"{then}\n")


def _resumable(run_dir: str) -> bool:
    """Whether `run_dir` holds what a resume starts from: checkpoint.npz, or the config and
    every policy's train_state.npz (`egait.run_dirs.saved_iteration`)."""
    from egait import run_dirs

    if os.path.isfile(os.path.join(run_dir, run_dirs.CHECKPOINT_NAME)):
        return True
    try:
        dirs = run_dirs.policy_dirs(run_dir, run_dirs.read_run(run_dir))
    except (run_dirs.RunError, OSError, ValueError):
        return False
    return bool(dirs) and all(os.path.isfile(os.path.join(d, run_dirs.PORTABLE_NAME)) for d in dirs)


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


def refuse_existing(parser: argparse.ArgumentParser, force: bool, *outputs: tuple[str, str | None]) -> None:
    """Fails, before anything runs, naming the flag of the first (flag, path) of `outputs`
    whose path exists, unless `force`: a result once written is not lost. A path of None (an
    output not asked for) is skipped."""
    for flag, path in outputs:
        if path and os.path.exists(path) and not force:
            fail(parser, flag, f"{path} exists: pass --force to replace it, or choose another path")


PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))


def inside_package(path: str) -> bool:
    """Whether `path` lies inside the egait package directory (its code, assets and shipped
    policies), where no script writes."""
    return os.path.commonpath([os.path.abspath(path), PACKAGE_DIR]) == PACKAGE_DIR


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
        ret = result.episode_return(0)
        line += ("; no episode ended yet" if ret is None else
                 f"; episode return {ret:.3f} (mean of the last finished episodes)")
        if "curriculum/max_vx" in m:
            line += f", curriculum v_x ≤ {m['curriculum/max_vx']:.1f} m/s"
    return line


def pipeline_note(check: str) -> str:
    """The note printed after a pipeline check (`check`: "cpu-smoke", "go1-rough --smoke",
    ...): it does not walk, and which run does, for the check's own robot."""
    from egait.presets import PIPELINE_CHECKS

    preset = check.removesuffix(" --smoke")
    walking = ("go1-flat on a GPU walks (README, Measured)" if not preset.startswith("anymal")
               else f"{preset} without --smoke, on a GPU, is the run meant to walk")
    what = check if check in PIPELINE_CHECKS else f"--preset {check}"
    return f"note: {what} is a pipeline check: it trains too briefly to walk (its policy stands or falls); {walking}"


def gpu_preset_on_cpu_note(preset: str, result) -> str:
    """One line for a preset made for a GPU that ran on a CPU: the measured rate and what the
    preset's budget would take at it (`result`: an `egait.trainer.TrainResult`)."""
    if result.steps_per_s <= 0:
        return f"note: {preset} is sized for a GPU ({result.total_steps:.3g} env steps); this CPU ran no train step"
    hours = result.total_steps / result.steps_per_s / 3600
    return (f"note: {preset} is sized for a GPU: at this CPU's {result.steps_per_s:,.0f} env steps/s its "
            f"{result.total_steps:.3g} env steps would take {hours:,.0f} h; --smoke is its CPU form")


def next_steps(examples_dir: str, policy_dirs: list[str], resume: list[str], finished: bool,
               total_steps: int, run_dir: str, walks: bool = True) -> str:
    """The lines printed after training: export the (first) policy, play it, reproduce the
    paper's figures from a sweep, and resume (to train longer when finished, else to go on).

    Args:
      examples_dir: the directory of the example scripts (paths are printed relative to the
        current directory, as the user would type them).
      policy_dirs: the run's policy directories.
      resume: the resume command of the calling script, without --total-steps.
      finished: whether the run trained its total_steps.
      total_steps: the run's total env steps per policy.
      walks: whether the policy is meant to walk (False for a pipeline check).
    """
    script = lambda name: typed_path(os.path.join(examples_dir, name))
    first = policy_dirs[0]
    onnx, video = os.path.join(first, "policy.onnx"), os.path.join(first, "play.mp4")
    others = f"   (and likewise for the other {len(policy_dirs) - 1})" if len(policy_dirs) > 1 else ""
    # an export of an earlier iteration is replaced only when asked to
    export = ["python", script("export.py"), first] + (["--force"] if os.path.exists(onnx) else [])
    play = command("python", script("play.py"), "--policy", onnx, "--vx", "1.0", "--video", video)
    lines = ["next steps:",
             f"  export to ONNX:  {command(*export)}{others}",
             f"  {'watch it walk:' if walks else 'watch it:     '}   {play}"]
    if len(policy_dirs) > 1:
        lines.append(f"  the report:      {command('python', script('reproduce.py'), run_dir)}")
    lines.append(f"  every metric:    {command('tensorboard', '--logdir', run_dir)}   (the logs extra installs it)")
    if finished:
        lines.append(f"  train longer:    {command(*resume, '--total-steps', 2 * total_steps)}")
    else:
        lines.append(f"  continue:        {command(*resume)}")
    return "\n".join(lines)
