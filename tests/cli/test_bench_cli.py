"""`coronarybench bench sim`: CPU in process, MJX in a fresh interpreter; bad input exits 2.

The MJX run is a subprocess because the command sets XLA_FLAGS (CPU fusion emitters off, see
mjx_sim.cpu_backend_env) before JAX starts, which an in-process call after other JAX tests
could not do. A 20 mm wire keeps its compile short.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest


def test_bench_cpu_json(cli):
    argv = ["bench", "sim", "--backend", "cpu", "--steps", "2", "--case", "shape:straight"]
    code, out, err = cli([*argv, "--json"])
    assert code == 0, err
    doc = json.loads(out)
    assert doc["backend"] == "cpu" and doc["batch"] == 1 and doc["steps"] == 2
    assert doc["control_steps_per_s"] > 0.0
    assert doc["physics_steps_per_s"] == pytest.approx(67 * doc["control_steps_per_s"])
    assert doc["versions"]["mujoco"] == "3.17.0" and "jax" in doc["versions"]
    code, out, err = cli(argv)
    assert code == 0 and "control steps/s" in out and "mujoco 3.17.0" in out
    code, out, err = cli([*argv, "--warmup", "2", "--json"])
    assert code == 0, err
    assert json.loads(out)["warmup_steps"] == 2 and json.loads(out)["steps"] == 2


@pytest.mark.parametrize(
    "extra",
    [
        ["--batch", "0"],
        ["--warmup", "-1"],
        ["--sim", "bogus=1"],
        ["--sim", "substeps=x"],
        ["--case", "shape:nope"],
    ],
)
def test_bench_bad_input_exits_2(extra, cli):
    code, _, err = cli(["bench", "sim", "--backend", "cpu", "--steps", "1", *extra])
    assert code == 2 and "error" in err


def _bench_mjx(argv: list[str], cache: str) -> dict:
    env = dict(os.environ, CORONARYBENCH_COMPILE_CACHE=cache)
    env.pop("XLA_FLAGS", None)  # the command sets what MJX needs
    proc = subprocess.run(
        [sys.executable, "-m", "coronarybench.cli", *argv],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout[proc.stdout.index("{") :])


def test_bench_mjx_json(tmp_path):
    """The MJX benchmark's report; a second run loads its step from the compilation cache."""
    argv = ["bench", "sim", "--backend", "mjx", "--batch", "2", "--steps", "2", "--json"]
    argv += ["--warmup", "1"]
    argv += ["--case", "shape:curved;shape:ybif"]
    argv += ["--sim", "wire_length_mm=20", "--sim", "segment_max_mm=12"]
    cache = tmp_path / "xla"
    doc = _bench_mjx(argv, str(cache))
    assert doc["compilation_cache"] == str(cache) and any(cache.iterdir())
    assert doc["compile_cache"] == {"hits": 0, "misses": 1}  # compiled and stored
    again = _bench_mjx(argv, str(cache))
    assert again["compile_cache"] == {"hits": 1, "misses": 0}  # loaded, not compiled
    assert again["max_penetration_mm"] == doc["max_penetration_mm"]  # the same program
    assert doc["backend"] == "mjx" and doc["batch"] == 2 and doc["cases"] == 2
    assert doc["impl"] == "jax" and doc["sim_options"]["impl"] == "jax"
    assert doc["warmup_steps"] == 1 and doc["steps"] == 2
    assert doc["device"].startswith("cpu") and doc["dtype"] == "float32"
    assert doc["compile_s"] > 0.0 and doc["control_steps_per_s"] > 0.0
    assert doc["physics_steps_per_s"] == pytest.approx(67 * doc["control_steps_per_s"])
    assert doc["unstable"] == 0 and doc["max_penetration_mm"] < 0.2
    assert doc["versions"]["mujoco-mjx"] == "3.17.0" and doc["versions"]["jax"]
