"""Shared test setup.

The suite runs on CPU: `JAX_PLATFORMS=cpu` is set unless the caller already set it, so a plain
`pytest` on a machine with an accelerator runs the same programs as CI (`JAX_PLATFORMS=cuda
pytest -m gpu` chooses the GPU).

XLA's CPU backend spends most of an MJX compile in expensive LLVM passes; turning them off
halves the compile of the Go1 step (the numerics are the same operations, the generated code
is only less optimized). The flag is added before JAX creates its backend, unless the caller
already chose one.
"""

import os

import pytest

_FAST_COMPILE = "--xla_llvm_disable_expensive_passes=true"

os.environ.setdefault("JAX_PLATFORMS", "cpu")

if "xla_llvm_disable_expensive_passes" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _FAST_COMPILE).strip()


@pytest.fixture
def figures(monkeypatch):
    """Every Figure an `egait.plots` function saves, in order (the Figure outlives its closing),
    so that a test can read back what was drawn."""
    from egait import plots

    figs = []
    save = plots._save

    def capture(fig, path):
        figs.append(fig)
        return save(fig, path)

    monkeypatch.setattr(plots, "_save", capture)
    return figs


@pytest.fixture
def read_only():
    """Makes a directory read-only for this process, root included, and writable again at
    teardown: `chattr +i` where the tests run as root (chmod does not stop root; an immutable
    directory refuses writes as a read-only mount does), chmod 555 otherwise."""
    import subprocess

    made = []

    def make(path):
        path = str(path)
        if os.geteuid() == 0:
            if subprocess.run(["chattr", "+i", path], capture_output=True).returncode != 0:
                pytest.skip("chattr +i is not available here: no read-only directory for root")
        else:
            os.chmod(path, 0o555)
        made.append(path)
        return path

    yield make
    for path in made:
        if os.geteuid() == 0:
            subprocess.run(["chattr", "-i", path], check=True)
        else:
            os.chmod(path, 0o755)
