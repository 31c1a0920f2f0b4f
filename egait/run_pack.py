"""A run directory in a few files: what resumes it on another machine.

    PACK_DIR/
      config.json       the run's config.json (the experiment)
      <policy>.zip      per policy: its train_state.npz and metrics.jsonl (≈ 5 MB for go1-flat;
                        `policy.zip` for a run of one policy, whose directory is the run's)

`pack(RUN_DIR, PACK_DIR)` writes it from a run's last checkpoint; `unpack(PACK_DIR, RUN_DIR)`
rebuilds a run directory from it: config.json, each policy's train_state.npz and
metrics.jsonl, and its policy.npz re-derived from the train state, so that the unpacked run
evaluates and exports as it is and `egait.trainer.resume` continues it (fresh episodes,
fresh Adam moments: see `egait.run_dirs.portable_state`). A sweep of up to seven policies
packs into at most eight files, and four go1-flat policies into about 20 MB.
"""

from __future__ import annotations

import io
import os
import zipfile

from egait import checkpoint, run_dirs, train_log
from egait.env_interface import EnvFactory, mjx_env

MEMBERS = (run_dirs.PORTABLE_NAME, train_log.METRICS_NAME)


class PackError(ValueError):
    """A pack or run directory that cannot be packed or unpacked as asked (one line)."""


def archive_name(policy: str) -> str:
    """The pack's file of the policy called `policy` (its directory name in the run)."""
    return "policy.zip" if policy == "." else f"{policy}.zip"


def _read(path: str) -> bytes:
    with open(path, "rb") as f:
        return f.read()


def pack(run_dir: str, pack_dir: str, *, overwrite: bool = False) -> list[str]:
    """Writes the pack of the run in `run_dir` (as of its last checkpoint) to `pack_dir`.

    Args:
      overwrite: replace the pack files already in `pack_dir` (other files are never touched).
    Returns:
      the paths written: config.json first, then one archive per policy.
    Raises:
      PackError: no run in `run_dir`, a policy without its train_state.npz or metrics, policies
        at different iterations, or (without `overwrite`) a pack file already in `pack_dir`.
    """
    try:
        record = run_dirs.read_run(run_dir)
    except run_dirs.RunError as e:
        raise PackError(f"pack: {e}") from None
    names = ["config.json"] + [archive_name(p) for p in record.policies]
    if not overwrite:
        there = [n for n in names if os.path.exists(os.path.join(pack_dir, n))]
        if there:
            raise PackError(f"pack: {os.path.join(pack_dir, there[0])} exists (pass overwrite=True to replace it)")
    sources = {}
    for policy in record.policies:
        paths = [os.path.join(run_dir, policy, m) for m in MEMBERS]
        missing = [p for p in paths if not os.path.isfile(p)]
        if missing:
            raise PackError(f"pack: {missing[0]} is missing (a run packs once it has saved a checkpoint)")
        sources[policy] = paths
    try:  # one iteration for all: a pack resumes the run as of one checkpoint
        run_dirs.portable_iteration(run_dir, [paths[0] for paths in sources.values()])
    except run_dirs.RunError as e:
        raise PackError(f"pack: {e}") from None
    written = [checkpoint.atomic_write(os.path.join(pack_dir, "config.json"),
                                       _read(os.path.join(run_dir, run_dirs.CONFIG_NAME)))]
    for policy, paths in sources.items():
        buf = io.BytesIO()
        # stored, not deflated: the parameters are float32 noise to a compressor
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
            for member, path in zip(MEMBERS, paths):
                z.write(path, member)
        written.append(checkpoint.atomic_write(os.path.join(pack_dir, archive_name(policy)), buf.getvalue()))
    return written


