"""What every benchmark record says it ran on: the device, the library versions, the commit.

A figure means nothing without the machine and the versions that produced it, so each JSON
under `benchmarks/results/` carries `device` and `versions` (see `record_header`).
"""

from __future__ import annotations

import importlib.metadata
import os
import platform
import subprocess
import sys

# the distributions whose versions decide a result (a missing one records None)
VERSIONED = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "flax", "optax", "numpy", "onnxruntime")

# a copy of the checkout on another machine (whose .git may be stale or absent) names its commit here
COMMIT_ENV = "EGAIT_COMMIT"


def device_name() -> str:
    """The first JAX device in words, e.g. "GPU: NVIDIA H100 80GB HBM3" or "CPU: AMD EPYC (2 cores)"."""
    import jax

    d = jax.devices()[0]
    if d.platform == "cpu":
        try:
            with open("/proc/cpuinfo") as f:
                for line in f:
                    if line.startswith("model name"):
                        return f"CPU: {line.split(':', 1)[1].strip()} ({os.cpu_count()} cores)"
        except OSError:
            pass
        return f"CPU: {platform.processor()}"
    return f"{d.platform.upper()}: {d.device_kind}"


def egait_commit() -> str:
    """$EGAIT_COMMIT where it is set (a copy of the checkout on another machine, whose .git
    may be stale or absent), else the checkout's commit (with "+dirty" when tracked files
    differ from it), else "unknown"."""
    if os.environ.get(COMMIT_ENV):
        return os.environ[COMMIT_ENV]
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    try:
        head = subprocess.run(["git", "-C", root, "rev-parse", "--short=12", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        if head.returncode == 0:
            dirty = subprocess.run(["git", "-C", root, "status", "--porcelain", "--untracked-files=no"],
                                   capture_output=True, text=True, timeout=10).stdout.strip()
            return head.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return "unknown"


def versions() -> dict:
    """{"python": ..., each of VERSIONED: its installed version or None, "egait_commit": ...}."""
    out = {"python": platform.python_version()}
    for name in VERSIONED:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    out["egait_commit"] = egait_commit()
    return out


def record_header(benchmark: str) -> dict:
    """The keys every benchmark JSON starts with: benchmark, device, versions, command."""
    return {"benchmark": benchmark, "device": device_name(), "versions": versions(), "command": " ".join(sys.argv)}


def json_flags(parser) -> None:
    """Adds a benchmark's output flags: `--json PATH` (where to write its record) and `--force`
    (replace a PATH that exists, such as the committed result the script's help names)."""
    parser.add_argument("--json", default=None, help="write the record here (refused where the file exists, "
                                                     "unless --force)")
    parser.add_argument("--force", action="store_true", help="replace a --json file that exists")


def refuse_existing_json(parser, args) -> None:
    """Exits as argparse does (code 2, one line) when `--json` names a file that exists and
    `--force` is not given, before anything runs: a record, once written, is not lost."""
    from egait.cli import refuse_existing

    refuse_existing(parser, args.force, ("--json", args.json))
