"""A run's files that a resume or a training meets broken, full or read-only: each case is one
line naming the file, a non-zero exit, and nothing of the user's changed; a torn last line of
a log does not lock the run out. Nothing here compiles a train step (the refusals come before
it; the training cases run the real loop around a train step that only counts)."""

import argparse
import errno
import io
import json
import os
import re
import resource
import signal
import zipfile

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_cli_errors import EXAMPLES
from test_ppo import PointMass, small_config
from test_runs_safe import CFG, RECORD, _filled, _saved_run, _snapshot, template  # noqa: F401  (template: fixture)

from egait import checkpoint, cli, ppo, run_dirs, train_log
from egait import networks as nw


def resume(run, capsys, *extra):
    """(exit code, stdout, last stderr line) of `train.py --resume RUN`."""
    try:
        code = EXAMPLES["train"].main(["--resume", str(run), *extra])
    except SystemExit as e:
        code = e.code
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, (err.strip().splitlines() or [""])[-1]


def rewrite_zip(path, change) -> None:
    """Rewrites the .npz at `path` member by member: `change(name, bytes)` returns the bytes
    to keep, or None to leave the member out."""
    with zipfile.ZipFile(path) as z:
        members = [(n, z.read(n)) for n in z.namelist()]
    with zipfile.ZipFile(path, "w") as z:
        for name, data in members:
            data = change(name, data)
            if data is not None:
                z.writestr(name, data)


def flip_in_last_leaf(path) -> None:
    """One bit flipped inside the last leaf's stored bytes: the zip member's CRC no longer holds."""
    with zipfile.ZipFile(path) as z:
        info = max((i for i in z.infolist() if i.filename.startswith("leaf_")), key=lambda i: i.filename)
    data = bytearray(open(path, "rb").read())
    data[info.header_offset + 30 + len(info.filename) + info.file_size - 1] ^= 0x01
    open(path, "wb").write(bytes(data))


def header_iteration(value):
    def change(name, data):
        if name != checkpoint.HEADER + ".npy":
            return data
        header = json.loads(bytes(np.load(io.BytesIO(data))).decode())
        header["metadata"]["iteration"] = value
        buf = io.BytesIO()
        np.save(buf, np.frombuffer(json.dumps(header).encode(), np.uint8))
        return buf.getvalue()

    return change


