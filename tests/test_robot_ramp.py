"""The paper's real-robot experiment end to end: the command's acceleration limit, the --ramp
profile, the stand-in's ground truth and examples/robot_report.py (gait, power, CoT)."""

import importlib.util
import json
import os
import shlex
import subprocess
import sys

import numpy as np
import pytest

from egait import gait
from egait.hw.command_shaping import CommandShaping, SpeedRamp, limit_change
from egait.hw.operator import OperatorInput
from egait.hw.phases import Phase
from egait.hw.ticklog import GROUND_TRUTH_DTYPE, TickLog, ground_truth_of, ground_truth_path, log_dtype, read_log
from egait.robots import GO1

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DT = 0.02


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, os.path.join(REPO, "examples", f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


robot_report = _load("robot_report")
run_robot = _load("run_robot")


class Keys:
    """A key source that hands out scripted keys, one string per poll."""

    def __init__(self, *presses: str):
        self.presses = list(presses)

    def keys(self) -> str:
        return self.presses.pop(0) if self.presses else ""


PAPER_SHAPING, PAPER_RAMP = CommandShaping(), SpeedRamp()


def operator(source: str, keyboard=None, command=(0.0, 0.0, 0.0), shaping=PAPER_SHAPING,
             ramp=PAPER_RAMP) -> OperatorInput:
    return OperatorInput(source, command, (2.0, 0.6, 1.0), (0.1, 0.1, 0.1), "R2", ("L1", "select"), keyboard,
                         shaping, DT, ramp)  # fmt: skip


def ramp_closed_form(t, v_max: float, accel: float, hold_s: float, rest_s: float) -> np.ndarray:
    """v_x of the paper's profile at time t (s): rest, up at accel, hold, down at accel, rest."""
    t = np.asarray(t, float)
    t_up = v_max / accel
    t_down = rest_s + t_up + hold_s
    return np.clip(np.minimum(accel * (t - rest_s), v_max - accel * (t - t_down)), 0.0, v_max)


# the acceleration limit


def test_limit_change_moves_each_component_by_at_most_its_step():
    out = limit_change([0.0, 0.5, -0.2], [1.0, 0.45, 0.3], [0.01, 0.01, 0.02])
    np.testing.assert_allclose(out, [0.01, 0.49, -0.18], atol=1e-7)
    # within reach: lands on the request exactly
    np.testing.assert_array_equal(limit_change([0.995, 0, 0], [1.0, 0, 0], [0.01, 0.01, 0.02]),
                                  np.float32([1.0, 0, 0]))
    np.testing.assert_allclose(CommandShaping(accel=0.5, yaw_accel=2.0).max_step(DT), [0.01, 0.01, 0.04])


def test_a_key_press_is_a_ramp_at_the_set_acceleration_from_zero():
    """5 presses of w ask for 0.5 m/s at once; the policy gets 0.01 m/s more per tick (0.5 m/s²
    at 50 Hz), and l (ω_z −0.1 rad/s) ramps at its own limit, 1 rad/s² (0.02 per tick)."""
    op = operator("keyboard", Keys("wwwwwl"))
    assert op.command.tolist() == [0, 0, 0]  # nothing until the policy takes over
    got = []
    for _ in range(60):
        op.poll(None)
        got.append(op.advance().copy())
    got = np.array(got)
    k = np.arange(1, 61)
    np.testing.assert_allclose(op.requested, [0.5, 0.0, -0.1], atol=1e-6)
    np.testing.assert_allclose(got[:, 0], np.minimum(0.01 * k, 0.5), atol=1e-5)
    np.testing.assert_allclose(got[:, 2], np.maximum(-0.02 * k, -0.1), atol=1e-6)
    op.reset()  # a fault reset: the next start ramps from rest again
    assert op.command.tolist() == [0, 0, 0] and op.requested.tolist() == [0, 0, 0]


def test_a_flags_command_ramps_up_from_standing():
    op = operator("flags", command=(1.0, 0.0, 0.5), shaping=CommandShaping(accel=1.0, yaw_accel=0.5))
    cmds = np.array([op.advance().copy() for _ in range(100)])
    k = np.arange(1, 101)
    np.testing.assert_allclose(cmds[:, 0], np.minimum(0.02 * k, 1.0), atol=1e-5)
    np.testing.assert_allclose(cmds[:, 2], np.minimum(0.01 * k, 0.5), atol=1e-5)


def test_the_ramp_through_the_limit_is_the_papers_profile_and_then_stops():
    r, accel = SpeedRamp(v_max=2.5, hold_s=2.0, rest_s=1.0), 0.5
    op = operator("ramp", shaping=CommandShaping(accel=accel), ramp=r)
    vx = []
    while "stop" not in op.poll(None):
        vx.append(float(op.advance()[0]))
        assert len(vx) < 2000
    assert len(vx) == round(r.duration_s(accel) / DT) == 700  # 1 + 5 + 2 + 5 + 1 s
    t = np.arange(len(vx)) * DT
    # the policy gets each tick's new command, one tick's change ahead of the continuous profile
    np.testing.assert_allclose(vx, ramp_closed_form(t + DT, 2.5, accel, 2.0, 1.0), atol=1e-4)
    assert max(vx) == pytest.approx(2.5) and vx[-1] == 0.0
    assert np.max(np.abs(np.diff(vx))) <= accel * DT + 1e-6
    assert operator("flags").ramp_done() is False


@pytest.mark.parametrize("make, message", [
    (lambda: CommandShaping(accel=0.0), "CommandShaping.accel must be in (0, 10] m/s², got 0.0"),
    (lambda: CommandShaping(yaw_accel=float("nan")), "CommandShaping.yaw_accel must be in (0, 20] rad/s²"),
    (lambda: SpeedRamp(v_max=5.0), "SpeedRamp.v_max must be in (0, 4] m/s, got 5.0"),
    (lambda: SpeedRamp(hold_s=-1), "SpeedRamp.hold_s must be in [0, 600] s, got -1"),
])  # fmt: skip
def test_bad_shaping_and_ramp_values_name_the_field(make, message):
    with pytest.raises(ValueError) as e:
        make()
    assert str(e.value).startswith(message)


@pytest.mark.parametrize("argv, message", [
    (["--accel", "0"], "--accel: must be in (0, 10] m/s², got 0.0"),
    (["--yaw-accel", "-1"], "--yaw-accel: must be in (0, 20] rad/s²"),
    (["--ramp", "--ramp-vmax", "9"], "--ramp-vmax: must be in (0, 4] m/s, got 9.0"),
    (["--ramp", "--ramp-hold", "nan"], "--ramp-hold: must be in [0, 600] s"),
    (["--ramp", "--commands", "keyboard"], "--ramp: the ramp is the command; leave out --commands keyboard"),
    (["--ramp", "--vx", "0.5"], "--ramp: the ramp is the command; leave out --vx/--vy/--wz"),
])  # fmt: skip
def test_bad_ramp_flags_are_one_line_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        run_robot.main(argv + ["--no-log"])
    out, err = capsys.readouterr()
    assert e.value.code == 2 and out == "" and "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith(f"run_robot.py: error: {message}"), err


# the report on a hand-made log


def test_ground_truth_joins_on_the_tick():
    rec = np.zeros(4, log_dtype(3))
    rec["tick"] = [30, 10, 99, 20]
    rec["q"] = 0.0
    rec["q"][3] = np.nan  # a record with no state
    truth = np.zeros(3, GROUND_TRUTH_DTYPE)
    truth["tick"] = [20, 10, 30]
    truth["base_lin_vel"] = [[2, 0, 0], [1, 0, 0], [3, 0, 0]]
    v = ground_truth_of(rec, truth)
    np.testing.assert_array_equal(v[:3, 0], [3, 1, np.nan])
    assert np.isnan(v[3]).all()
    assert ground_truth_path("runs/robot/a.npy") == "runs/robot/a.standin.npy"


def write_log(path: str, n: int, robot_ip: str, stance_force: int, swing_force: int, vx: float = 1.0,
              truth_velocity=None) -> np.ndarray:
    """A runner log of `n` policy ticks of an ideal trot (0.5 s strides, duty 0.5) at command
    v_x `vx`, every joint at τ 2 N·m and |q̇| 1.5 rad/s: Σ|τ·q̇| = 36 W exactly; with
    `truth_velocity`, the stand-in's ground truth beside it. Returns the contacts."""
    contacts = gait.synthetic_contacts([0.0, 0.5, 0.5, 0.0], 0.5, 0.5, n * DT, DT)
    rec = np.zeros(n + 5, log_dtype(3))
    rec["phase"][:n], rec["phase"][n:] = Phase.POLICY, Phase.EXIT
    rec["t"] = 3.0 + np.arange(n + 5) * DT
    rec["tick"] = 1000 + 20000 * np.arange(n + 5)
    rec["command"][:n] = [vx, 0.0, 0.0]
    rec["q"] = 0.0
    rec["tau_est"] = 2.0
    rec["dq"] = np.where(np.arange(12) % 2, 1.5, -1.5)
    rec["quat"] = [1, 0, 0, 0]
    rec["foot_force"][:n] = np.where(contacts, stance_force, swing_force)
    log = TickLog(path, rec.dtype, {"config": {"robot_ip": robot_ip}, "policy": {"control_dt": DT, "robot": "go1"}})
    for r in rec:
        log.write(r)
    log.close()
    if truth_velocity is not None:
        truth = np.zeros(n + 5, GROUND_TRUTH_DTYPE)
        truth["tick"] = rec["tick"][::-1]  # any order: joined on the tick
        truth["base_lin_vel"] = truth_velocity
        tl = TickLog(ground_truth_path(path), GROUND_TRUTH_DTYPE, {"mass_kg": 10.0})
        for r in truth:
            tl.write(r)
        tl.close()
    return contacts


def test_report_numbers_on_a_standin_log_with_known_power_and_cot(tmp_path, capsys):
    log = str(tmp_path / "run.npy")
    n = 400
    contacts = write_log(log, n, "127.0.0.1", stance_force=40, swing_force=0, vx=1.0, truth_velocity=(0.3, 0.4, 0.1))
    assert robot_report.main([log]) == 0
    out = json.loads((tmp_path / "run.report.json").read_text())
    assert os.path.getsize(tmp_path / "run.report.png") > 10_000
    mg = 10.0 * 9.81  # the stand-in's mass from its ground truth
    assert (out["target"], out["mass_kg"], out["contact_threshold"], out["ticks"]) == ("standin", 10.0, 1.0, n)
    np.testing.assert_allclose(out["series"]["power"], 36.0, rtol=1e-6)
    np.testing.assert_allclose(out["series"]["true_speed"], 0.5, rtol=1e-6)  # |(0.3, 0.4)|: horizontal
    assert out["total"]["energy_j"] == pytest.approx(36.0 * n * DT, rel=1e-6)
    assert out["total"]["distance_command_m"] == pytest.approx(1.0 * n * DT, rel=1e-6)
    assert out["total"]["distance_true_m"] == pytest.approx(0.5 * n * DT, rel=1e-6)
    assert out["total"]["cot_command"] == pytest.approx(36.0 / (mg * 1.0), rel=1e-6)
    assert out["total"]["cot_true"] == pytest.approx(36.0 / (mg * 0.5), rel=1e-6)
    assert {w["label"] for w in out["windows"]} == {"trot"}
    assert [(s["label"], s["t_start"], s["t_end"]) for s in out["segments"]] == [("trot", 0.0, n * DT)]
    assert out["segments"][0]["cot_true"] == pytest.approx(36.0 / (mg * 0.5), rel=1e-6)
    assert out["stance_fraction"] == pytest.approx(contacts.mean(axis=0).tolist())  # 40 N > 1 N: stance
    # an existing output is refused, one line, unless --force
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        robot_report.main([log])
    assert e.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"robot_report.py: error: --out: {log[:-4]}.report.png exists; pass --force to replace it, or --out elsewhere")
    assert robot_report.main([log, "--force", "--mass", "20"]) == 0
    assert json.loads((tmp_path / "run.report.json").read_text())["total"]["cot_command"] == pytest.approx(
        36.0 / (20 * 9.81), rel=1e-6)


