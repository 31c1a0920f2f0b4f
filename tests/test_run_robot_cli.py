"""examples/run_robot.py: every bad input is one line `error: <flag>: <what is allowed>` with exit
code 2 and no traceback, before anything runs; a good run prints only the keys that work."""

import importlib.util
import json
import os

import numpy as np
import pytest

from egait.export import build_onnx, robot_metadata
from egait.hw.operator import key_help
from egait.hw.report import RunReport, fault_lines, summary_line
from egait.obs import ObsSpec
from egait.robots import GO1

_PATH = os.path.join(os.path.dirname(__file__), "..", "examples", "run_robot.py")
_spec = importlib.util.spec_from_file_location("run_robot", _PATH)
run_robot = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(run_robot)


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    """Paths that are not a policy the runner may use."""
    root = tmp_path_factory.mktemp("bad")
    (root / "run").mkdir()
    (root / "policy.npz").write_bytes(b"PK\x03\x04")
    (root / "corrupt.onnx").write_bytes(np.random.default_rng(0).bytes(3000))
    spec = ObsSpec()
    layers = [(np.zeros((spec.size, 12), np.float32), np.zeros(12, np.float32))]
    good = build_onnx(layers, np.zeros(spec.size), np.ones(spec.size), robot_metadata(GO1, spec, 0.02, 10.0, "t"),
                      str(root / "good.onnx"))  # fmt: skip
    import onnx

    model = onnx.load(good)
    props = {p.key: p.value for p in model.metadata_props}
    props["kp"] = json.dumps(1500.0)
    onnx.helper.set_model_props(model, props)
    onnx.save(model, str(root / "kp1500.onnx"))
    for name, key, value in [("dt0.001.onnx", "control_dt", 0.001), ("terms3.onnx", "estimated_terms", 3)]:
        onnx.helper.set_model_props(model, {**props, "kp": "20.0", key: json.dumps(value)})
        onnx.save(model, str(root / name))
    build_onnx(layers, np.zeros(spec.size), np.ones(spec.size), robot_metadata(GO1, spec, 0.005, 10.0, "t"),
               str(root / "dt0.005.onnx"))  # fmt: skip
    return root


BAD_INPUTS = [
    (["--duration", "nan"], "--duration: must be a finite number of seconds > 0, got nan"),
    (["--duration", "-1"], "--duration: must be a finite number of seconds > 0"),
    (["--exit-damping", "0"], "--exit-damping: must be in [0.1, 60.0]"),
    (["--robot-ip", "not-an-ip", "--target", "udp"], "--robot-ip: must be an IPv4 address"),
    (["--target", "udp", "--auto-start"], "--auto-start: refused for a real robot"),
    (["--robot-port", "0"], "--robot-port: must be in [1, 65535]"),
    (["--local-port", "70000"], "--local-port: must be an int in [0, 65535]"),
    (["--send-hz", "50"], "--send-hz: must be in [100, 2000] Hz"),
    (["--vx", "5"], "--vx/--vy/--wz: (5.0, 0.0, 0.0) must lie within ±max_command"),
    (["--max-command", "1", "1", "nan"], "--max-command: must be 3 finite numbers"),
    (["--hold", "-1"], "--hold: must be in [0, 60] s"),
    (["--power-limit", "inf"], "--power-limit: must be in (0.0, 100000.0]"),
    (["--max-tilt", "4"], "--max-tilt: must be in (0.0, 3.14"),
    (["--max-target-speed", "0"], "--max-target-speed: must be None (no rate limit) or in (0, 1000] rad/s"),
    (["--cpu", "-1"], "--cpu: must be None or a CPU index >= 0"),
    (["--rt-priority", "100"], "--rt-priority: must be None or an int in [1, 99]"),
    (["--standin-drop", "2"], "--standin-drop: must be in [0, 1]"),
    (["--policy", "{root}/nope.onnx"], "--policy: {root}/nope.onnx: no such file"),
    (["--policy", "{root}/run"], "--policy: {root}/run: is a directory (a run directory?)"),
    (["--policy", "{root}/policy.npz"], "--policy: {root}/policy.npz: is a training checkpoint (.npz)"),
    (["--policy", "{root}/corrupt.onnx"], "--policy: {root}/corrupt.onnx: is not an ONNX model"),
    (["--policy", "{root}/kp1500.onnx"], "--policy: {root}/kp1500.onnx: metadata kp: must be a finite number in"),
    (["--max-command", "-1", "0", "0"], "--max-command: must be 3 numbers >= 0 (vx, vy, wz), got (-1.0, 0.0, 0.0)"),
    (["--policy", "{root}/dt0.001.onnx"],
     "--policy: {root}/dt0.001.onnx: metadata control_dt: must be a finite number in [0.005, 0.1] s, got 0.001"),
    (["--policy", "{root}/dt0.005.onnx", "--send-hz", "100"],
     "--send-hz: must be at least 2 / control_dt (400 Hz for the policy's control_dt 0.005 s), got 100.0"),
    (["--policy", "{root}/terms3.onnx"],
     "--policy: {root}/terms3.onnx: metadata estimated_terms: must be a list of distinct names, got 3"),
]  # fmt: skip