BROKEN = {
    "empty": (lambda p: open(p, "wb").close(),
              r"checkpoint.npz is not an egait checkpoint: the file is empty \(0 bytes\)"),
    "crc": (flip_in_last_leaf, r"checkpoint.npz: leaf \d+ cannot be read \(Bad CRC-32 for file 'leaf_\d+.npy'\): the "
                               "file is incomplete or corrupted"),
    "torn": (lambda p: open(p, "r+b").truncate(os.path.getsize(p) // 2),
             r"checkpoint.npz is not an egait checkpoint \(.npz\): File is not a zip file"),
    "leaf missing": (lambda p: rewrite_zip(p, lambda n, d: None if n == "leaf_00003.npy" else d),
                     r"checkpoint.npz: leaf 3 cannot be read \(.*leaf_00003 is not a file in the archive.*\): the "
                     "file is incomplete or corrupted"),
    "iteration 'four'": (lambda p: rewrite_zip(p, header_iteration("four")),
                         "checkpoint.npz: its header's iteration must be a whole number ≥ 0, got 'four'"),
    "iteration None": (lambda p: rewrite_zip(p, header_iteration(None)),
                       "checkpoint.npz: its header's iteration must be a whole number ≥ 0, got None"),
    "iteration 3, state 2": (lambda p: rewrite_zip(p, header_iteration(3)),
                             r"checkpoint.npz: its header records iteration 3, its state \[2\]"),
}


@pytest.mark.parametrize("case", list(BROKEN))
def test_a_broken_checkpoint_is_one_line_naming_it(tmp_path, template, capsys, case):  # noqa: F811
    break_it, message = BROKEN[case]
    run = _saved_run(tmp_path / "run", template, 2)
    break_it(run / "checkpoint.npz")
    before = _snapshot(run)
    code, _, last = resume(run, capsys)
    assert code == 2 and re.match(r"\S+: error: argument --resume: ", last), last
    assert re.search(message, last), last
    assert _snapshot(run) == before


@pytest.mark.parametrize("portable", [True, False])
def test_a_nan_in_the_env_state_names_the_file_and_the_way_on(tmp_path, template, capsys, portable):  # noqa: F811
    run = _saved_run(tmp_path / "run", template, 2)
    state = _filled(template, 0.0).replace(iteration=np.full(template.iteration.shape, 2, np.int32))
    state = state.replace(env_state=_filled(template.env_state, np.nan))
    checkpoint.save(str(run / "checkpoint.npz"), state, {"iteration": 2})
    if portable:
        checkpoint.save(str(run / run_dirs.PORTABLE_NAME), state.replace(env_state=None), {"iteration": 2})
    before = _snapshot(run)
    code, _, last = resume(run, capsys)
    assert code == 2 and f"{run / 'checkpoint.npz'} holds non-finite values in .env_state" in last, last
    assert last.endswith("move it aside and resume again: the policies' train_state.npz continue the run without it "
                         "(fresh episodes)" if portable else "(and not every policy has a train_state.npz to resume "
                         "from instead)"), last
    assert _snapshot(run) == before


def test_a_torn_last_log_line_is_skipped_with_a_warning_and_garbage_before_it_refused(tmp_path, template, capsys):  # noqa: F811
    run = _saved_run(tmp_path / "run", template, 4)  # finished: the resume stops at "nothing to do"
    rows = "".join(json.dumps({"iteration": i, "env_steps": 192 * i}) + "\n" for i in (1, 2, 3))
    (run / "metrics.jsonl").write_text(rows + '{"iteration": 4, "env_st')  # an append cut short
    before = _snapshot(run)
    code, out, last = resume(run, capsys)
    assert code == 0 and "is finished" in out
    assert last == f"warning: {run / 'metrics.jsonl'}: its last line (4) is torn (an interrupted append): skipped"
    assert [r["iteration"] for r in train_log.read_metrics(str(run))] == [1, 2, 3]
    (run / "metrics.jsonl").write_text(rows.replace('{"iteration": 2', 'garbage{"iteration": 2') + rows)
    before = _snapshot(run)
    code, _, last = resume(run, capsys)
    assert code == 2 and last.endswith(f"{run / 'metrics.jsonl'}: line 2 is not a JSON row (b'garbage{{\"iteration\": "
                                       "2, \"env_steps\": 384'…): the log is damaged before its last line; remove "
                                       "or repair that line"), last
    assert _snapshot(run) == before


def test_a_read_only_run_directory_or_parent_is_refused_before_the_compile(tmp_path, template, read_only, capsys):  # noqa: F811
    run = _saved_run(tmp_path / "run", template, 2)
    before = _snapshot(run)
    read_only(run)
    code, _, last = resume(run, capsys)
    assert code == 2 and last.endswith(f"argument --resume: {run} is not writable: a run writes its checkpoints and "
                                       "logs there; make it writable or copy the run elsewhere"), last
    assert _snapshot(run) == before
    parent = tmp_path / "parent"
    parent.mkdir()
    read_only(parent)
    for run_dir, message in [(parent / "new", f"{parent / 'new'} cannot be made: "),
                             (parent, f"{parent} is not writable: ")]:
        try:
            code = EXAMPLES["train"].main(["--preset", "cpu-smoke", "--run-dir", str(run_dir)])
        except SystemExit as e:
            code = e.code
        last = capsys.readouterr().err.strip().splitlines()[-1]
        assert code == 2 and f"argument --run-dir: {message}" in last, last
    assert os.listdir(parent) == []


# Writes that fail while training


PM_CFG = small_config(num_envs=8, horizon=10).replace(total_steps=8 * 10 * 4, log_every=1, checkpoint_every=2)


def counting_train_fn(env, nets, cfg, num_policies):
    """A train step that only counts iterations and env steps (no compile to speak of)."""
    ipc, spi = cfg.steps_per_call, cfg.steps_per_iteration

    def step(ts):
        ts = ts.replace(iteration=ts.iteration + ipc, env_steps=ts.env_steps + float(ipc * spi))
        return ts, {"episode/return": jnp.zeros(num_policies)}

    return jax.jit(step)


@pytest.fixture
def point_mass_run(tmp_path, monkeypatch):
    """A PointMass run saved at iteration 2 of 4 (config.json, checkpoint.npz, the policy's
    files, its log), and the loop's train step replaced by `counting_train_fn`."""
    run = tmp_path / "run"
    run.mkdir()
    record = run_dirs.RunRecord(config=PM_CFG, alphas=[PM_CFG.env.reward.alpha], seeds=[PM_CFG.seed], variants=None,
                               policies=["."])
    env = PointMass()
    nets = nw.make_networks(env.action_size, PM_CFG.network)
    shapes = jax.eval_shape(lambda: ppo.init_stacked_train_state(env, nets, PM_CFG, [s.config for s in record.specs()]))
    state = _filled(shapes, 0.1).replace(iteration=np.full(shapes.iteration.shape, 2, np.int32))
    (run / "config.json").write_text(record.to_json())
    checkpoint.save(str(run / "checkpoint.npz"), state, {"iteration": 2})
    checkpoint.save(str(run / run_dirs.PORTABLE_NAME), state.replace(env_state=None), {"iteration": 2})
    rows = [json.dumps({"iteration": i, "env_steps": 80 * i}) + "\n" for i in (1, 2)]
    (run / "metrics.jsonl").write_text("".join(rows))
    monkeypatch.setattr(ppo, "make_train_fn", counting_train_fn)
    return run


def resume_point_mass(run, capsys):
    parser = argparse.ArgumentParser(prog="train.py")
    with pytest.raises(SystemExit) as e:
        cli.resume_run(parser, "--resume", str(run), None, make_env=lambda c: PointMass(), progress=False,
                       progress_fn=lambda p: None)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return e.value.code, err.strip().splitlines()[-1]


def assert_kept(run, before) -> None:
    """The checkpoints and the config as they were, no temporary left; the log holds its rows
    as before and, after them, only whole rows of the iterations trained since."""
    after = _snapshot(run)
    log = "metrics.jsonl"
    assert {k: v for k, v in after.items() if k != log and not k.startswith("events.")} == {
        k: v for k, v in before.items() if k != log}
    text = after[log][0].decode()
    assert text.startswith(before[log][0].decode()) and text.endswith("\n")
    assert [json.loads(line)["iteration"] for line in text.splitlines()] == [1, 2, 3, 4]


def test_a_full_disk_while_training_is_one_line(point_mass_run, monkeypatch, capsys):
    run = point_mass_run
    before = _snapshot(run)

    fsync = os.fsync

    def full_disk_for_checkpoints(fd):  # the checkpoint's write reaches the disk at its fsync, and fails
        if os.readlink(f"/proc/self/fd/{fd}").endswith("-checkpoint.npz"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        fsync(fd)

    monkeypatch.setattr(os, "fsync", full_disk_for_checkpoints)
    code, last = resume_point_mass(run, capsys)
    assert code == 1
    assert last == (f"train.py: error: cannot write {run / 'checkpoint.npz'} (No space left on device): training "
                    f"stopped; every file is as it was before that write (resume {run} once there is room)")
    assert_kept(run, before)


def test_a_file_size_limit_while_training_is_one_line(point_mass_run, capsys):
    run = point_mass_run
    before = _snapshot(run)
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    previous = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of the signal (as Python sets it)
    resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, hard))  # the log fits, a checkpoint (130 kB) does not
    try:
        code, last = resume_point_mass(run, capsys)
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, previous)
    assert code == 1
    assert last == (f"train.py: error: cannot write {run / 'checkpoint.npz'} (File too large): training stopped; "
                    f"every file is as it was before that write (resume {run} once there is room)")
    assert_kept(run, before)


