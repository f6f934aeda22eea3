"""MJX's own solver and line-search iterations at contact-rich states, and their cost.

    .venv/bin/python benchmarks/mjx_solver_iterations.py --case synthetic:test/6 --steps 150
    .venv/bin/python benchmarks/mjx_solver_iterations.py --variants CG:1e-6:scan,CG:1e-6:while

benchmarks/solver_iterations.py counts CPU MuJoCo's iterations (float64); MJX does not read
its count back into `mjx.Data`. This one takes states from a CPU random-policy episode (the
case-free `local` scene, walls placed where the wire is, after every `--every`-th control step
from `--start`), puts them into MJX with MjxSim's model options (`mjx_xla.mjx_model_options`)
and steps them as one vmapped batch (each with its own catheter pose), once per variant
SOLVER:TOLERANCE:LINE_SEARCH[:CAP]. `jax.debug.callback`s read each env's solver iterations
(`solver_niter`, from a patched `jax.lax.while_loop` on MJX's solver loop) and each line
search's steps (`ls_iter`); the qacc error is relative to CPU MuJoCo's own solution of the
same state (float64 Newton at SimConfig's tolerance). Under vmap the batch runs to its
slowest env: MJX's scan line search pays all `ls_iterations` per solver iteration, the
`while` one (sim/mjx_line_search.py) the batch's longest search. Prints the counts, the
accuracy, the constraint rows and the time per batched `mjx.step` (CPU: ratios between
variants only).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import os
import sys
import time
from collections.abc import Callable

import jax
import mujoco
import numpy as np
from sim_cpu import _cases

from coronarybench.cli.bench import random_actions
from coronarybench.sim import CpuSim, MotionSpec, SimConfig, build_scene, load_guidewire, make_case
from coronarybench.sim.mjx_xla import cpu_backend_env, mjx_model_options

_COUNTS: dict[str, list] = {"niter": [], "ls": []}


def _record(name: str):
    return lambda n: _COUNTS[name].append(np.asarray(n).copy())


def _counting_while_loop(original):
    """`jax.lax.while_loop` that reports each env's final `solver_niter` of MJX's solver."""

    def while_loop(cond, body, init):
        out = original(cond, body, init)
        if hasattr(out, "solver_niter") and hasattr(out, "efc_force"):
            jax.debug.callback(_record("niter"), out.solver_niter)
        return out

    return while_loop


def _counting_line_search(loop):
    """MJX's line-search loop (`loop`: its scan or our while) reporting each search's steps."""

    def line_search(cond_fun, body_fun, init_val, max_iter):
        out = loop(cond_fun, body_fun, init_val, max_iter)
        jax.debug.callback(_record("ls"), out.ls_iter)
        return out

    return line_search


def snapshots(case: str, steps: int, start: int, every: int, seed: int) -> list:
    """(model, data) copies of a CPU episode after control steps start, start+every, ..."""
    config = SimConfig()
    motion = MotionSpec()
    tree = dict(_cases([case]))[case]
    sim = CpuSim(
        build_scene(None, load_guidewire("workhorse"), motion, config),
        case=make_case(tree, motion, config),
    )
    out = []
    cath = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, "catheter")
    mocap = sim.model.body_mocapid[cath]
    for k, a in enumerate(random_actions(np.random.default_rng(seed), steps)):
        sim.step(a)
        if not sim.is_finite():
            raise SystemExit(f"{case}: CPU episode unstable at control step {k}")
        if k >= start and (k - start) % every == 0:
            model = copy.copy(sim.model)
            # MJX moves a mocap body's children from the model's body_pos (MjxSim._at): the
            # catheter pose goes into the model, as the MJX substep writes it.
            model.body_pos[cath] = sim.data.mocap_pos[mocap]
            model.body_quat[cath] = sim.data.mocap_quat[mocap]
            out.append((model, copy.copy(sim.data), k))
    return out


def _one_step(mx, pos, quat, d):
    from mujoco import mjx

    return mjx.step(mx.replace(body_pos=pos, body_quat=quat), d)


# One jit per line search (the patch is invisible to jit's cache): variants that differ only
# in traced model fields (the tolerance) share its compile.
_BATCHED: dict[str, Callable] = {}


def _batched(line_search: str) -> Callable:
    if line_search not in _BATCHED:
        fn = jax.vmap(lambda *a: _one_step(*a), in_axes=(None, 0, 0, 0))
        _BATCHED[line_search] = jax.jit(fn)
    return _BATCHED[line_search]


def batched_inputs(models: list, datas: list) -> tuple:
    """(mjx model, catheter positions, quaternions, stacked mjx data) of the states."""
    from mujoco import mjx

    stack = lambda *x: np.stack(x)  # noqa: E731
    bp = np.stack([m.body_pos for m in models])
    bq = np.stack([m.body_quat for m in models])
    dx = jax.tree.map(stack, *[mjx.put_data(m, d) for m, d in zip(models, datas, strict=True)])
    return mjx.put_model(models[0]), bp, bq, dx


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--case", default="synthetic:test/6")
    p.add_argument("--steps", type=int, default=150, help="CPU control steps")
    p.add_argument("--start", type=int, default=30)
    p.add_argument("--every", type=int, default=15)
    p.add_argument(
        "--variants",
        default="CG:1e-6:scan,CG:1e-6:while,Newton:1e-6:while",
        help="SOLVER:TOLERANCE:LINE_SEARCH[:CAP],... (SimConfig.mjx_line_search, mjx_iterations)",
    )
    p.add_argument("--repeat", type=int, default=3, help="timed calls")
    p.add_argument("--x64", action="store_true", help="float64 (JAX_ENABLE_X64)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    os.environ.update(cpu_backend_env())  # before JAX starts its backend
    jax.config.update("jax_enable_x64", args.x64)
    from mujoco.mjx._src import solver as mjx_solver

    from coronarybench.sim.mjx_line_search import while_loop_scan

    jax.lax.while_loop = _counting_while_loop(jax.lax.while_loop)
    scan_loop = mjx_solver._while_loop_scan
    states = snapshots(args.case, args.steps, args.start, args.every, args.seed)
    dtype = "float64" if jax.config.jax_enable_x64 else "float32"
    print(f"Command: python benchmarks/mjx_solver_iterations.py {' '.join(sys.argv[1:])}")
    print(
        f"\n{args.case}, {len(states)} states (control steps {states[0][2]}..{states[-1][2]}) "
        f"stepped as one vmapped batch, {dtype}, {jax.devices()[0].platform}, "
        f"jax {jax.__version__}\n"
    )
    print(
        "| solver | tolerance | line search | first call (s) | solver it. mean / max | at cap "
        "| line-search steps per it. mean / max | qacc error vs CPU p50 / max | nefc "
        "| ms per batched step |"
    )
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|")
    for spec in args.variants.split(","):
        solver, tol, ls, *cap = spec.split(":")
        config = dataclasses.replace(
            SimConfig(),
            mjx_solver=solver,
            mjx_tolerance=float(tol),
            mjx_line_search=ls,
            mjx_iterations=int(cap[0]) if cap else 0,
        )
        models, datas, ref = [], [], []
        for model, data, _ in states:
            d = copy.copy(data)
            mujoco.mj_forward(model, d)  # CPU MuJoCo's own solution (float64 Newton)
            ref.append(d.qacc.copy())
            m = copy.copy(model)
            mjx_model_options(m, config, "dense")
            data = copy.copy(data)
            mujoco.mj_forward(m, data)  # the constraint rows in MJX's dense layout
            models.append(m)
            datas.append(data)
        mjx_solver._while_loop_scan = _counting_line_search(
            while_loop_scan if ls == "while" else scan_loop
        )
        inputs = batched_inputs(models, datas)
        for v in _COUNTS.values():
            v.clear()
        try:  # the first call compiles (or reuses an earlier variant's program)
            t0 = time.perf_counter()
            out = jax.block_until_ready(_batched(ls)(*inputs))
            jax.effects_barrier()
            compile_s = time.perf_counter() - t0
        finally:
            mjx_solver._while_loop_scan = scan_loop
        step = _batched(ls)
        niter = np.concatenate([np.ravel(n) for n in _COUNTS["niter"]])
        lsteps = np.concatenate([np.ravel(n) for n in _COUNTS["ls"]])
        t0 = time.perf_counter()
        for _ in range(args.repeat):
            jax.block_until_ready(step(*inputs))
        ms = 1e3 * (time.perf_counter() - t0) / args.repeat
        if not np.all(np.isfinite(np.asarray(out.qacc))):
            print(f"  {spec}: non-finite qacc", file=sys.stderr)
        err = [
            np.linalg.norm(np.asarray(q, np.float64) - r) / np.linalg.norm(r)
            for q, r in zip(np.asarray(out.qacc), ref, strict=True)
        ]
        limit = config.mjx_iteration_caps[0]
        print(
            f"| {solver} | {tol} | {ls} | {compile_s:.0f} | {niter.mean():.1f} / {niter.max()} "
            f"| {np.mean(niter >= limit):.0%} | {lsteps.mean():.1f} / {lsteps.max()} "
            f"| {np.median(err):.1e} / {np.max(err):.1e} "
            f"| {np.mean([d.nefc for d in datas]):.0f} | {ms:.1f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
