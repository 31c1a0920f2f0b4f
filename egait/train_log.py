"""The training log of a run: what the host loop writes and shows while it trains.

  * metrics.jsonl (and TensorBoard events): one row per logged train call, appended whole
    or not at all (`MetricsLogger`); read back by `read_metrics`, which skips a torn last
    line with a warning and refuses a damaged line before it with one line;
  * the progress report after every logged call (`Progress`, `print_progress`), and what
    the run does while the train step compiles (`CompileStatus`);
  * the time budget of `--max-minutes` (`TimeBudget`) and the size of each train call,
    measured in time (`call_size`).
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import threading
import time
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np

from egait import checkpoint, run_dirs
from egait.config import TrainConfig
from egait.run_dirs import RunError

METRICS_NAME = "metrics.jsonl"


# ---------------------------------------------------------------------------------------------
# the episode statistics of a row

# the train step's means over the last finished episodes (`egait.ppo.Episodes.means`)
EPISODE_MEANS = ("episode/return", "episode/length", "episode/fall_fraction")


def episode_row(row: dict) -> dict:
    """A metrics row as logged: the episode means (`EPISODE_MEANS`) are those of the last
    finished episodes (at most `egait.ppo.EPISODE_WINDOW`, `episode/window` of them), whether
    or not one ended in the row's own iteration, as rsl_rl logs them; a row from before any
    episode has ended has none of them (no return is logged as 0)."""
    if row.get("episode/window", 1) > 0:
        return row
    return {k: v for k, v in row.items() if k not in EPISODE_MEANS}


# ---------------------------------------------------------------------------------------------
# metrics.jsonl


class MetricsLogger:
    """Appends metrics to `metrics.jsonl` and, when tensorboardX is installed, to TensorBoard
    event files in the same directory.

    Args:
      resume_at: (iteration, env steps) of the state a resumed run continues from: rows
        logged after it (by a run killed between two checkpoints) are dropped from the JSONL
        and purged from TensorBoard, so that the log goes on from that state without repeats.

    Attributes:
      kept: the rows of the log it continues (none for a new run), in order.
    """

    def __init__(self, directory: str, resume_at: tuple[int, float] | None = None):
        os.makedirs(directory, exist_ok=True)
        self.path = os.path.join(directory, METRICS_NAME)
        purge_step = None
        self.kept: list[dict] = []
        if resume_at is not None and os.path.isfile(self.path):
            # read (and a torn last line reported) by `resume` before the compile
            self.kept = [r for r in read_metrics(self.path, warn=False) if r.get("iteration", 0) <= resume_at[0]]
            checkpoint.atomic_write(self.path, "".join(json.dumps(r) + "\n" for r in self.kept).encode())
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
        path = os.path.join(path, METRICS_NAME)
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


class RunTimes(NamedTuple):
    """What a run's training has taken so far, over all its launches."""

    wall_s: float  # launch to last log row, summed over launches, compiles included
    compile_s: float  # the launches' compiles, summed
    launches: int  # 1 for a run trained in one go; one more for each resume


def run_times(rows: Sequence[dict]) -> RunTimes:
    """The training time of a run over all its launches (the pieces of a resumed run), from
    one policy's metrics rows in order.

    Rows carry `wall_s` (seconds since their launch, compile included) and
    `train/compile_s` (that launch's compile); rows written since the totals were logged
    also carry `train/wall_s_total` and `train/compile_s_total`, which are then taken as they
    are. Older rows are summed by launch: a row whose `wall_s` is below its predecessor's
    starts a new launch. Time after a launch's last row (its closing checkpoint) is not
    counted: the sum is low by about one checkpoint write per launch."""
    wall = compile_s = 0.0  # the launches closed so far (or the last logged totals)
    seg_wall = seg_compile = 0.0  # the launch in progress, beyond them
    prev, launches = None, 0
    for r in rows:
        w = r.get("wall_s")
        if w is None:
            continue
        if prev is None or w < prev:  # a new launch
            launches += 1
            wall, compile_s = wall + seg_wall, compile_s + seg_compile
            seg_wall = seg_compile = 0.0
        prev = float(w)
        if "train/wall_s_total" in r:
            wall, compile_s = float(r["train/wall_s_total"]), float(r.get("train/compile_s_total", 0.0))
            seg_wall = seg_compile = 0.0
        else:
            seg_wall, seg_compile = float(w), float(r.get("train/compile_s", 0.0))
    return RunTimes(wall + seg_wall, compile_s + seg_compile, launches)