def test_report_of_a_robot_log_thresholds_raw_forces_and_has_no_true_speed(tmp_path):
    """A real Go1's raw foot forces (swing ~30, stance ~400): stance above 200 by default; no
    ground truth, so CoT by the commanded speed only, with the Go1's nominal mass; below
    --min-speed no CoT."""
    log = str(tmp_path / "robot.npy")
    stance = write_log(log, 300, "192.168.123.10", stance_force=400, swing_force=30, vx=0.05)
    records, meta = read_log(log)
    nums, contacts = robot_report.report_numbers(records, meta, None, robot_report.GO1_CONTACT_RAW,
                                                 GO1.nominal_mass)
    np.testing.assert_array_equal(contacts, stance)  # 400 > 200 > 30
    assert not robot_report.on_standin(meta)
    assert {w["label"] for w in nums["windows"]} == {"trot"}
    assert nums["total"]["cot_command"] is None and nums["total"]["cot_true"] is None  # 0.05 < 0.1 m/s
    assert nums["series"]["true_speed"] is None
    slow, _ = robot_report.report_numbers(records, meta, None, 200.0, GO1.nominal_mass, min_speed=0.01)
    assert slow["total"]["cot_command"] == pytest.approx(36.0 / (GO1.nominal_mass * 9.81 * 0.05), rel=1e-5)


