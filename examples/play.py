"""Plays an exported policy in C MuJoCo (no JAX) and reports how it went.

  python examples/play.py --vx 1.0 --seconds 10 --video out.mp4 --log out.npz   # the shipped go1_flat
  python examples/play.py --policy go1.onnx --vx 0.5 --ramp-to 2.0 --seconds 10 --gait-plot gait
  python examples/play.py --terrain rough_slope --terrain-level 5 --vx 1.0   # on the training terrain's tile

Prints whether the robot fell, the mean achieved speed, the cost of transport and the gait.
Video needs OpenGL; without a display this script picks MUJOCO_GL=egl unless it is set.
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from egait import cli  # noqa: E402

EXPORT_SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "export.py")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", default=None, help="exported .onnx policy, or a directory holding policy.onnx "
                                                  "(default: the shipped go1_flat)")
    p.add_argument("--vx", type=cli.number(), default=1.0, help="forward command (m/s)")
    p.add_argument("--vy", type=cli.number(), default=0.0, help="lateral command (m/s)")
    p.add_argument("--yaw", type=cli.number(), default=0.0, help="yaw-rate command (rad/s)")
    p.add_argument("--ramp-to", type=cli.number(), default=None,
                   help="ramp v_x linearly from --vx to this over the run")
    p.add_argument("--seconds", type=cli.number(0.0, above=True), default=10.0)
    p.add_argument("--settle", type=cli.number(0.0), default=0.0, help="hold the default pose this long first (s)")
    p.add_argument("--video", default=None, help="write an .mp4 from the tracking camera")
    p.add_argument("--fps", type=int, default=25, choices=(1, 2, 5, 10, 25, 50), help="video frame rate")
    p.add_argument("--log", default=None, help="write the run log as .npz")
    p.add_argument("--gait-plot", default=None, help="write a gait diagram (PNG + SVG) to this path")
    p.add_argument("--no-stop", action="store_true", help="keep simulating after a fall")
    from egait.terrain import TERRAINS

    p.add_argument("--terrain", default="flat", choices=sorted(TERRAINS),
                   help="the ground: the env's terrain map, the height field it trains on (default flat)")
    p.add_argument("--terrain-level", type=int, default=0,
                   help="start at the centre of the tile of this level (row, difficulty) ...")
    p.add_argument("--terrain-col", type=int, default=0, help="... and this column (terrain type)")
    p.add_argument("--terrain-seed", type=int, default=0, help="the map's seed (EnvConfig.terrain_seed)")
    return p


def load_policy(p: argparse.ArgumentParser, path: str | None):
    """The exported policy that --policy names (a .onnx, or a directory holding policy.onnx);
    a path that is not one is a --policy error."""
    from egait import export, policies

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
        return export.load(path)
    except Exception as e:  # onnxruntime's own errors (protobuf parsing, ...) have no common base class
        reason = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        cli.fail(p, "--policy", f"{path} is not an exported egait policy (.onnx): {reason}")


def main(argv=None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    for flag, path in (("--video", args.video), ("--log", args.log), ("--gait-plot", args.gait_plot)):
        if path is not None:
            cli.output_path(p, flag, path)
    if args.video and not os.environ.get("DISPLAY"):
        os.environ.setdefault("MUJOCO_GL", "egl")  # must be set before mujoco is imported
    tile = None
    if args.terrain != "flat":
        from egait.terrain import get_terrain

        tc = get_terrain(args.terrain)
        if not 0 <= args.terrain_level < tc.num_rows:
            cli.fail(p, "--terrain-level", f"must be in [0, {tc.num_rows}), got {args.terrain_level}")
        if not 0 <= args.terrain_col < tc.num_cols:
            cli.fail(p, "--terrain-col", f"must be in [0, {tc.num_cols}), got {args.terrain_col}")
        if args.terrain_seed < 0:
            cli.fail(p, "--terrain-seed", f"must be >= 0, got {args.terrain_seed}")
        tile = (args.terrain_level, args.terrain_col)
    policy = load_policy(p, args.policy)

    import numpy as np

    from egait import gait, metrics, sim2sim

    if args.ramp_to is not None:
        command = sim2sim.ramp(args.vx, args.ramp_to, args.seconds, yaw_rate=args.yaw, vy=args.vy)
    else:
        command = np.array([args.vx, args.vy, args.yaw])
    log = sim2sim.run_policy(
        policy,
        command,
        args.seconds,
        settle_s=args.settle,
        stop_on_fall=not args.no_stop,
        video=args.video,
        video_fps=args.fps,
        terrain=args.terrain,
        terrain_seed=args.terrain_seed,
        tile=tile,
    )

    vx = log.base_lin_vel_body[:, 0]
    speed = np.linalg.norm(log.base_lin_vel_world[:, :2], axis=1)
    fell = f"yes, at {log.fall_time:.2f} s" if log.fell else "no"
    if tile is not None:
        print(f"terrain: {args.terrain}, tile level {tile[0]} column {tile[1]} (seed {args.terrain_seed})")
    print(f"fell: {fell}  ({len(log) * log.dt:.2f} s simulated)")
    print(f"mean achieved v_x: {vx.mean():+.3f} m/s (commanded {log.command[:, 0].mean():+.3f})")
    print(
        f"mean yaw rate: {log.base_ang_vel_world[:, 2].mean():+.3f} rad/s (commanded {log.command[:, 2].mean():+.3f})"
    )
    print(f"mean power: {log.power.mean():.1f} W, CoT: {metrics.cost_of_transport(log.power, speed):.1f} J/m")
    g = gait.classify(log.contacts, log.dt)
    print(f"gait: {g.label} ({g.reason})")
    if args.log:
        print("log:", log.save(args.log))
    if args.video:
        print("video:", args.video)
    if args.gait_plot:
        from egait import plots

        timeline = gait.gait_over_time(log.contacts, log.dt, window_s=2.0)
        print("gait plot:", *plots.plot_gait_diagram(log.contacts, log.dt, args.gait_plot, log.command[:, 0], timeline))
    return 0


if __name__ == "__main__":
    sys.exit(main())
