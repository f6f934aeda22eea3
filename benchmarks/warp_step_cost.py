"""The physics step of this model in MJX's Warp implementation (MJWarp) against its JAX one.

    python benchmarks/warp_step_cost.py --batch 1024,4096 --impl warp:CG,warp:Newton,jax:CG

Issue 4 asks what would reach 20,000 control steps/s if MJX's JAX implementation does not. The
JAX step runs every constraint row of all 78 contact pairs (MJX's dense layout), and under vmap
its CG loop runs until the batch's slowest env converges (benchmarks.md, sessions 15-21).
MJWarp keeps rows only for the contacts found, sparse Jacobians, per-world solver iterations
and the whole step in one CUDA graph. This script times `mujoco_warp.step` (the copy bundled
in mujoco-mjx, needs `warp-lang`, mujoco-mjx's `warp` extra) and, for the same states,
`mjx.step` as MjxSim runs it (dense, the `while` line search, float32 at "highest" matmul
precision). Both solve to `--tolerance` (default SimConfig.mjx_tolerance, 1e-6).

States: CPU random-policy episodes (benchmarks/mjx_solver_iterations.py's `snapshots`: the
case-free `local` scene, walls placed where the wire is), after control steps start,
start+every, ...; world i of a batch holds state i mod S. The walls stay where the CPU env put
them (mocap poses are state), so this is the physics of a substep without our wall placement
(24 % of an MJX substep right after reset, session 15). Each impl steps the batch `--substeps`
physics steps (one 7.5 Hz control step) from the states, then the timed calls go on from
there. Accuracy: after the first control step, each state's wire body positions against CPU
MuJoCo's (float64, the CPU env's solver) from the same state, as the max distance in mm.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time

import mujoco
import numpy as np
from mjx_stability import STATE_FIELDS as STATE  # MuJoCo's integration state


def tiled(datas: list, batch: int) -> dict[str, np.ndarray]:
    """Per-field (batch, ...) arrays: world i holds state i mod len(datas)."""
    idx = np.arange(batch) % len(datas)
    return {f: np.stack([np.asarray(getattr(d, f)) for d in datas])[idx] for f in STATE}


def wire_bodies(model) -> np.ndarray:
    """Bodies that move with the wire: not the world, not mocap (catheter, wall pieces)."""
    return np.flatnonzero(np.asarray(model.body_mocapid) < 0)[1:]


def wire_error_mm(model, data, qpos: np.ndarray, ref_qpos: np.ndarray) -> float:
    """Max distance (mm) between the wire bodies placed by `qpos` and by `ref_qpos`."""
    out = []
    for q in (qpos, ref_qpos):
        d = copy.copy(data)
        d.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        out.append(d.xpos[wire_bodies(model)].copy())
    return float(np.max(np.linalg.norm(out[0] - out[1], axis=-1)))


def cpu_reference(model, data, n: int) -> np.ndarray:
    """qpos after n CPU MuJoCo steps (the model's own options: the CPU env's solver)."""
    d = copy.copy(data)
    for _ in range(n):
        mujoco.mj_step(model, d)
    return d.qpos.copy()


def _timed(fn, repeat: int, sync) -> float:
    t0 = time.perf_counter()
    for _ in range(repeat):
        fn()
    sync()
    return (time.perf_counter() - t0) / repeat


def run_warp(
    model, datas: list, batch: int, n: int, repeat: int, solver: str, tolerance: float
) -> dict:
    """MJWarp: one step compiles the kernels, n steps from the states, then timed calls."""
    import warp as wp
    from mujoco.mjx.third_party import mujoco_warp as mjw

    m = copy.copy(model)
    m.opt.solver = getattr(mujoco.mjtSolver, f"mjSOL_{solver.upper()}")
    # the CPU model's own tolerance (1e-8) is below float32's reach: session 24's Warp rows ran
    # with it, before this option, and CG then ran to its cap in some worlds
    m.opt.tolerance = tolerance
    # MJWarp prints a warning each time a world's solver hits its iteration cap (CG did,
    # session 24); the table's mean / max come from the last substep's counts instead
    d0 = copy.copy(datas[0])
    mujoco.mj_forward(m, d0)
    # capsule-plane pairs give up to two contacts each, elliptic cones 3 rows per contact
    ncon = 2 * m.npair
    t0 = time.perf_counter()
    mw = mjw.put_model(m)
    dw = mjw.put_data(m, d0, nworld=batch, nconmax=ncon, njmax=3 * ncon + 2 * m.njnt)
    start = tiled(datas, batch)

    def reset():
        for f, x in start.items():
            getattr(dw, f).assign(x.astype(np.float32))

    reset()
    mjw.step(mw, dw)  # compiles the kernels (cached on disk by warp)
    wp.synchronize()
    compile_s = time.perf_counter() - t0
    cuda = wp.get_device().is_cuda

    def substeps():
        for _ in range(n):
            mjw.step(mw, dw)

    graph = None
    if cuda:  # the whole control step as one CUDA graph (solver loops as conditional nodes)
        with wp.ScopedCapture() as cap:
            substeps()
        graph = cap.graph
    control = (lambda: wp.capture_launch(graph)) if graph is not None else substeps
    reset()
    control()
    wp.synchronize()
    qpos = dw.qpos.numpy()[: len(datas)].astype(np.float64)
    niter = dw.solver_niter.numpy()
    nefc = dw.nefc.numpy()
    finite = bool(np.isfinite(dw.qpos.numpy()).all())
    sec = _timed(control, repeat, wp.synchronize)
    return {
        "compile_s": compile_s,
        "sec_per_control_step": sec,
        "qpos": qpos,
        "niter_mean": float(niter.mean()),
        "niter_max": int(niter.max()),
        "nefc_mean": float(nefc.mean()),
        "finite": finite and bool(np.isfinite(dw.qpos.numpy()).all()),
        "device": str(wp.get_device()),
    }


def run_jax(
    models: list, datas: list, batch: int, n: int, repeat: int, solver: str, tolerance: float
) -> dict:
    """`mjx.step` as MjxSim runs it, vmapped over the batch, n steps in one `fori_loop`."""
    import dataclasses

    import jax
    from mjx_solver_iterations import _one_step, batched_inputs

    from coronarybench.sim import SimConfig
    from coronarybench.sim.mjx_line_search import while_line_search
    from coronarybench.sim.mjx_sim import MATMUL_PRECISION
    from coronarybench.sim.mjx_xla import mjx_model_options

    config = dataclasses.replace(SimConfig(), mjx_solver=solver, mjx_tolerance=tolerance)
    ms, ds = [], []
    for m, d in zip(models, datas, strict=True):
        m, d = copy.copy(m), copy.copy(d)
        mjx_model_options(m, config, "dense")
        mujoco.mj_forward(m, d)  # the constraint rows in MJX's dense layout
        ms.append(m)
        ds.append(d)
    # the S states once, then world i takes state i mod S
    idx = np.arange(batch) % len(datas)
    mx, bp, bq, dx = batched_inputs(ms, ds)
    bp, bq, dx = jax.tree.map(lambda x: x[idx], (bp, bq, dx))
    step = jax.vmap(_one_step, in_axes=(None, 0, 0, 0))

    def control(d):
        return jax.lax.fori_loop(0, n, lambda _, x: step(mx, bp, bq, x), d)

    t0 = time.perf_counter()
    with jax.default_matmul_precision(MATMUL_PRECISION), while_line_search(True):
        fn = jax.jit(control).lower(dx).compile()
    compile_s = time.perf_counter() - t0
    print(f"  jax {solver} {batch} envs: compiled in {compile_s:.1f} s", file=sys.stderr)
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(dx))
    print(f"  first control step {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    qpos = np.asarray(out.qpos[: len(datas)], dtype=np.float64)
    finite = bool(np.isfinite(np.asarray(out.qpos)).all())
    box = [out]

    def again():
        box[0] = fn(box[0])

    sec = _timed(again, repeat, lambda: jax.block_until_ready(box[0]))
    return {
        "compile_s": compile_s,
        "sec_per_control_step": sec,
        "qpos": qpos,
        "nefc_mean": float(dx._impl.efc_J.shape[-2]),  # MJX's dense rows: all pairs, fixed
        "finite": finite and bool(np.isfinite(np.asarray(box[0].qpos)).all()),
        "device": str(jax.devices()[0]),
    }


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--cases", default="synthetic:test/6,synthetic:test/0")
    p.add_argument("--steps", type=int, default=150, help="CPU control steps per episode")
    p.add_argument("--start", type=int, default=30)
    p.add_argument("--every", type=int, default=15)
    p.add_argument("--batch", default="1024", help="comma-separated env counts")
    p.add_argument("--impl", default="warp:CG,warp:Newton", help="IMPL:SOLVER,... (warp, jax)")
    p.add_argument("--substeps", type=int, default=None, help="default: SimConfig's per step")
    p.add_argument("--repeat", type=int, default=3, help="timed control steps")
    p.add_argument("--tolerance", type=float, default=None, help="default: SimConfig's MJX one")
    p.add_argument("--json", metavar="FILE")
    args = p.parse_args(argv)
    from coronarybench.sim.mjx_xla import cpu_backend_env

    os.environ.update(cpu_backend_env())  # before JAX starts: batched LAPACK hangs on CPU
    impls = [tuple(s.split(":")) for s in args.impl.split(",")]
    if any(i == "warp" for i, _ in impls):
        try:
            import warp  # noqa: F401
        except ImportError:
            sys.exit("error: --impl warp needs warp-lang (pip install 'mujoco-mjx[warp]')")
    from mjx_solver_iterations import snapshots

    from coronarybench.cli.bench import versions
    from coronarybench.sim import SimConfig

    n = args.substeps or SimConfig().substeps
    tol = args.tolerance or SimConfig().mjx_tolerance
    states = [
        s
        for case in args.cases.split(",")
        for s in snapshots(case, args.steps, args.start, args.every, 0)
    ]
    models, datas = [s[0] for s in states], [s[1] for s in states]
    refs = [cpu_reference(m, d, n) for m, d in zip(models, datas, strict=True)]
    v = versions()
    print(f"Command: python benchmarks/warp_step_cost.py {' '.join(argv or sys.argv[1:])}")
    print(
        f"\n{len(states)} states of {args.cases} (control steps {args.start}.. every "
        f"{args.every}), {n} substeps per control step, solver tolerance {tol:g}, float32; "
        f"jax {v.get('jax')}, "
        f"mujoco-mjx {v.get('mujoco-mjx')}, commit {v.get('commit')}\n"
    )
    print(
        "| impl | solver | envs | device | compile (s) | ms per control step | control steps/s "
        "| physics steps/s | solver it. mean / max | rows mean | wire vs CPU max (mm) | finite |"
    )
    print("|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---|")
    rows = []
    for batch in (int(b) for b in args.batch.split(",")):
        for impl, solver in impls:
            if impl == "warp":
                r = run_warp(models[0], datas, batch, n, args.repeat, solver, tol)
            elif impl == "jax":
                r = run_jax(models, datas, batch, n, args.repeat, solver, tol)
            else:
                sys.exit(f"error: --impl {impl}: not warp or jax")
            err = max(
                wire_error_mm(m, d, q, ref)
                for m, d, q, ref in zip(models, datas, r.pop("qpos"), refs, strict=True)
            )
            r.update(impl=impl, solver=solver, tolerance=tol, batch=batch, wire_error_mm=err)
            rate = batch / r["sec_per_control_step"]
            r.update(control_steps_per_s=rate, physics_steps_per_s=rate * n)
            it = f"{r['niter_mean']:.1f} / {r['niter_max']}" if "niter_mean" in r else "n/a"
            print(
                f"| {impl} | {solver} | {batch:,} | {r['device']} | {r['compile_s']:.1f} | "
                f"{1e3 * r['sec_per_control_step']:.1f} | {rate:,.0f} | {rate * n:,.0f} | {it} | "
                f"{r['nefc_mean']:.0f} | {err:.3f} | {r['finite']} |",
                flush=True,
            )
            rows.append(r)
    if args.json:
        tmp = f"{args.json}.tmp"
        with open(tmp, "w") as f:
            json.dump({"argv": argv or sys.argv[1:], "versions": v, "rows": rows}, f, indent=1)
        os.replace(tmp, args.json)


if __name__ == "__main__":
    main()
