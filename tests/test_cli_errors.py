"""Every example script reports a bad input as argparse reports its own (`PROG: error:
argument FLAG: what is allowed`), exit code 2, no traceback, and before anything is written
or compiled; the README's commands parse; the packaging does what the README says."""

import importlib.util
import os
import re
import shlex
import subprocess
import sys

import numpy as np
import pytest
import tomllib

from egait import checkpoint, policy_axis, presets, run_dirs, trainer

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPTS = ("train", "sweep", "reproduce", "play", "export")


def _load(name):
    spec = importlib.util.spec_from_file_location(f"example_{name}", os.path.join(REPO, "examples", f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


EXAMPLES = {name: _load(name) for name in SCRIPTS}
CFG = presets.cpu_smoke().replace(ppo=presets.cpu_smoke().ppo.replace(num_envs=8, minibatches=2), total_steps=768)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A saved run (config.json, a checkpoint at its last iteration, policy.npz at α 1), a
    second policy at α 1, a directory of notes, a corrupted .onnx and .npz."""
    root = tmp_path_factory.mktemp("cli")
    run = root / "run"
    run.mkdir()
    record = run_dirs.RunRecord(config=CFG, alphas=[1.0], seeds=[0], variants=None, policies=["."])
    (run / "config.json").write_text(record.to_json())
    checkpoint.save(str(run / "checkpoint.npz"), {"a": np.zeros(2)}, {"iteration": 4})
    _, params = trainer.policy_template(CFG)
    trainer.save_policy(str(run / "policy.npz"), params, CFG, alpha=1.0)
    (root / "twin").mkdir()
    trainer.save_policy(str(root / "twin" / "policy.npz"), params, CFG, alpha=1.0)
    (root / "sweep" / "alpha_0_seed_0").mkdir(parents=True)
    trainer.save_policy(str(root / "sweep" / "alpha_0_seed_0" / "policy.npz"), params, CFG, alpha=0.0)
    (root / "notes").mkdir()
    (root / "notes" / "todo.txt").write_text("mine")
    (root / "bad.onnx").write_bytes(b"\x00not protobuf" * 10)
    (root / "bad.npz").write_bytes(b"PK\x03\x04 truncated")
    return root


# (script, argv with {root} for the files above, flag named, regex of what is allowed)
BAD = [
    ("train", ["--alpha", "nan"], "--alpha", "must be a finite number ≥ 0, got 'nan'"),
    ("train", ["--alpha", "-1"], "--alpha", "must be a finite number ≥ 0"),
    ("train", ["--alpha", "inf"], "--alpha", "must be a finite number ≥ 0"),
    ("train", ["--seed", "1.5"], "--seed", "must be a whole number ≥ 0 and ≤ 4294967295, got '1.5'"),
    ("train", ["--num-envs", "0"], "--num-envs", "must be a whole number ≥ 1"),
    ("train", ["--num-envs", "8.5"], "--num-envs", "must be a whole number ≥ 1"),
    ("train", ["--total-steps", "nan"], "--total-steps", "must be a whole number ≥ 1, got 'nan'"),
    ("train", ["--total-steps", "1e400"], "--total-steps", "must be a whole number ≥ 1"),
    ("train", ["--max-minutes", "0"], "--max-minutes", r"must be a finite number > 0"),
    ("train", ["--max-minutes", "nan"], "--max-minutes", r"must be a finite number > 0"),
    ("train", ["--snapshot-every", "-5"], "--snapshot-every", r"must be a finite number > 0"),
    ("train", ["--preset", "go2"], "--preset", r"invalid choice: 'go2'"),
    ("train", ["--resume", "{root}/nope"], "--resume", r"\{root\}/nope does not exist|nope does not exist"),
    ("train", ["--resume", "{root}/notes"], "--resume", r"holds no run \(config.json is missing\)"),
    ("train", ["--resume", "{root}/run", "--num-envs", "64", "--alpha", "0.0"], "--resume",
     r"--alpha 0.0 \(env.reward.alpha 1.0 → 0.0\); --num-envs 64 \(ppo.num_envs 8 → 64\) would change the saved "
     r"experiment: a resume continues .*config.json as it is"),
    ("train", ["--resume", "{root}/run", "--preset", "cpu-smoke"], "--resume",
     r"--preset cpu-smoke \(ppo.minibatches 2 → 4\) would change"),
    ("train", ["--resume", "{root}/run", "--set", "ppo.clip=0.3", "--seed", "0"], "--resume",
     r"^\S+ error: argument --resume: --set ppo.clip=0.3 \(ppo.clip 0.2 → 0.3\) would change the saved experiment"),
    # the envs are the saved run's unless --num-envs says otherwise: --smoke changes how often it checkpoints
    ("train", ["--resume", "{root}/run", "--smoke"], "--resume", r"--smoke \(checkpoint_every 10 → 5\) would change"),
    ("train", ["--set", "env.terrain=moon"], "--set", r"env.terrain=moon: EnvConfig.terrain must be one of"),
    ("train", ["--set", "ppo.lr=1"], "--set", r"ppo.lr: TrainConfig.ppo has no field 'lr'; allowed \["),
    ("train", ["--set", "nothing"], "--set", r"'nothing': must be PATH=VALUE"),
    ("train", ["--seed", "3", "--set", "seed=4"], "--set", r"seed=4: --seed sets seed too; give it once"),
    ("train", ["--resume", "{root}/run", "--run-dir", "{root}/x"], "--run-dir", "not with --resume"),
    ("train", ["--resume", "{root}/run", "--init-from", "{root}/run"], "--init-from", "not with --resume"),
    ("train", ["--init-from", "{root}/nope", "--run-dir", "{root}/x"], "--init-from", "nope does not exist"),
    ("train", ["--init-from", "{root}/bad.npz", "--run-dir", "{root}/x"], "--init-from",
     "bad.npz is not an egait checkpoint"),
    ("train", ["--resume", "{root}/run", "--total-steps", "100"], "--total-steps",
     "must be ≥ the run's total_steps 768 .*got 100"),
    ("train", ["--run-dir", "{root}/run"], "--run-dir",
     r"run already holds a run: --resume .*run continues it, --force deletes it and starts over, or choose a new"),
    ("train", ["--run-dir", "{root}/notes", "--force"], "--run-dir", "is not empty and holds no run"),
    ("sweep", ["--alpha", "0", "nan"], "--alpha", "must be a finite number ≥ 0, got 'nan'"),
    ("sweep", ["--alpha", "1", "1"], "--alpha", r"values must not repeat, got \[1.0, 1.0\]"),
    ("sweep", ["--seeds", "-1"], "--seeds", "must be a whole number ≥ 0"),
    ("sweep", ["--variant", "nope"], "--variant", "invalid choice: 'nope'"),
    ("sweep", ["--compare", "nope"], "--compare", "invalid choice: 'nope'"),
    ("sweep", ["--compare-alpha", "0.5"], "--compare-alpha", "only with --compare"),
    ("sweep", ["--resume", "--run-dir", "{root}/nope"], "--run-dir", "nope does not exist"),
    ("sweep", ["--resume", "--run-dir", "{root}/run", "--alpha", "0", "1", "--seeds", "1"], "--resume",
     r"--alpha \(alphas \[1.0\] → \[0.0, 1.0\]\); --seeds \(seeds \[0\] → \[1\]\) would change the saved experiment"),
    ("sweep", ["--resume", "--run-dir", "{root}/run", "--set", "ppo.epochs=2"], "--resume",
     r"--set ppo.epochs=2 \(config.ppo.epochs 5 → 2\) would change"),
    ("sweep", ["--set", "ppo.clip=-1"], "--set", r"ppo.clip=-1: PPOConfig.clip must be in \(0.0, inf\]"),
    ("sweep", ["--resume", "--run-dir", "{root}/run", "--force"], "--force", "not with --resume"),
    ("sweep", ["--run-dir", "{root}/run", "--alpha", "1"], "--run-dir", "already holds a run: --resume continues it"),
    ("reproduce", ["{root}/nope"], "runs", "nope does not exist"),
    ("reproduce", ["{root}/notes"], "runs", "notes holds no policy.npz, nor do its subdirectories"),
    ("reproduce", ["{root}/bad.onnx"], "runs", r"bad.onnx is not a policy.npz \(reproduce evaluates the JAX policy"),
    ("reproduce", ["{root}/bad.npz"], "runs", "bad.npz is not an egait checkpoint"),
    ("reproduce", ["{root}/run", "{root}/twin"], "runs", r"both have α 1: the report compares one policy per α"),
    ("reproduce", ["{root}/run", "--out", "{root}/notes"], "--out",
     "notes already holds files: pass --force to replace the report there, or choose a new --out"),
    ("reproduce", ["{root}/run", "--seconds", "1"], "--seconds", "must be a finite number > 2"),
    ("reproduce", ["{root}/run", "--out", os.path.join(REPO, "egait", "report")], "--out",
     r"egait/report lies inside the egait package, which reports are not written into: choose an --out under runs/"),
    ("play", ["--policy", "{root}/nope.onnx"], "--policy", "nope.onnx does not exist"),
    ("play", ["--policy", "{root}/notes"], "--policy",
     r"notes holds no policy.onnx; export it first: python \S*export.py"),
    ("play", ["--policy", "{root}/run/policy.npz"], "--policy",
     "is a JAX policy and play runs an exported .onnx; export"),
    ("play", ["--policy", "{root}/bad.onnx"], "--policy", r"bad.onnx: is not an ONNX model \(\S+"),
    ("play", ["--fps", "7"], "--fps", r"invalid choice: 7 \(choose from 1, 2, 5, 10, 25, 50\)"),
    ("play", ["--seconds", "0"], "--seconds", "must be a finite number > 0"),
    ("play", ["--vx", "nan"], "--vx", "must be a finite number, got 'nan'"),
    ("play", ["--video", "{root}/notes"], "--video", "notes is a directory; give a file name"),
    ("play", ["--terrain", "moon"], "--terrain", r"invalid choice: 'moon' \(choose from '?flat'?, '?mixed'?"),
    ("play", ["--terrain", "rough_slope", "--terrain-level", "10"], "--terrain-level", r"must be in \[0, 10\), got 10"),
    ("play", ["--terrain", "rough_slope", "--terrain-col", "-1"], "--terrain-col", r"must be in \[0, 20\), got -1"),
    ("export", ["{root}/nope"], "source", "nope does not exist"),
    ("export", ["{root}/notes"], "source", "notes holds no policy.npz$"),
    ("export", ["{root}/sweep"], "source", r"sweep holds no policy.npz; its policies are in \S*alpha_0_seed_0"),
    ("export", ["{root}/bad.onnx"], "source", "bad.onnx is an export already"),
    ("export", ["{root}/bad.npz"], "source", "bad.npz is not an egait checkpoint"),
    ("export", ["{root}/run/checkpoint.npz"], "source", "is an egait checkpoint but not a policy"),
]


@pytest.mark.parametrize("script, argv, flag, allowed", BAD,
                         ids=[f"{s}-{i}-{' '.join(a)[:30]}" for i, (s, a, _, _) in enumerate(BAD)])
def test_bad_input_is_a_one_line_flag_error(script, argv, flag, allowed, files, capsys):
    before = sorted(os.walk(files))
    with pytest.raises(SystemExit) as e:
        EXAMPLES[script].main([a.format(root=files) for a in argv])
    err = capsys.readouterr().err
    assert e.value.code == 2, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert re.match(rf"^\S+: error: argument {re.escape(flag)}: ", last), last
    assert re.search(allowed, last), last
    assert sorted(os.walk(files)) == before  # nothing created or removed


# experiment flags equal to the saved experiment's: accepted with --resume (the run, at its
# last iteration, then says it is finished)
EQUAL = [
    ("train", []),
    ("train", ["--preset", "cpu-smoke", "--set", "ppo.minibatches=2", "--num-envs", "8", "--run-dir", "{root}/run"]),
    ("train", ["--alpha", "1", "--seed", "0", "--set", "env.terrain=flat", "--set", "ppo.clip=0.2"]),
    ("sweep", ["--alpha", "1", "--seeds", "0", "--num-envs", "8", "--set", "total_steps=768"]),
    ("sweep", ["--preset", "cpu-smoke", "--set", "ppo.minibatches=2", "--num-envs", "8", "--alpha", "1.0"]),
]


@pytest.mark.parametrize("script, argv", EQUAL, ids=[f"{s}-{i}" for i, (s, _) in enumerate(EQUAL)])
def test_resuming_with_the_saved_flags_is_accepted(script, argv, files, capsys):
    run = str(files / "run")
    resume = ["--resume", run] if script == "train" else ["--resume", "--run-dir", run]
    assert EXAMPLES[script].main(resume + [a.format(root=files) for a in argv]) == 0
    out = capsys.readouterr().out
    assert re.search(r"run is finished: 4 iterations, 768 env steps of its total_steps 768: nothing to do; pass "
                     r"--total-steps above 768 to train it further", out), out


def test_reproduce_leaves_the_shipped_report_alone(files):
    report = os.path.join(REPO, "report")
    before = {f: os.stat(os.path.join(report, f)).st_mtime_ns for f in os.listdir(report)}
    with pytest.raises(SystemExit) as e:
        EXAMPLES["reproduce"].main([str(files / "run"), "--out", report])
    assert e.value.code == 2
    assert {f: os.stat(os.path.join(report, f)).st_mtime_ns for f in os.listdir(report)} == before
    # by default the report goes beside the policies it evaluates
    rep = EXAMPLES["reproduce"]
    assert os.path.abspath(rep.default_out([str(files / "sweep")])) == str(files / "sweep" / "report")
    assert os.path.abspath(rep.default_out([str(files / "run" / "policy.npz")])) == str(files / "run" / "report")
    assert os.path.abspath(rep.default_out([str(files / "run"), str(files / "twin")])) == str(files / "report")


def test_sweep_resume_of_a_comparison_run_accepts_its_own_flags(tmp_path, capsys):
    """A sweep with --compare: the command that made it, or any part of it, resumes it; a
    comparison at another α, another variant or another preset is refused by name."""
    sweep = EXAMPLES["sweep"]
    made = ["--alpha", "0", "1", "--compare", "norm_nominal", "--num-envs", "8", "--set", "ppo.minibatches=2"]
    p = sweep.build_parser()
    _, cfg, alphas, seeds, variants = sweep.experiment(p, p.parse_args(made))
    run = tmp_path / "run"
    run.mkdir()
    record = run_dirs.RunRecord(config=cfg, alphas=alphas, seeds=seeds, variants=variants,
                               policies=[s.name for s in policy_axis.policy_specs(cfg, alphas, seeds, variants)])
    (run / "config.json").write_text(record.to_json())
    checkpoint.save(str(run / "checkpoint.npz"), {"a": np.zeros(2)}, {"iteration": cfg.num_iterations})
    resume = ["--resume", "--run-dir", str(run)]
    for extra in ([], made, ["--alpha", "0", "1"], ["--compare", "norm_nominal", "--compare-alpha", "1"]):
        assert sweep.main(resume + extra) == 0, extra
        assert "is finished" in capsys.readouterr().out
    for extra, message in ((["--compare-alpha", "0.5"], r"--compare-alpha \(variants \["),
                           (["--compare", "raw_released"], r"--compare \(variants \["),
                           (["--preset", "cpu-smoke"], r"--preset cpu-smoke \(config.ppo.minibatches 2 → 4, ")):
        with pytest.raises(SystemExit) as e:
            sweep.main(resume + extra)
        last = capsys.readouterr().err.strip().splitlines()[-1]
        assert e.value.code == 2 and re.search(rf"argument --resume: {message}.*would change the saved", last), last


def test_reproduce_of_a_shipped_policy_writes_under_runs(monkeypatch, tmp_path):
    from egait import policies

    monkeypatch.chdir(tmp_path)
    rep = EXAMPLES["reproduce"]
    assert rep.default_out([policies.directory("go1_flat")]) == os.path.join("runs", "report", "go1_flat")
    assert rep.default_out([os.path.join(policies.directory("go1_flat"), "policy.npz")]) == os.path.join(
        "runs", "report", "go1_flat")


def test_reproduce_says_what_it_does_and_what_it_skips(files, monkeypatch, capsys, tmp_path):
    rep = EXAMPLES["reproduce"]

    def fake_run_all(policies, seconds, say):
        return rep._stage(say, "speed sweep", lambda: {"alphas": list(policies)})

    monkeypatch.setattr(rep, "run_all", fake_run_all)
    monkeypatch.setattr(rep, "write_report", lambda *a, **k: [])
    assert rep.main([str(files / "run"), "--out", str(tmp_path / "out")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[:3] == ["go1_flat: ['α 1'] (each stage compiles one batched MJX program first)",
                         "  speed sweep…", "  speed sweep: 0 s"]
    assert lines[3:5] == [f"go1_rough: skipped (no Go1 policy trained on a terrain among {files / 'run'})",
                          f"anymal_flat: skipped (no ANYmal-C policy among {files / 'run'})"]
    assert lines[5] == f"writing the report and its figures to {tmp_path / 'out'}"


def _readme_commands():
    text = open(os.path.join(REPO, "README.md")).read().replace("\\\n", " ")
    for line in text.splitlines():
        for part in line.split("&&"):
            m = re.search(r"python (examples/(\w+)\.py.*?)(?:#|`|$)", part)
            if m and m.group(2) in SCRIPTS:
                yield m.group(2), shlex.split(m.group(1))[1:]


def test_readme_commands_parse():
    commands = list(_readme_commands())
    assert {s for s, _ in commands} >= {"train", "sweep", "reproduce", "play", "export"}
    for script, argv in commands:
        try:
            EXAMPLES[script].build_parser().parse_args(argv)
        except SystemExit as e:
            raise AssertionError(f"README: examples/{script}.py {' '.join(argv)} does not parse") from e


def test_packaging_matches_the_readme():
    readme = open(os.path.join(REPO, "README.md")).read()
    with open(os.path.join(REPO, "pyproject.toml"), "rb") as f:
        project = tomllib.load(f)
    told = readme + EXAMPLES["train"].__doc__
    if "tensorboard --logdir" in told:  # the logs extra installs what the user is told to run
        assert any(re.match(r"tensorboard\b(?!X)", r) for r in project["project"]["optional-dependencies"]["logs"])
    marked = any("mark.slow" in open(os.path.join(REPO, "tests", t)).read()
                 for t in os.listdir(os.path.join(REPO, "tests")) if t.endswith(".py"))
    assert marked or "-m slow" not in readme  # a marker the README offers selects tests
    if os.path.isdir(os.path.join(REPO, ".git")) or os.path.isfile(os.path.join(REPO, ".git")):
        for path in ("go1.mp4", "runs/go1/policy.npz"):  # what the README's commands write at the root
            assert subprocess.run(["git", "check-ignore", "-q", path], cwd=REPO).returncode == 0, path


def test_a_sweep_piece_refuses_bad_input_before_anything_runs(files, tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("sweep_piece", os.path.join(REPO, "benchmarks", "sweep_piece.py"))
    piece = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(piece)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "mine.txt").write_text("x")
    cases = [
        (["--out", str(tmp_path / "full"), "--max-minutes", "1"], "--out", "must be a new or empty directory"),
        (["--out", str(tmp_path / "o1"), "--max-minutes", "0"], "--max-minutes", "must be"),
        (["--out", str(tmp_path / "o2"), "--max-minutes", "1", "--from", str(files / "run"), "--alpha", "2"],
         "--alpha", "the sweep's experiment comes from --from's pack"),
        (["--out", str(tmp_path / "o3"), "--max-minutes", "1", "--from", str(tmp_path / "full")],
         "--from", "holds no run"),
    ]
    for argv, flag, allowed in cases:
        with pytest.raises(SystemExit) as e:
            piece.main(argv)
        err = capsys.readouterr().err.strip().splitlines()
        assert e.value.code == 2 and f"error: argument {flag}: " in err[-1] and allowed in err[-1], err
    assert os.listdir(tmp_path / "full") == ["mine.txt"] and not (tmp_path / "o3").exists()


def test_a_benchmark_leaves_an_existing_record_alone(tmp_path):
    # the committed record the script's own help names: refused before anything runs, kept as it was
    record = os.path.join(REPO, "benchmarks", "results", "sim2real_go1_flat_cpu.json")
    before = open(record, "rb").read()
    out = subprocess.run([sys.executable, os.path.join(REPO, "benchmarks", "sim2real.py"), "--json", record],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and out.stderr.strip().splitlines()[-1] == (
        f"sim2real.py: error: argument --json: {record} exists: pass --force to replace it, or choose another path")
    assert open(record, "rb").read() == before