def unpack(pack_dir: str, run_dir: str, *, make_env: EnvFactory | None = None) -> run_dirs.RunRecord:
    """Rebuilds the run packed in `pack_dir` in `run_dir` (new or empty), policy.npz included.

    Args:
      make_env: builds the environment from the run's env config (default `mjx_env`);
        only its shapes are used (nothing is compiled).
    Returns:
      the run's RunRecord.
    Raises:
      PackError: `pack_dir` holds no pack, an archive is missing or holds other members, or
        `run_dir` is not new or empty.
    """
    try:
        record = run_dirs.read_run(pack_dir)
    except run_dirs.RunError as e:
        raise PackError(f"unpack: {e}") from None
    archives = {p: os.path.join(pack_dir, archive_name(p)) for p in record.policies}
    for policy, path in archives.items():
        if not os.path.isfile(path):
            raise PackError(f"unpack: {path} is missing (the pack of policy {policy!r})")
        try:
            with zipfile.ZipFile(path) as z:
                members = sorted(z.namelist())
        except zipfile.BadZipFile as e:
            raise PackError(f"unpack: {path} is not a zip archive: {e}") from None
        if members != sorted(MEMBERS):
            raise PackError(f"unpack: {path} holds {members}, a pack archive holds exactly {sorted(MEMBERS)}")
    if os.path.exists(run_dir) and (not os.path.isdir(run_dir) or os.listdir(run_dir)):
        raise PackError(f"unpack: {run_dir} is not a new or empty directory: egait neither writes into nor "
                        "deletes it")
    os.makedirs(run_dir, exist_ok=True)
    checkpoint.atomic_write(os.path.join(run_dir, run_dirs.CONFIG_NAME),
                            _read(os.path.join(pack_dir, "config.json")))
    for policy, path in archives.items():
        with zipfile.ZipFile(path) as z:
            for member in MEMBERS:  # by name: no path of the archive's own reaches the disk
                checkpoint.atomic_write(os.path.join(run_dir, policy, member), z.read(member))
    derive_policies(run_dir, record, make_env=make_env)
    return record


def derive_policies(run_dir: str, record: run_dirs.RunRecord, *,
                    make_env: EnvFactory | None = None) -> list[str]:
    """Writes every policy's policy.npz from its train_state.npz (parameters, the policy's own
    config, the train state's stamp: α, seed, iteration, env steps, wall time, device).
    Returns the paths written."""
    import jax

    from egait import networks as nw
    from egait import policy_io, ppo

    cfg = record.config
    env = (make_env or mjx_env)(cfg.env)
    nets = nw.make_networks(env.action_size, cfg.network)
    specs = record.specs()
    template = jax.eval_shape(lambda: ppo.init_stacked_train_state(env, nets, cfg, [s.config for s in specs]))  # shapes
    dirs = [os.path.join(run_dir, p) for p in record.policies]
    paths = []
    for d, spec, (state, stamp) in zip(dirs, specs, run_dirs.read_portable(template, dirs)):
        paths.append(policy_io.save_policy(os.path.join(d, "policy.npz"), state["params"], spec.config, **stamp))
    return paths


def main(argv=None) -> int:
    """`python -m egait.run_pack pack RUN_DIR PACK_DIR` / `unpack PACK_DIR RUN_DIR`."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m egait.run_pack", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="verb", required=True)
    sub.add_parser("pack", help="RUN_DIR → PACK_DIR").add_argument("paths", nargs=2, metavar=("RUN_DIR", "PACK_DIR"))
    sub.add_parser("unpack", help="PACK_DIR → RUN_DIR (new or empty)").add_argument(
        "paths", nargs=2, metavar=("PACK_DIR", "RUN_DIR"))
    args = p.parse_args(argv)
    try:
        if args.verb == "pack":
            for path in pack(*args.paths):
                print(f"{path}: {os.path.getsize(path) / 1e6:.1f} MB")
        else:
            record = unpack(*args.paths)
            print(f"{args.paths[1]}: {len(record.policies)} policies; resume with "
                  f"`python examples/sweep.py --resume --run-dir {args.paths[1]}`")
    except PackError as e:
        p.error(str(e))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
