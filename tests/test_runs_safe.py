"""A user's runs are never lost or silently changed: a new run refuses a directory that holds
one, a resume continues the saved experiment or refuses before writing anything, a
finished run says so, non-finite states are neither resumed from nor written, and the
temporary files of killed writes are cleaned up. Nothing here compiles a train step: the
refusals all come before it."""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import jax
import numpy as np
import pytest

from egait import checkpoint, ppo, presets, run_dirs, train_log, trainer
from egait import networks as nw
from egait.env import Env

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CFG = presets.cpu_smoke().replace(ppo=presets.cpu_smoke().ppo.replace(num_envs=8, minibatches=2),
                                  total_steps=8 * 24 * 4)  # 4 iterations
RECORD = run_dirs.RunRecord(config=CFG, alphas=[1.0], seeds=[0], variants=None, policies=["."])


@pytest.fixture(scope="module")
def template():
    """The shapes of CFG's stacked TrainState (traced, not compiled)."""
    env = Env(CFG.env)
    nets = nw.make_networks(env.action_size, CFG.network)
    return jax.eval_shape(lambda: ppo.init_stacked_train_state(env, nets, CFG, [s.config for s in RECORD.specs()]))


def _filled(template, value):
    return jax.tree.map(lambda s: np.full(s.shape, value, s.dtype) if np.issubdtype(s.dtype, np.inexact)
                        else np.zeros(s.shape, s.dtype), template)


def _saved_run(path, template, iteration, value=0.0):
    """A run directory as the trainer leaves it: config.json and checkpoint.npz at `iteration`."""
    os.makedirs(path)
    (path / "config.json").write_text(RECORD.to_json())
    state = _filled(template, value)
    state = state.replace(iteration=np.full_like(state.iteration, iteration))
    checkpoint.save(str(path / "checkpoint.npz"), state, {"iteration": iteration})
    return path


def _snapshot(directory):
    """{relative path: (bytes, mtime_ns)} of every file under `directory`."""
    out = {}
    for root, _, files in os.walk(directory):
        for f in files:
            p = os.path.join(root, f)
            out[os.path.relpath(p, directory)] = (open(p, "rb").read(), os.stat(p).st_mtime_ns)
    return out


def test_a_new_run_refuses_a_directory_holding_a_run(tmp_path, template):
    run = _saved_run(tmp_path / "run", template, 2)
    (run / "policy.onnx").write_bytes(b"exported earlier")
    (run / "metrics.jsonl").write_text('{"iteration": 1}\n{"iteration": 2}\n')
    before = _snapshot(run)
    with pytest.raises(run_dirs.RunExists, match="already holds a run"):
        trainer.train(CFG, str(run), progress=False)
    assert _snapshot(run) == before
    # a directory of other files is refused even with overwrite: egait deletes only runs
    other = tmp_path / "notes"
    other.mkdir()
    (other / "todo.txt").write_text("mine")
    with pytest.raises(run_dirs.RunExists, match="holds no run"):
        trainer.train(CFG, str(other), overwrite=True, progress=False)
    assert (other / "todo.txt").read_text() == "mine"


def test_overwrite_starts_over_without_stale_files(tmp_path, template):
    run = _saved_run(tmp_path / "run", template, 2)
    (run / "policy.onnx").write_bytes(b"stale export")
    run_dirs.claim_run_dir(str(run), overwrite=True)
    assert os.listdir(run) == []
    run_dirs.claim_run_dir(str(tmp_path / "new" / "run"), overwrite=False)  # new directories are made
    assert os.path.isdir(tmp_path / "new" / "run")


