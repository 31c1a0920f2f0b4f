"""Export a trained policy to ONNX (normalizer + deterministic actor), parity-checked.

    python examples/export.py RUN_DIR [--out policy.onnx]
    python examples/export.py RUN_DIR --force          # replace RUN_DIR/policy.onnx (after training on)

An output file that exists already (an earlier export, a shipped policy, any other file) is
left alone unless --force.
"""

from __future__ import annotations

import argparse
import glob
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from egait import cli  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source", help="run/policy directory or policy.npz")
    p.add_argument("--out", default=None, help="output .onnx (default: SOURCE_DIR/policy.onnx)")
    p.add_argument("--force", action="store_true", help="replace an --out that exists")
    return p


def main(argv=None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    src = args.source
    if not os.path.exists(src):
        cli.fail(p, "source", f"{src} does not exist")
    if os.path.isdir(src) and not os.path.isfile(os.path.join(src, "policy.npz")):
        inside = sorted(os.path.dirname(f) for f in glob.glob(os.path.join(src, "*", "policy.npz")))
        cli.fail(p, "source", f"{src} holds no policy.npz" + (
            f"; its policies are in {', '.join(inside[:4])}{' …' if len(inside) > 4 else ''}" if inside else ""))
    if os.path.isfile(src) and src.endswith(".onnx"):
        cli.fail(p, "source", f"{src} is an export already; export reads a run/policy directory or its policy.npz")
    out = args.out or os.path.join(src if os.path.isdir(src) else os.path.dirname(src), "policy.onnx")
    if os.path.exists(out) and not os.path.isdir(out) and not args.force:
        cli.fail(p, "--out", f"{out} exists: pass --force to replace it, or choose another --out")
    out = cli.output_path(p, "--out", out)

    from egait import export, policy_io
    from egait.hw.onnx_policy import open_policy

    try:
        policy = policy_io.load_policy(src)
    except (OSError, ValueError) as e:
        cli.fail(p, "source", str(e))
    try:
        export.to_onnx(policy, out)
    except RuntimeError as e:  # the parity check failed; no file was kept
        print(f"error: {e}", file=sys.stderr)
        return 1
    pol = open_policy(out)
    err = export.parity_error(policy, out)
    print(f"wrote {out} ({os.path.getsize(out) / 1e6:.2f} MB), obs {pol.obs_dim} → actions 12, "
          f"parity max |onnx − jax| = {err:.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
