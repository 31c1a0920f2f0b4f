"""Plays an exported policy in C MuJoCo (no JAX) and reports how it went.

  python examples/play.py --vx 1.0 --seconds 10 --video out.mp4 --log out.npz   # the shipped go1_flat
  python examples/play.py --policy go1.onnx --vx 0.5 --ramp-to 2.0 --seconds 10 --gait-plot gait
  python examples/play.py --terrain rough_slope --terrain-level 5 --vx 1.0   # on the training terrain's tile
  python examples/play.py --policy runs/anymal/policy.onnx --vx 0.5          # the robot the policy names
  python examples/play.py --viewer                                           # MuJoCo's viewer, keys w/s a/d j/l
  python examples/play.py --agent random --robot anymal_c --actuator anydrive_lstm --viewer   # no policy file

Prints whether the robot fell, the mean achieved speed, the cost of transport (for a robot
that moved) and the gait. The robot is the one the policy's metadata names (Go1 or ANYmal-C);
`--agent zero|random` plays a policy-less agent on `--robot` with `--actuator` instead. A
policy file whose weights do not match the hash written at export is refused, as the
hardware runner refuses it; a run's policy.onnx older than its policy.npz is played with a
warning. Video needs OpenGL; without a display this script picks MUJOCO_GL=egl unless it is
set. The viewer needs a display.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from egait import cli  # noqa: E402

EXPORT_SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "export.py")
MOVES_SPEED = 0.1  # m/s, net planar speed below which the robot did not move: no CoT
STALE_S = 1.0  # s, an export written this much before its policy.npz is stale
VIEWER_SECONDS = 600.0  # s, the default length of a --viewer run


def build_parser() -> argparse.ArgumentParser:
    from egait.actuator import ACTUATORS
    from egait.robots import ROBOTS
    from egait.sim2sim import AGENTS
    from egait.terrain import TERRAINS

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", default=None, help="exported .onnx policy, or a directory holding policy.onnx "
                                                  "(default: the shipped go1_flat)")
    p.add_argument("--agent", default=None, choices=AGENTS,
                   help="play a sanity agent instead of a policy: zero (every action 0: the default pose) or "
                        "random (uniform actions in [-1, 1])")
    p.add_argument("--robot", default=None, choices=sorted(ROBOTS), help="the agent's robot (default go1)")
    p.add_argument("--actuator", default=None, choices=ACTUATORS, help="the agent's actuator model (default pd)")
    p.add_argument("--vx", type=cli.number(), default=1.0, help="forward command (m/s, default 1.0)")
    p.add_argument("--vy", type=cli.number(), default=0.0, help="lateral command (m/s, default 0)")
    p.add_argument("--yaw", type=cli.number(), default=0.0, help="yaw-rate command (rad/s, default 0)")
    p.add_argument("--ramp-to", type=cli.number(), default=None,
                   help="ramp v_x linearly from --vx to this over the run")
    p.add_argument("--seconds", type=cli.number(0.0, above=True), default=None,
                   help=f"default 10 ({VIEWER_SECONDS:g} with --viewer)")
    p.add_argument("--settle", type=cli.number(0.0), default=0.0, help="hold the default pose this long first (s)")
    p.add_argument("--viewer", action="store_true",
                   help="watch in MuJoCo's interactive viewer, commands from the keys (w/s v_x, a/d v_y, j/l yaw, "
                        "space zero), until the window closes")
    p.add_argument("--video", default=None, help="write an .mp4 from the tracking camera")
    p.add_argument("--fps", type=int, default=25, choices=(1, 2, 5, 10, 25, 50), help="video frame rate")
    p.add_argument("--log", default=None, help="write the run log as .npz")
    p.add_argument("--gait-plot", default=None, help="write a gait diagram (PNG + SVG) to this path")
    p.add_argument("--no-stop", action="store_true", help="keep simulating after a fall")
    p.add_argument("--terrain", default="flat", choices=sorted(TERRAINS),
                   help="the ground: the env's terrain map, the height field it trains on (default flat)")
    p.add_argument("--terrain-level", type=int, default=0,
                   help="start at the centre of the tile of this level (row, difficulty) ...")
    p.add_argument("--terrain-col", type=int, default=0, help="... and this column (terrain type)")
    p.add_argument("--terrain-seed", type=int, default=0, help="the map's seed (EnvConfig.terrain_seed)")
    return p


def load_policy(p: argparse.ArgumentParser, path: str | None):
    """The exported policy that --policy names (a .onnx, or a directory holding policy.onnx),
    its weights checked against the hash written at export by the runner's own check; a path
    that is not one, or a file changed since its export, is a --policy error. Warns when the
    export is older than the policy.npz beside it."""
    from egait import policies
    from egait.hw.onnx_policy import open_policy
    from egait.hw.policy_file import PolicyFileError, unverified_text, verify_hashes

    if path is None:
        path = policies.onnx_path("go1_flat")
    if not os.path.exists(path):
        cli.fail(p, "--policy", f"{path} does not exist")
    export_first = f"export it first: {cli.command('python', cli.typed_path(EXPORT_SCRIPT), path)}"
    if os.path.isdir(path):
        if not os.path.isfile(os.path.join(path, "policy.onnx")):
            cli.fail(p, "--policy", f"{path} holds no policy.onnx; {export_first}")
        path = os.path.join(path, "policy.onnx")
    if path.endswith(".npz"):
        cli.fail(p, "--policy", f"{path} is a JAX policy and play runs an exported .onnx; {export_first}")
    try:
        policy = open_policy(path)  # the runner's reader: the file, its JSON, its typed metadata
        verified = verify_hashes(policy.model, policy.metadata, path)
    except PolicyFileError as e:
        cli.fail(p, "--policy", str(e.at(path)))
    if not verified:
        print(f"note: {unverified_text(path, policy.metadata)}")
    stale_warning(path)
    return policy


def stale_warning(onnx_path: str) -> None:
    """Prints a warning when the policy.npz beside `onnx_path` was written after it (the run
    trained on after the export)."""
    npz = os.path.join(os.path.dirname(onnx_path), "policy.npz")
    if os.path.isfile(npz) and os.path.getmtime(npz) > os.path.getmtime(onnx_path) + STALE_S:
        again = cli.command("python", cli.typed_path(EXPORT_SCRIPT), os.path.dirname(onnx_path) or ".", "--force")
        print(f"warning: {onnx_path} is older than {npz} (the run trained on after the export): this plays the "
              f"older policy; export it again to play the latest: {again}", flush=True)


def check_args(p: argparse.ArgumentParser, args: argparse.Namespace):
    """The combinations argparse cannot check; returns the terrain tile (or None)."""
    from egait.actuator import check_actuator_robot

    if args.agent is not None and args.policy is not None:
        cli.fail(p, "--agent", "not with --policy (an agent plays without a policy file)")
    for flag in ("--robot", "--actuator"):
        if args.agent is None and getattr(args, flag[2:]) is not None:
            cli.fail(p, flag, "only with --agent (a policy's metadata names its robot and actuator)")
    if args.agent is not None:
        try:
            check_actuator_robot(args.actuator or "pd", args.robot or "go1", "--actuator")
        except ValueError as e:
            cli.fail(p, "--actuator", str(e).removeprefix("--actuator "))
    if args.viewer:
        from egait.viewer import display_problem

        if args.video:
            cli.fail(p, "--viewer", "not with --video (one renders on screen, the other to a file: run them apart)")
        if args.ramp_to is not None:
            cli.fail(p, "--ramp-to", "not with --viewer (the keys set the command there)")
        problem = display_problem()
        if problem:
            cli.fail(p, "--viewer", problem)
    for flag, path in (("--video", args.video), ("--log", args.log), ("--gait-plot", args.gait_plot)):
        if path is not None:
            cli.output_path(p, flag, path)
    if args.terrain == "flat":
        return None
    from egait.terrain import get_terrain

    tc = get_terrain(args.terrain)
    if not 0 <= args.terrain_level < tc.num_rows:
        cli.fail(p, "--terrain-level", f"must be in [0, {tc.num_rows}), got {args.terrain_level}")
    if not 0 <= args.terrain_col < tc.num_cols:
        cli.fail(p, "--terrain-col", f"must be in [0, {tc.num_cols}), got {args.terrain_col}")
    if args.terrain_seed < 0:
        cli.fail(p, "--terrain-seed", f"must be >= 0, got {args.terrain_seed}")
    return args.terrain_level, args.terrain_col


def video_progress(path: str, seconds: float, dt: float, clock=time.monotonic):
    """A `Sim2Sim.run` step callback that prints a line at every tenth of a video's run:
    `video out.mp4: 30 % (3.0 of 10.0 s simulated, 12 s so far)`."""
    steps, start, shown = max(1, round(seconds / dt)), clock(), [0]

    def on_step(k: int, sim) -> bool:
        tenth = (k + 1) * 10 // steps
        if tenth > shown[0]:
            shown[0] = tenth
            print(f"video {path}: {10 * tenth} % ({(k + 1) * dt:.1f} of {seconds:.1f} s simulated, "
                  f"{clock() - start:.0f} s so far)", flush=True)
        return True

    return on_step


def report(log, args, tile, policy_name: str) -> list[str]:
    """The lines printed after a run (a SimLog)."""
    import numpy as np

    from egait import gait, metrics

    vx = log.base_lin_vel_body[:, 0]
    # an agent reads no command: saying what was commanded would suggest it followed one
    commanded = (lambda c: "no command: the agent ignores it") if args.agent else (  # noqa: E731
        lambda c: f"commanded {c.mean():+.3f}")
    speed = np.linalg.norm(log.base_lin_vel_world[:, :2], axis=1)
    lines = []
    if tile is not None:
        lines.append(f"terrain: {args.terrain}, tile level {tile[0]} column {tile[1]} (seed {args.terrain_seed})")
    fell = f"yes, at {log.fall_time:.2f} s" if log.fell else "no"
    lines += [f"fell: {fell}  ({len(log) * log.dt:.2f} s simulated)",
              f"mean achieved v_x: {vx.mean():+.3f} m/s ({commanded(log.command[:, 0])})",
              f"mean yaw rate: {log.base_ang_vel_world[:, 2].mean():+.3f} rad/s ({commanded(log.command[:, 2])})"]
    power = f"mean power: {log.power.mean():.1f} W"
    # the net planar speed (start to end): a robot that stands, or flails in place, jitters at a
    # mean |v| that gives a CoT of power over jitter
    net = float(np.linalg.norm(log.base_pos[-1, :2] - log.base_pos[0, :2])) / max(len(log) * log.dt, 1e-9)
    if net >= MOVES_SPEED:
        lines.append(f"{power}, CoT: {metrics.cost_of_transport(log.power, speed):.1f} J/m")
    else:
        hint = "" if args.agent else "; a pipeline-check policy such as cpu-smoke's stands"
        lines.append(f"{power}; no CoT: {policy_name} did not move (net speed {net:.2f} m/s < {MOVES_SPEED} m/s"
                     f"{hint})")
    g = gait.classify(log.contacts, log.dt)
    lines.append(f"gait: {g.label} ({g.reason})")
    return lines


def main(argv=None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    tile = check_args(p, args)
    if args.video and not os.environ.get("DISPLAY"):
        os.environ.setdefault("MUJOCO_GL", "egl")  # must be set before mujoco is imported
    seconds = args.seconds or (VIEWER_SECONDS if args.viewer else 10.0)

    import numpy as np

    from egait import gait, sim2sim
    from egait.hw.policy_file import PolicyFileError
    from egait.robots import get_robot

    if args.agent is not None:
        policy = sim2sim.make_agent(args.agent, get_robot(args.robot or "go1"), args.actuator or "pd")
        name = f"the {args.agent} agent"
    else:
        policy = load_policy(p, args.policy)
        name = "the robot"
    try:
        sim = sim2sim.Sim2Sim(policy, terrain=args.terrain, terrain_seed=args.terrain_seed, tile=tile)
    except (PolicyFileError, sim2sim.UnplayablePolicy) as e:
        cli.fail(p, "--policy", str(e))
    print(f"{sim.robot.name} ({sim.actuator} actuator) on {args.terrain}, {name if args.agent else policy.path}",
          flush=True)
    if args.ramp_to is not None:
        command = sim2sim.ramp(args.vx, args.ramp_to, seconds, yaw_rate=args.yaw, vy=args.vy)
    else:
        command = np.array([args.vx, args.vy, args.yaw])
    if args.viewer:
        from egait import viewer

        step, limit = viewer.runner_key_settings()
        print(viewer.KEY_HELP, flush=True)
        try:
            log = viewer.launch(sim, viewer.KeyCommands((args.vx, args.vy, args.yaw), step, limit), seconds,
                                settle_s=args.settle)
        except RuntimeError as e:
            cli.fail(p, "--viewer", str(e))
    else:
        t0 = time.monotonic()
        on_step = video_progress(args.video, seconds, sim.control_dt) if args.video else None
        log = sim.run(command, seconds, settle_s=args.settle, stop_on_fall=not args.no_stop, video=args.video,
                      video_fps=args.fps, on_step=on_step)
    for line in report(log, args, tile, name):
        print(line)
    if args.log:
        print("log:", log.save(args.log))
    if args.video:
        cut = (f"; the run stopped at the fall ({log.fall_time:.1f} s of {seconds:g}), --no-stop renders it all"
               if log.fell and not args.no_stop else "")
        print(f"video: {args.video} ({len(log) * log.dt:.1f} s, rendered in {time.monotonic() - t0:.0f} s{cut})")
    if args.gait_plot:
        from egait import plots

        timeline = gait.gait_over_time(log.contacts, log.dt, window_s=2.0)
        print("gait plot:", *plots.plot_gait_diagram(log.contacts, log.dt, args.gait_plot, log.command[:, 0], timeline))
    return 0


if __name__ == "__main__":
    sys.exit(main())