@pytest.mark.parametrize("code, why, when", [
    (errno.ENOSPC, "No space left on device", "once there is room"),
    (errno.EPERM, "Operation not permitted", "once the run directory may be written (permission)"),
])  # fmt: skip
def test_a_new_run_that_fails_before_its_first_checkpoint_says_nothing_was_saved(tmp_path, monkeypatch, capsys,
                                                                                  code, why, when):
    from egait import trainer

    run = tmp_path / "run"

    def fails_at_the_first_checkpoint(cfg, run_dir, **kw):  # what train does: the config first, then training
        os.makedirs(run_dir)
        (run / "config.json").write_text(PM_RECORD_JSON)
        raise OSError(code, os.strerror(code), str(run / "checkpoint.npz"))

    monkeypatch.setattr(trainer, "train", fails_at_the_first_checkpoint)
    parser = argparse.ArgumentParser(prog="train.py")
    with pytest.raises(SystemExit) as e:
        cli.start_run(parser, PM_CFG, str(run), force=False, exists_hint="resume it")
    assert e.value.code == 1
    assert capsys.readouterr().err.strip() == (
        f"train.py: error: cannot write {run / 'checkpoint.npz'} ({why}): training stopped; nothing was saved to "
        f"resume from: run the same command again with --force {when} (it starts over)")
    # and indeed a resume finds nothing
    with pytest.raises(run_dirs.RunError):
        run_dirs.saved_iteration(str(run), run_dirs.read_run(str(run)))


PM_RECORD_JSON = run_dirs.RunRecord(config=PM_CFG, alphas=[PM_CFG.env.reward.alpha], seeds=[PM_CFG.seed],
                                    variants=None, policies=["."]).to_json()


def test_a_log_row_that_does_not_fit_is_cut_off_whole(tmp_path):
    path = tmp_path / "metrics.jsonl"
    path.write_bytes(b"x" * 4000)
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    previous = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (4096, hard))
    try:
        with open(path, "ab", buffering=0) as f, pytest.raises(OSError) as e:
            train_log._append_whole(f, b'{"iteration": 5}' * 20 + b"\n")  # 96 bytes fit, the rest not
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, previous)
    assert e.value.errno == errno.EFBIG
    assert path.read_bytes() == b"x" * 4000  # the part that fitted is gone again
