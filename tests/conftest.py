"""Shared test setup.

XLA's CPU backend spends most of an MJX compile in expensive LLVM passes; turning them off
halves the compile of the Go1 step (the numerics are the same operations, the generated code
is only less optimized). The flag is added before JAX creates its backend, unless the caller
already chose one.
"""

import os

_FAST_COMPILE = "--xla_llvm_disable_expensive_passes=true"

if "xla_llvm_disable_expensive_passes" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _FAST_COMPILE).strip()