def test_the_report_imports_no_jax_mujoco_or_onnxruntime(tmp_path):
    log = str(tmp_path / "run.npy")
    write_log(log, 200, "127.0.0.1", 40, 0)
    # a module set to None in sys.modules cannot be imported: any import of it raises
    code = ("import runpy, sys\n"
            "for m in ('jax', 'jaxlib', 'mujoco', 'onnxruntime', 'flax', 'optax'): sys.modules[m] = None\n"
            f"sys.argv = ['robot_report.py', {log!r}]\n"
            "try:\n"
            f"    runpy.run_path({os.path.join(REPO, 'examples', 'robot_report.py')!r}, run_name='__main__')\n"
            "except SystemExit as e:\n"
            "    sys.exit(e.code)\n")  # fmt: skip
    env = {**os.environ, "PYTHONPATH": REPO}
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert os.path.exists(tmp_path / "run.report.json")


# the runner's ramp on the stand-in


def ramp_run(tmp_path, policy: str, accel: float, v_max: float, hold_s: float, rest_s: float):
    """run_robot.py --ramp on the stand-in; returns (log path, printed output)."""
    log = str(tmp_path / "ramp.npy")
    argv = ["--policy", policy, "--auto-start", "--ramp", "--accel", str(accel), "--ramp-vmax", str(v_max),
            "--ramp-hold", str(hold_s), "--ramp-rest", str(rest_s), "--hold", "0.1", "--exit-damping", "0.3",
            "--log", log]  # fmt: skip
    assert run_robot.main(argv) == 0
    return log


