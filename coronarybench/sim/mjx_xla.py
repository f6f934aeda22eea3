"""XLA settings that MJX needs: the CPU fusion-emitter flag and the matmul precision.

`cpu_xla_flags` builds the XLA_FLAGS of a process before its JAX backend starts (tests and
benchmarks pass it to a subprocess); `MATMUL_PRECISION` wraps MjxSim's reset and step traces.
"""

from __future__ import annotations

import os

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


def _jaxlib_version() -> tuple[int, int]:
    """(major, minor) of the installed jaxlib, read without starting JAX."""
    from importlib.metadata import version

    major, minor = version("jaxlib").split(".")[:2]
    return int(major), int(minor)


def hoist_closed_over_constants() -> None:
    """Have jit pass closed-over arrays (CoronaryNavMjx's bank of cases) as arguments.

    By default JAX embeds arrays a jitted function closes over as HLO constants, which XLA
    copies into the program and constant-folds. CoronaryNavMjx's step closes over the padded
    bank of every case: over the 100 training cases (14.6 MB) its step lowered to 31 MB of
    HLO text, 2.6 MB with the bank hoisted (measured, jax 0.10.2: the size of the 4-case
    program). `jax_use_simplified_jaxpr_constants` (a process-wide JAX option, planned as its
    default) hoists them; older JAX lacks it. CPU compile times did not change with it (a
    training-wrapped step over 100 cases: 146.7 s embedded, 145.6 s hoisted); the GPU effect is
    not measured yet.
    """
    import jax

    if "jax_use_simplified_jaxpr_constants" in jax.config.values:
        jax.config.update("jax_use_simplified_jaxpr_constants", True)


def mjx_model_options(model, config, jacobian: str) -> None:
    """Set the MjModel options MJX runs with: the Jacobian layout and MJX's own solver
    (SimConfig.mjx_solver_settings; the CPU model keeps SimConfig.solver)."""
    import mujoco

    model.opt.jacobian = getattr(mujoco.mjtJacobian, f"mjJAC_{jacobian.upper()}")
    solver, tolerance = config.mjx_solver_settings
    model.opt.solver = getattr(mujoco.mjtSolver, f"mjSOL_{solver.upper()}")
    model.opt.tolerance = tolerance
