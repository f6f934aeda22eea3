"""The CPU backend environment MJX processes start with, and where the CLI caches compiled
programs (coronarybench.sim.mjx_xla). tests/cli/test_bench_cli.py checks the cache is used."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from coronarybench.sim.mjx_xla import compilation_cache_dir, cpu_backend_env

# Many batched LAPACK kernels at once: jaxlib 0.10 deadlocks its CPU pool on this when the pool
# has as many threads as kernels run concurrently (2 cores: it hangs at 0 % CPU).
BATCHED_LAPACK = """
import numpy as np, jax, jax.numpy as jnp
r = np.random.default_rng(0)
a = jnp.asarray(r.normal(size=(1024, 5, 5)) + 1j * r.normal(size=(1024, 5, 5)))
f = lambda t: sum(jnp.real(jnp.sum(jnp.linalg.det(a * jnp.exp(1j * (t + k))))) for k in range(16))
print(float(jax.jit(f)(0.3)))
"""


def test_backend_env_sets_nproc_and_keeps_callers():
    env = cpu_backend_env({"XLA_FLAGS": "--xla_dump_to=/tmp/x"})
    assert env["NPROC"] == "1" and env["XLA_FLAGS"].startswith("--xla_dump_to=/tmp/x")
    assert cpu_backend_env({"NPROC": "4"})["NPROC"] == "4"


def test_compilation_cache_dir_choices():
    home = os.path.expanduser("~")
    assert compilation_cache_dir({}) == os.path.join(home, ".cache", "coronarybench", "xla")
    assert compilation_cache_dir({"XDG_CACHE_HOME": "/c"}) == "/c/coronarybench/xla"
    assert compilation_cache_dir({"JAX_COMPILATION_CACHE_DIR": "/j"}) == "/j"
    mine = {"CORONARYBENCH_COMPILE_CACHE": "/mine", "JAX_COMPILATION_CACHE_DIR": "/j"}
    assert compilation_cache_dir(mine) == "/mine"


@pytest.mark.parametrize("off", ["off", "0", "False", "none"])
def test_compilation_cache_can_be_turned_off(off):
    env = {"CORONARYBENCH_COMPILE_CACHE": off, "JAX_COMPILATION_CACHE_DIR": "/j"}
    assert compilation_cache_dir(env) is None


def test_batched_lapack_does_not_hang():
    env = dict(os.environ, **cpu_backend_env(), JAX_PLATFORMS="cpu", JAX_ENABLE_X64="1")
    proc = subprocess.run(
        [sys.executable, "-c", BATCHED_LAPACK], env=env, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert np_finite(proc.stdout.strip().splitlines()[-1])


def np_finite(text: str) -> bool:
    import math

    return math.isfinite(float(text))
