"""Shared test setup.

The suite runs on CPU: `JAX_PLATFORMS=cpu` is set unless the caller already set it, so a plain
`pytest` on a machine with an accelerator runs the same programs as CI (`JAX_PLATFORMS=cuda
pytest -m gpu` chooses the GPU).

XLA's CPU backend spends most of an MJX compile in LLVM's optimizations and in its fusion
emitters: the suite turns the expensive LLVM passes off, compiles at optimization level 0 and
emits fusions the older way (`xla_cpu_use_fusion_emitters=false`). On a 2-core CPU that takes
the compile of the cpu-smoke train step from 48 s to 21 s (compile CPU time 32 s → 14 s for the
last flag alone) and makes its run about 3× slower (2,400 to 800 env steps/s): the same
operations, in less optimized code, whose float rounding may differ from an optimized build's in
the last bits (the tests compare results within the suite's own runs, or at float tolerance).
The flags are added before JAX creates its backend, unless the caller already chose them.

Compiling is most of the suite's time, and several modules build the same program (a train
step resumed, an env step of one config): a persistent compilation cache in a temporary
directory, for this session only (and the processes it starts), compiles each program once.
A caller's own JAX_COMPILATION_CACHE_DIR is kept.
"""

import os
import shutil
import sys
import tempfile
from typing import Any, Callable, NamedTuple

import pytest

_FAST_COMPILE = {"xla_llvm_disable_expensive_passes": "true", "xla_backend_optimization_level": "0",
                 "xla_cpu_use_fusion_emitters": "false"}

os.environ.setdefault("JAX_PLATFORMS", "cpu")

for _flag, _value in _FAST_COMPILE.items():
    if _flag not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" --{_flag}={_value}").strip()

_SESSION_CACHE = None
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _SESSION_CACHE = tempfile.mkdtemp(prefix="egait-tests-jax-cache-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _SESSION_CACHE
    if "jax" in sys.modules:  # imported before this file (by a plugin): the cache is set before any compile
        sys.modules["jax"].config.update("jax_compilation_cache_dir", _SESSION_CACHE)


def pytest_unconfigure(config):
    if _SESSION_CACHE is not None:
        shutil.rmtree(_SESSION_CACHE, ignore_errors=True)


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


# ---------------------------------------------------------------------------------------------
# envs whose batched reset and step several modules share (each compiled once per session)

BATCH = 4  # envs per batch of the shared steps


class BatchedEnv(NamedTuple):
    """An Env, its default params, and its reset and step jitted over batches of BATCH envs."""

    env: Any
    params: Any
    reset: Callable  # (params, keys [B]) → EnvState [B]
    step: Callable  # (params, EnvState [B], actions [B, J]) → EnvState [B]


def _batched(config) -> BatchedEnv:
    import jax

    from egait.env import Env

    env = Env(config)
    return BatchedEnv(env, env.default_params(), jax.jit(jax.vmap(env.reset, in_axes=(None, 0))),
                      jax.jit(jax.vmap(env.step, in_axes=(None, 0, 0))))


@pytest.fixture(scope="session")
def go1_env() -> BatchedEnv:
    """The Go1 on the floor plane as it trains (noise, the paper's randomization, the paper's
    reward), in episodes of 20 steps so that a time-out comes quickly."""
    from egait.config import EnvConfig

    return _batched(EnvConfig(episode_steps=20))


@pytest.fixture(scope="session")
def hardware_env() -> BatchedEnv:
    """The Go1 as `go1-hardware` trains it (the actuator network, with its history; every joint
    and contact term randomized, lags of up to 6 substeps), with legged_gym's air-time term on,
    a command period of 5 steps and episodes of 20."""
    from egait.config import CommandConfig, EnvConfig, RandomizationConfig, RewardConfig

    return _batched(EnvConfig(actuator="go1_net", randomization=RandomizationConfig.hardware(), episode_steps=20,
                              reward=RewardConfig(feet_air_time=1.0), command=CommandConfig(resample_s=0.1)))