def test_a_fast_ramp_on_the_standin_ends_in_damping_and_reports(tmp_path, capsys):
    """The shipped policy under a ramp at 2.5 m/s² to 1.5 m/s: the logged command is the
    profile, the run ends by the ramp and damps, every policy tick has its ground truth, and
    the report's numbers are those of the log."""
    from egait import policies

    accel, v_max, hold_s, rest_s = 2.5, 1.5, 1.0, 0.5
    log = ramp_run(tmp_path, policies.onnx_path("go1_flat"), accel, v_max, hold_s, rest_s)
    out = capsys.readouterr().out
    assert "ended by ramp done" in out and "faults none" in out, out
    records, meta = read_log(log)
    pol = records[records["phase"] == Phase.POLICY]
    assert records["phase"][-1] == Phase.EXIT and meta["summary"]["exit_ticks"] > 0
    duration = SpeedRamp(v_max, hold_s, rest_s).duration_s(accel)
    assert abs(len(pol) - round(duration / DT)) <= 1
    t = np.arange(len(pol)) * DT
    np.testing.assert_allclose(pol["command"][:, 0], ramp_closed_form(t + DT, v_max, accel, hold_s, rest_s), atol=1e-4)
    assert np.all(pol["command"][:, 1:] == 0)
    truth, _ = read_log(ground_truth_path(log))
    v = ground_truth_of(pol, truth)
    assert np.isfinite(v).all()
    assert robot_report.main([log]) == 0
    rep = json.loads(open(log[:-4] + ".report.json").read())
    area = v_max * v_max / accel + v_max * hold_s  # ∫ v̂_x dt of the profile
    assert rep["total"]["distance_command_m"] == pytest.approx(area, abs=v_max * DT)
    power = np.sum(np.abs(pol["tau_est"].astype(float) * pol["dq"]), axis=1)
    mg = rep["mass_kg"] * 9.81
    assert rep["total"]["cot_command"] == pytest.approx(power.mean() / (mg * np.abs(pol["command"][:, 0]).mean()),
                                                        rel=1e-5)
    assert rep["total"]["distance_true_m"] > 0.5 * area  # it walked
    assert rep["segments"][-1]["command_vx_min"] == 0.0


