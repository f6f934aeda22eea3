"""Suite-wide settings and fixtures.

The CLI's persistent compilation cache is off unless a test turns it on.

`coronarybench run` and `bench sim` cache compiled XLA programs in the user's cache directory;
the suite should neither write there nor depend on what an earlier run left in it.
tests/cli/test_bench_cli.py points the cache at a temporary directory to test it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable

import pytest

os.environ.setdefault("CORONARYBENCH_COMPILE_CACHE", "off")


@pytest.fixture(scope="session")
def isolated() -> Callable[..., dict]:
    """`run(path, func, x64=False, timeout=900)`: function `func` of test file `path`, run as a
    script in a fresh interpreter with XLA's CPU fusion emitters off (mjx_xla.cpu_backend_env)
    and its own float64 flag; the JSON that `func` returns (the file's last printed line).

    The MJX tests need JAX flags that must be set before JAX starts, so they cannot run in
    pytest's own interpreter; each such file ends in `print(json.dumps(globals()[argv[1]]()))`.
    """
    from coronarybench.sim.mjx_xla import cpu_backend_env

    def run(path: str, func: str, x64: bool = False, timeout: int = 900) -> dict:
        env = dict(os.environ, **cpu_backend_env(), JAX_ENABLE_X64="1" if x64 else "0")
        proc = subprocess.run(
            [sys.executable, path, func], env=env, capture_output=True, text=True, timeout=timeout
        )
        assert proc.returncode == 0, proc.stderr[-4000:]
        return json.loads(proc.stdout.strip().splitlines()[-1])

    return run