def test_resume_of_a_missing_directory_creates_nothing(tmp_path):
    with pytest.raises(run_dirs.RunError, match="does not exist"):
        trainer.resume(str(tmp_path / "nope"), progress=False)
    assert not os.path.exists(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(run_dirs.RunError, match="holds no run"):
        trainer.resume(str(tmp_path / "empty"), progress=False)


def test_a_finished_run_says_so_and_a_larger_total_extends_it(tmp_path, template):
    run = _saved_run(tmp_path / "run", template, 4)
    finished = "is finished: 4 iterations, 768 env steps of its total_steps 768"
    with pytest.raises(run_dirs.RunFinished, match=finished) as e:
        trainer.resume(str(run), progress=False)
    assert (e.value.iteration, e.value.total_steps) == (4, 768)
    with pytest.raises(run_dirs.RunError, match="below the run's 768"):
        trainer.resume(str(run), total_steps=700, progress=False)
    # a larger total passes the finished check and goes on to restore; a failed restore (here
    # a checkpoint of another structure) leaves config.json as it was
    checkpoint.save(str(run / "checkpoint.npz"), {"a": np.zeros(3)}, {"iteration": 4})
    before = _snapshot(run)
    with pytest.raises(run_dirs.RunError, match="leaves"):
        trainer.resume(str(run), total_steps=2 * 768, progress=False)
    assert _snapshot(run) == before


def test_a_non_finite_checkpoint_is_refused_and_nothing_is_written(tmp_path, template):
    run = _saved_run(tmp_path / "run", template, 2, value=np.nan)
    before = _snapshot(run)
    with pytest.raises(run_dirs.RunError, match=r"checkpoint.npz holds non-finite values in \.params"):
        trainer.resume(str(run), total_steps=2 * 768, progress=False)
    assert _snapshot(run) == before


def test_a_diverged_state_is_not_written():
    ts = ppo.TrainState(params={"w": np.array([[1.0, np.inf]])}, opt_state=(), env_params={"c": np.ones((1, 2))},
                        env_state=None, key=np.zeros((1, 2), np.uint32), iteration=np.array([7]),
                        env_steps=np.array([7.0]), knobs=())
    with pytest.raises(FloatingPointError,
                       match=r"diverged at iteration 7: \.params\['w'\] not finite; .*iteration 5, is kept"):
        run_dirs.finite_on_host(ts, saved_iteration=5)
    ok = ts.replace(params={"w": np.ones((1, 2))}, env_state={"nan_is_reset_by_the_env": np.full((1, 3), np.nan)})
    assert run_dirs.finite_on_host(ok, 5).iteration[0] == 7


def test_resumed_log_drops_rows_past_the_checkpoint(tmp_path):
    # a run killed at iteration 5 after checkpointing at 3 resumes from 3: rows 4 and 5 go
    d = tmp_path / "policy"
    d.mkdir()
    (d / "metrics.jsonl").write_text("".join(json.dumps({"env_steps": 10 * i, "iteration": i}) + "\n"
                                             for i in range(1, 6)))
    lg = train_log.MetricsLogger(str(d), resume_at=(3, 30.0))
    lg.log(40, {"iteration": 4})
    lg.close()
    assert [r["iteration"] for r in train_log.read_metrics(str(d))] == [1, 2, 3, 4]


def test_time_limit_counts_from_launch_and_stops_before_a_call_that_would_overrun():
    launch = 1000.0
    budget = train_log.TimeBudget(launch, max_minutes=1.0)
    assert not budget.passed(launch + 59.0) and budget.passed(launch + 61.0)
    # 50 s after launch (the compile included), a 5 s call fits, a 15 s one would overrun
    assert budget.allows(5.0, launch + 50.0) and not budget.allows(15.0, launch + 50.0)
    assert train_log.TimeBudget(launch, None).allows(1e9, launch + 1e9)


def test_compile_status_shows_elapsed_time_and_a_passed_limit():
    class Bar:
        desc = ""
        fp = type("Terminal", (), {"isatty": lambda self: True})()

        def set_description_str(self, s):
            self.desc = s

    bar, seen = Bar(), []
    bar.set_description_str = lambda s: (seen.append(s), setattr(bar, "desc", s))
    with train_log.CompileStatus(bar, "run", train_log.TimeBudget(time.time() - 120.0, max_minutes=1.0)):
        time.sleep(1.3)
    assert seen[0].startswith("run compiling… 0 s") and "run compiling… 1 s" in seen[-2]
    assert "time limit passed" in seen[-2] and bar.desc == "run"


def test_default_progress_report(capsys):
    # cpu_smoke: 8 envs × 24 steps per iteration; 100 iterations to go at 960 steps/s is 20 s
    row = {"episode/return": 1.5, "reward/tracking_lin_vel": 0.01, "curriculum/max_vx": 1.0,
           "ppo/learning_rate": 1e-3, "wall_s": 12.4}
    go1 = train_log.Progress(iteration=3, total_iterations=103, env_steps=576.0, steps_per_s=960.0, metrics=[row],
                           config=CFG, bar=None)
    train_log.print_progress(go1)
    generic = {k: row[k] for k in ("episode/return", "ppo/learning_rate", "wall_s")}  # an env without them
    train_log.print_progress(dataclasses.replace(go1, metrics=[generic]))
    assert capsys.readouterr().out.splitlines() == [
        "iter      3  steps 576  960 steps/s  eta 0:20  return 1.500  f_lin 0.500  v_x max 1.0  lr 1.0e-03  wall 12 s",
        "iter      3  steps 576  960 steps/s  eta 0:20  return 1.500  lr 1.0e-03  wall 12 s"]
    shown = []
    bar = type("Bar", (), {"set_postfix": lambda self, d, refresh: shown.append(d)})()
    train_log.print_progress(dataclasses.replace(go1, bar=bar))
    assert shown == [{"steps/s": "960", "eta": "0:20", "ret": "1.50", "f_lin": "0.500", "vx_max": "1.0"}]


def test_load_policy_refuses_non_finite_and_foreign_files(tmp_path):
    nets, params = trainer.policy_template(CFG)
    params = _filled(params, np.nan)
    trainer.save_policy(str(tmp_path / "policy.npz"), params, CFG)
    with pytest.raises(checkpoint.CheckpointError, match="holds non-finite parameters"):
        trainer.load_policy(str(tmp_path))
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    with pytest.raises(checkpoint.CheckpointError, match="junk.npz is not an egait checkpoint"):
        trainer.load_policy(str(tmp_path / "junk.npz"))
    checkpoint.save(str(tmp_path / "checkpoint.npz"), {"a": np.zeros(2)}, {"iteration": 3})
    with pytest.raises(checkpoint.CheckpointError, match="not a policy"):
        trainer.load_policy(str(tmp_path / "checkpoint.npz"))
    with pytest.raises(FileNotFoundError, match="nope.npz: no such file"):
        trainer.load_policy(str(tmp_path / "nope.npz"))


KILLED_WRITE = textwrap.dedent("""
    import os, signal, sys
    sys.path.insert(0, {repo!r})
    import numpy as np
    from egait import checkpoint
    os.replace = lambda *a: os.kill(os.getpid(), signal.SIGKILL)   # killed between write and rename
    checkpoint.save({path!r}, {{"a": np.arange(1000.0)}})
""")


def test_temporary_files_of_killed_writes_are_cleaned_on_the_next_write(tmp_path):
    target = str(tmp_path / "checkpoint.npz")
    checkpoint.save(target, {"a": np.zeros(1000)}, {"v": 1})
    proc = subprocess.run([sys.executable, "-c", KILLED_WRITE.format(repo=REPO, path=target)],
                          env=dict(os.environ, JAX_PLATFORMS="cpu"), timeout=120)
    assert proc.returncode == -signal.SIGKILL
    stale = [n for n in os.listdir(tmp_path) if n.startswith(".tmp-")]
    assert len(stale) == 1 and os.path.getsize(tmp_path / stale[0]) > 8000  # the kill left it behind
    legacy = tmp_path / ".tmp-a1b2c3d4checkpoint.npz"  # the naming before process ids
    legacy.write_bytes(b"x")
    in_flight = tmp_path / f".tmp-{os.getppid()}-zz-policy.npz"  # a live writer's
    in_flight.write_bytes(b"x")
    checkpoint.save(str(tmp_path / "policy.npz"), {"a": np.ones(3)})
    assert sorted(os.listdir(tmp_path)) == sorted(["checkpoint.npz", "policy.npz", in_flight.name])
    tree, meta = checkpoint.restore(target, {"a": np.zeros(1000)})
    assert meta == {"v": 1} and not tree["a"].any()  # the killed write changed nothing