def training_summary(policy_dir: str) -> dict | None:
    """What training the policy in `policy_dir` took, from its metrics.jsonl and its run's
    config.json (in `policy_dir` for a lone run, or the directory above for one of several
    policies trained in one program); None where it has no log.

    Returns:
      {"wall_s": the program's training wall time over all its launches, compiles included
       (s), "compile_s": of which compiling, "launches": how many pieces it ran in,
       "policies_in_program": how many policies shared that program (and its device; None
       where no run record lists the policy), "device_s_per_policy": wall_s / policies_in_program}.
    """
    log = os.path.join(policy_dir, METRICS_NAME)
    if not os.path.isfile(log):
        return None
    times = run_times(read_metrics(log, warn=False))
    policies = None  # unknown where no run record lists the policy
    for holder in (policy_dir, os.path.dirname(os.path.abspath(policy_dir))):
        try:
            record = run_dirs.read_run(holder)
        except RunError:
            continue
        if os.path.abspath(policy_dir) in {os.path.abspath(d) for d in run_dirs.policy_dirs(holder, record)}:
            policies = len(record.policies)
            break
    return {"wall_s": times.wall_s, "compile_s": times.compile_s, "launches": times.launches,
            "policies_in_program": policies, "device_s_per_policy": times.wall_s / policies if policies else None}


def check_logs(dirs: Sequence[str]) -> None:
    """Reads every policy's metrics.jsonl (in the policy directories `dirs`) before a resume
    compiles: a torn last line is skipped with a warning; a damaged line before it is a
    RunError."""
    for d in dirs:
        path = os.path.join(d, METRICS_NAME)
        if os.path.isfile(path):
            read_metrics(path)


# ---------------------------------------------------------------------------------------------
# the progress report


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
    ret = r.get("episode/return")  # absent until an episode has ended (`EpisodeWindow`)
    if p.bar is None:
        go1_part = f"  f_lin {f_lin:.3f}  v_x max {r['curriculum/max_vx']:.1f}" if go1 else ""
        print(f"iter {p.iteration:6d}  steps {p.env_steps:.3g}  {p.steps_per_s:,.0f} steps/s  eta {eta}  "
              f"return {'–' if ret is None else f'{ret:.3f}'}{go1_part}  lr {r['ppo/learning_rate']:.1e}  "
              f"wall {r['wall_s']:.0f} s", flush=True)
    else:
        postfix = {"steps/s": f"{p.steps_per_s:,.0f}", "eta": eta, "ret": "–" if ret is None else f"{ret:.2f}"}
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
# the time budget and the compile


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
        """Whether the limit has passed at `now` (time.time() seconds); never without a limit."""
        return self.max_minutes is not None and now > self.t_launch + 60.0 * self.max_minutes

    def allows(self, call_s: float, now: float) -> bool:
        """Whether a train call of `call_s` seconds, started at `now`, ends within the limit."""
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


class CompileStatus:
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


def call_size(iteration_s: float | None, left: int, most: int, budget: TimeBudget, now: float) -> int:
    """Iterations in the next host call, started at `now` (time.time() seconds): one while
    their time is unknown (`iteration_s` None: the first call after the compile), then as
    many of `iteration_s` seconds each, up to `most` (`steps_per_call`), as are still to do
    (`left`) and end within the time limit; 0 stops the run."""
    if left <= 0:
        return 0
    if iteration_s is None:
        return 1
    return budget.iterations(iteration_s, now, min(most, left))


def _fmt_duration(s: float) -> str:
    """`s` seconds as M:SS, or H:MM:SS from an hour on."""
    s = int(round(s))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


def progress_bar(total_steps: int, done_steps: int, desc: str):
    """A tqdm bar over a run's env steps per policy (`total_steps`, `done_steps` of them
    already trained: a resume's). The rate shown is the loop's own (its postfix, see
    `print_progress`), not tqdm's, whose clock includes the compile."""
    from tqdm.auto import tqdm

    return tqdm(total=total_steps, initial=done_steps, unit="step", unit_scale=True, dynamic_ncols=True, desc=desc,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} steps [{elapsed}{postfix}]")