@pytest.mark.parametrize("argv, message", BAD_INPUTS, ids=[a[0] for a, _ in BAD_INPUTS])
def test_bad_inputs_are_one_line_errors_with_exit_code_2(argv, message, bad_files, capsys):
    argv = [a.replace("{root}", str(bad_files)) for a in argv]
    with pytest.raises(SystemExit) as e:
        run_robot.main(argv + ["--no-log"])
    out, err = capsys.readouterr()
    assert e.value.code == 2
    assert "Traceback" not in err and out == ""  # nothing ran
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"run_robot.py: error: {message.replace('{root}', str(bad_files))}"), err


def test_a_run_on_the_standin_prints_the_keys_that_work(capsys):
    code = run_robot.main(["--auto-start", "--duration", "0.5", "--hold", "0.05", "--exit-damping", "0.2",
                           "--no-log", "--vx", "0.5"])  # fmt: skip
    out, err = capsys.readouterr()
    assert code == 0, err
    lines = out.splitlines()
    assert "keys: Enter start, r reset, x e-stop, Ctrl-C quit" in lines  # no w/s/a/d/j/l: they work only with keyboard
    assert not any("w/s" in line for line in lines)
    assert any(line.startswith("policy ") and "ended by duration" in line for line in lines), out
    assert key_help("keyboard").startswith("keys: w/s vx±, a/d vy±, j/l wz±")


def test_the_standin_takes_the_policys_motors_unless_told(tmp_path, capsys):
    spec = ObsSpec()
    path = str(tmp_path / "net.onnx")
    rng = np.random.default_rng(0)
    layers = [(rng.normal(0, 0.02, (spec.size, 16)).astype(np.float32), np.zeros(16, np.float32)),
              (rng.normal(0, 0.05, (16, 12)).astype(np.float32), np.zeros(12, np.float32))]
    build_onnx(layers, np.zeros(spec.size), np.ones(spec.size),
               robot_metadata(GO1, spec, 0.02, 10.0, "test", actuator="go1_net"), path)
    short = ["--policy", path, "--auto-start", "--duration", "0.3", "--hold", "0.05", "--exit-damping", "0.2",
             "--no-log"]
    assert run_robot.main(short) == 0
    out, err = capsys.readouterr()
    assert "motors go1_net" in out, out + err
    # told to be ideal PD, the stand-in's motors are not what the policy trained with
    with pytest.raises(SystemExit) as e:
        run_robot.main(short + ["--standin-motors", "pd"])
    assert e.value.code == 2
    assert "metadata actuator: the policy trained with the 'go1_net' actuator model, these motors are 'pd'" in (
        capsys.readouterr().err)


def test_exit_damping_faults_are_explained_not_dumped():
    report = RunReport(
        policy_ticks=10, exit_faults=["ORIENTATION"], stop_reason="duration",
        fault_events=[(1.0, ["TARGET_STALE"], "TARGET_STALE"), (10.3, ["ORIENTATION"], "ORIENTATION")],
        faults=["TARGET_STALE"],
    )  # fmt: skip
    line = summary_line(report)
    assert "during the exit damping: ORIENTATION (expected: under damping (Kp 0) a walking robot sinks" in line
    assert "[" not in line  # no raw lists
    assert fault_lines(report) == ["fault at 1.00 s: TARGET_STALE (TARGET_STALE)"]


