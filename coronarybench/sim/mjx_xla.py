"""XLA settings that MJX needs: the CPU fusion-emitter flag and the matmul precision.

`cpu_backend_env` gives the environment variables a process needs before its JAX backend starts
(XLA_FLAGS from `cpu_xla_flags`, and NPROC; tests and benchmarks pass them to a subprocess);
`MATMUL_PRECISION` wraps MjxSim's reset and step traces; `enable_compilation_cache` keeps the
CLI's compiled programs on disk and `cache_events` counts what it loaded.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

CPU_XLA_FLAG = "--xla_cpu_use_fusion_emitters=false"
# GPUs run float32 matmuls as TF32 (10-bit mantissa) by default: too coarse for the stiff,
# mass-scaled wire chain (on an H200 one case in four went non-finite within 5 control steps,
# finite on CPU). Traced under "highest", dots stay full float32.
MATMUL_PRECISION = "highest"


def cpu_xla_flags(environ: dict[str, str] | None = None) -> str:
    """XLA_FLAGS with the CPU fusion emitters off (set before JAX starts its backend).

    jaxlib 0.10's CPU fusion emitters recompute shared producers inside fusions: MJX's
    kinematics of a ball-joint chain then costs ~2^depth (measured: 6 bodies 8.6 ms, 8 bodies
    1.35 s, a 15-segment wire did not finish in 10 min); with the flag 8 bodies take 1.7 ms.
    The flag only concerns the CPU backend, and only jaxlib < 0.11 knows it: XLA aborts on an
    unknown flag (jaxlib 0.11.2 on the GPU device), so newer versions get XLA_FLAGS unchanged.
    """
    env = os.environ if environ is None else environ
    flags = env.get("XLA_FLAGS", "")
    if "xla_cpu_use_fusion_emitters" in flags or _jaxlib_version() >= (0, 11):
        return flags
    return f"{flags} {CPU_XLA_FLAG}".strip()


def cpu_backend_env(environ: dict[str, str] | None = None) -> dict[str, str]:
    """``{"XLA_FLAGS": cpu_xla_flags(), "NPROC": "1"}`` (a caller's own NPROC is kept).

    jaxlib 0.10's batched LAPACK kernels (MJX's Cholesky of the mass matrix, vmapped over
    envs) split a batch over XLA's CPU thread pool and wait for the pieces from inside a pool
    thread. When as many such kernels run at once as the pool has threads, all of them wait
    and none runs: the process hangs at 0 % CPU (measured here on 2 cores: gdb shows both pool
    threads in `spotrf` / `ParallelBatchMap`; the MJX step of the default wire over 8 envs
    never returned; jax-ml/jax reports the same for batched `det`). XLA sizes its pool from
    NPROC when it is set; with one thread the kernels run each batch serially.
    """
    env = os.environ if environ is None else environ
    return {"XLA_FLAGS": cpu_xla_flags(env), "NPROC": env.get("NPROC", "1")}


CACHE_ENV = "CORONARYBENCH_COMPILE_CACHE"
_CACHE_OFF = ("0", "off", "false", "none", "no")


def compilation_cache_dir(environ: dict[str, str] | None = None) -> str | None:
    """Where the CLI keeps compiled XLA programs, or None when the cache is off.

    `$CORONARYBENCH_COMPILE_CACHE` (a directory, or off/0/false/none), else JAX's own
    `$JAX_COMPILATION_CACHE_DIR`, else `$XDG_CACHE_HOME/coronarybench/xla` (`~/.cache/...`).
    """
    env = os.environ if environ is None else environ
    choice = env.get(CACHE_ENV, "").strip()
    if choice.lower() in _CACHE_OFF:
        return None
    if choice:
        return os.path.expanduser(choice)
    if env.get("JAX_COMPILATION_CACHE_DIR"):
        return env["JAX_COMPILATION_CACHE_DIR"]
    base = env.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "coronarybench", "xla")


def enable_compilation_cache(environ: dict[str, str] | None = None) -> str | None:
    """Turn on JAX's persistent compilation cache at `compilation_cache_dir`; return the dir.

    An MJX control step takes minutes to compile (197 s on an H100, ~60 s on a 2-core CPU);
    with the cache a second run with the same program, shapes, device and versions loads it
    instead. JAX keys entries by the program and the compile environment, and only programs
    that took over `jax_persistent_cache_min_compile_time_secs` (1 s) to compile are kept.
    Call before the first compile; importing jax here does not start a backend.
    """
    path = compilation_cache_dir(environ)
    if path is not None:
        import jax

        jax.config.update("jax_compilation_cache_dir", path)
    return path


_CACHE_EVENTS = {
    "/jax/compilation_cache/cache_hits": "hits",
    "/jax/compilation_cache/cache_misses": "misses",
}


@contextmanager
def cache_events() -> Iterator[dict[str, int]]:
    """Count persistent-cache hits and misses of the compiles inside the block.

    A loaded program is told apart from a compiled one by JAX's own monitoring events, not
    by wall time: a cache load of the MJX step still took 9 s against a 17 s compile on a
    loaded 2-core CI machine.
    """
    import jax

    counts = {"hits": 0, "misses": 0}

    def listen(event: str, **_: object) -> None:
        if event in _CACHE_EVENTS:
            counts[_CACHE_EVENTS[event]] += 1

    jax.monitoring.register_event_listener(listen)
    try:
        yield counts
    finally:
        jax.monitoring.unregister_event_listener(listen)


def _jaxlib_version() -> tuple[int, int]:
    """(major, minor) of the installed jaxlib, read without starting JAX."""
    from importlib.metadata import version

    major, minor = version("jaxlib").split(".")[:2]
    return int(major), int(minor)


def mjx_model_options(model, config, jacobian: str) -> None:
    """Set the MjModel options MJX runs with: the Jacobian layout and MJX's own solver
    (SimConfig.mjx_solver_settings; the CPU model keeps SimConfig.solver)."""
    import mujoco

    model.opt.jacobian = getattr(mujoco.mjtJacobian, f"mjJAC_{jacobian.upper()}")
    solver, tolerance = config.mjx_solver_settings
    model.opt.solver = getattr(mujoco.mjtSolver, f"mjSOL_{solver.upper()}")
    model.opt.tolerance = tolerance
    model.opt.iterations, model.opt.ls_iterations = config.mjx_iteration_caps