PERIODIC = (gait.FOUR_BEAT_WALK, gait.TWO_BEAT_WALK, gait.TROT, gait.FLY_TROT)


@pytest.mark.slow
def test_the_papers_ramp_on_the_standin_shows_the_gait_transition(tmp_path):
    """Fig. 2: v̂_x 0 → 2.5 m/s at 0.5 m/s². Along the way up the diagram shows walking first,
    then trotting, then fly trotting at the top (as the α 1.0 policy does in simulation).
    The shipped policy is the sweep's α 1.0."""
    from egait import policies

    log = ramp_run(tmp_path, policies.onnx_path("go1_flat"), 0.5, 2.5, 2.0, 1.0)
    assert robot_report.main([log]) == 0
    rep = json.loads(open(log[:-4] + ".report.json").read())
    top = 1.0 + 2.5 / 0.5 + 2.0  # the ramp up and the hold: the return is not asked about
    labels = [s["label"] for s in rep["segments"] if s["t_start"] < top and s["label"] in PERIODIC]
    assert labels, rep["segments"]
    order = [PERIODIC.index(x) for x in labels]
    assert order == sorted(order), labels  # walk, then trot, then fly trot
    assert labels[0] in (gait.FOUR_BEAT_WALK, gait.TWO_BEAT_WALK) and labels[-1] == gait.FLY_TROT, labels
    assert rep["total"]["distance_true_m"] > 0.8 * rep["total"]["distance_command_m"]


def test_the_readme_ramp_and_report_commands_parse():
    """The README's commands that record the ramp on a robot and report it are the scripts' own."""
    text = open(os.path.join(REPO, "README.md")).read()
    found = set()
    for line in text.splitlines():
        for script, module in (("run_robot.py", run_robot), ("robot_report.py", robot_report)):
            wanted = "--ramp" in line or script == "robot_report.py"
            if line.startswith("python ") and f"{script} " in line and wanted:
                argv = shlex.split(line.split("#")[0])[2:]
                module.build_parser().parse_args(argv)
                found.add(script)
    assert found == {"run_robot.py", "robot_report.py"}



def test_an_estop_mid_ramp_damps_at_once_and_the_ramp_does_not_go_on(tmp_path):
    """x during the ramp: from the next tick on FAULT (damping), no policy tick follows, and
    the ramp's clock stops with the policy, so the run waits in damping for the operator."""
    import io
    import threading

    from egait import policies
    from egait.hw.operator import Keyboard
    from egait.hw.runner import Runner, RunnerConfig
    from egait.hw.safety import SafetyConfig
    from egait.hw.standin import Standin, StandinConfig

    log = str(tmp_path / "estop.npy")
    with Standin(StandinConfig(port=0)) as s:
        cfg = RunnerConfig(robot_port=s.port, local_ip="127.0.0.1", auto_start=True, hold_s=0.1, log_path=log,
                           command_source="ramp", command_shaping=CommandShaping(accel=2.5),
                           speed_ramp=SpeedRamp(v_max=1.5, hold_s=1.0, rest_s=0.2),
                           safety=SafetyConfig(exit_damping_s=0.2))  # fmt: skip
        runner = None

        def on_phase(old, new):
            if new == Phase.POLICY:
                threading.Timer(0.5, runner.estop).start()

        runner = Runner(policies.onnx_path("go1_flat"), cfg, keyboard=Keyboard(io.StringIO()), on_phase=on_phase)
        report = runner.run(4.0)  # the ramp alone would end it after 2.6 s of policy
    assert report.stop_reason == "duration" and report.faults == ["ESTOP"], report
    records, _ = read_log(log)
    phases = records["phase"]
    first_fault = int(np.argmax(phases == Phase.FAULT))
    assert not (phases[first_fault:] == Phase.POLICY).any()
    t_estop = report.fault_events[0][0]
    assert records["t"][first_fault] - t_estop <= 1.5 * DT  # the next tick
    assert 0.3 < (phases == Phase.POLICY).sum() * DT < 0.8