@pytest.mark.parametrize("log", ["{ro}/run.npy", "{ro}/new/run.npy"])
def test_a_log_in_a_read_only_directory_is_refused_before_anything_runs(log, tmp_path, read_only, capsys):
    (tmp_path / "ro").mkdir()
    ro = read_only(tmp_path / "ro")
    with pytest.raises(SystemExit) as e:
        run_robot.main(["--auto-start", "--duration", "0.5", "--log", log.format(ro=ro)])
    out, err = capsys.readouterr()
    assert e.value.code == 2 and "Traceback" not in err and out == ""  # nothing ran: no stand-in either
    assert err.strip().splitlines()[-1] == (
        f"run_robot.py: error: --log: cannot write {log.format(ro=ro)} ({ro} is not writable); pass --log in a "
        "writable directory, or --no-log")
    assert os.listdir(ro) == []


@pytest.mark.parametrize("argv, message", [
    (["--port", "70000"], "--port: must be an int in [0, 65535], got 70000"),
    (["--drop", "2"], "--drop: must be in [0, 1], got 2.0"),
    (["--delay", "nan"], "--delay: must be in [0, 1], got nan"),
    (["--delay-s", "-1"], "--delay-s: must be in [0, 10] s, got -1.0"),
    (["--corrupt", "1.5"], "--corrupt: must be in [0, 1], got 1.5"),
    (["--stats-every", "inf"], "--stats-every: must be a finite number of seconds >= 0, got inf"),
    (["--port", "{busy}"], "--host/--port: cannot bind 127.0.0.1:{busy} (Address already in use)"),
])  # fmt: skip
def test_bad_standin_values_are_one_line_errors(argv, message, capsys):
    import socket

    from egait.hw import standin

    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    port = str(busy.getsockname()[1])
    try:
        with pytest.raises(SystemExit) as e:
            standin.main([a.replace("{busy}", port) for a in argv])
    finally:
        busy.close()
    err = capsys.readouterr().err
    assert e.value.code == 2 and "Traceback" not in err
    # the one line, without argparse's usage block
    assert err.strip().splitlines() == ["python -m egait.hw.standin: error: " + message.replace("{busy}", port)]


def test_the_unverified_note_exports_to_a_new_file_never_the_shipped_one(monkeypatch, capsys):
    import shlex

    from egait import policies

    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    monkeypatch.chdir(repo)
    shipped = policies.onnx_path("go1_flat")
    command = run_robot.export_again(shipped)
    assert command == "python examples/export.py egait/policies/go1_flat --out runs/go1_flat.onnx"
    spec = importlib.util.spec_from_file_location("example_export", os.path.join(repo, "examples", "export.py"))
    export_script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(export_script)
    args = export_script.build_parser().parse_args(shlex.split(command)[2:])
    assert os.path.abspath(args.out) != shipped and not os.path.exists(args.out)
    # a plain "export it again" of the shipped policy is refused: its policy.onnx exists
    before = os.stat(shipped).st_mtime_ns
    with pytest.raises(SystemExit) as e:
        export_script.main(["egait/policies/go1_flat"])
    assert e.value.code == 2 and "policy.onnx exists: pass --force" in capsys.readouterr().err
    assert os.stat(shipped).st_mtime_ns == before
    # an export without a policy.npz beside it names the run to export from
    hint = run_robot.export_again("/tmp/elsewhere/x.onnx")
    assert hint.endswith("examples/export.py RUN_DIR --out runs/elsewhere.onnx")


def test_the_standin_without_mujoco_is_one_line(monkeypatch, capsys):
    """A robot computer with numpy and onnxruntime only: the stand-in says what it needs."""
    import sys

    monkeypatch.delitem(sys.modules, "egait.hw.standin", raising=False)
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco fails, as where it is not installed
    with pytest.raises(SystemExit) as e:
        run_robot.main(["--auto-start", "--duration", "0.1", "--no-log"])
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and "Traceback" not in "\n".join(err)
    assert err[-1] == ("run_robot.py: error: --target: the stand-in needs mujoco (pip install mujoco); a real Go1 is "
                       "--target udp")
