"""Export a trained policy to ONNX (normalizer + deterministic actor), parity-checked.

    python examples/export.py RUN_DIR [--out policy.onnx]
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source", help="run/policy directory or policy.npz")
    p.add_argument("--out", default=None, help="output .onnx (default: SOURCE_DIR/policy.onnx)")
    args = p.parse_args(argv)
    from egait import export

    src_dir = args.source if os.path.isdir(args.source) else os.path.dirname(args.source)
    out = args.out or os.path.join(src_dir, "policy.onnx")
    export.to_onnx(args.source, out)
    pol = export.load(out)
    err = export.parity_error(export.as_policy(args.source), out)
    print(f"wrote {out} ({os.path.getsize(out) / 1e6:.2f} MB), obs {pol.obs_dim} → actions 12, "
          f"parity max |onnx − jax| = {err:.2e}")


if __name__ == "__main__":
    main()
