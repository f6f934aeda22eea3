"""Constraint-solver iterations per substep along random-policy episodes, and what a lock-step
batch of B envs pays (the slowest of B), on CPU MuJoCo.

    .venv/bin/python benchmarks/solver_iterations.py --cases synthetic:test/0,synthetic:test/6
    .venv/bin/python benchmarks/solver_iterations.py --solvers CG:1e-6 --steps 400

A vmapped `mjx.step` runs its solver's `while` loop until the last env of the batch has
converged, so every env pays the batch's largest iteration count (and, under vmap, all the
line-search steps of each iteration: SimConfig's comment). MJX's iteration count is not read
back into `mjx.Data`, so this measures the same constraint problem on CPU MuJoCo: `CG:1e-6`
is MJX's default solver and tolerance (SimConfig.mjx_solver / mjx_tolerance), `Newton:1e-8`
CpuSim's. The caps are SimConfig's (100 iterations). E[max of B] treats the substeps of all
episodes as independent draws of an env's state (envs of a batch are at different depths of
different episodes); its ratio to the mean is the lock-step factor.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from sim_cpu import _cases

from coronarybench.cli.bench import random_actions
from coronarybench.sim import CpuSim, MotionSpec, SimConfig, build_scene, load_guidewire


def iterations(tree, config: SimConfig, steps: int, seed: int) -> np.ndarray:
    """(steps, substeps) solver iterations of every substep of one random-policy episode."""
    sim = CpuSim(build_scene(tree, load_guidewire("workhorse"), MotionSpec(), config))
    out: list[int] = []
    for a in random_actions(np.random.default_rng(seed), steps):
        sim.step(a, lambda: out.append(int(sim.data.solver_niter[0])))
        if not sim.is_finite():
            break
    return np.asarray(out).reshape(-1, config.substeps)


def expected_max(samples: np.ndarray, batch: int, rng: np.random.Generator) -> float:
    """E[max of `batch` draws with replacement from `samples`] (Monte Carlo, 200 batches)."""
    return float(np.mean([rng.choice(samples, batch).max() for _ in range(200)]))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--cases", default="synthetic:test/0,synthetic:test/6")
    p.add_argument("--steps", type=int, default=200, help="control steps per episode")
    p.add_argument("--solvers", default="CG:1e-6,Newton:1e-8", help="SOLVER:TOLERANCE,...")
    p.add_argument("--batches", default="8,1024,4096")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    batches = [int(b) for b in args.batches.split(",")]
    rng = np.random.default_rng(args.seed)
    print(f"Command: python benchmarks/solver_iterations.py {' '.join(__import__('sys').argv[1:])}")
    head = " | ".join(f"E[max of {b}]" for b in batches)
    print(f"\n| solver | case | substeps | mean | p50 | p99 | max | at cap | {head} | lock-step |")
    print("|---|---|---:|---:|---:|---:|---:|---:|" + "---:|" * (len(batches) + 1))
    for spec in args.solvers.split(","):
        solver, tol = spec.split(":")
        config = dataclasses.replace(SimConfig(), solver=solver, tolerance=float(tol))
        pooled = []
        for name, tree in _cases(args.cases.split(",")):
            n = iterations(tree, config, args.steps, args.seed).ravel()
            pooled.append(n)
            _row(f"{solver} {tol}", name, n, config.iterations, batches, rng)
        _row(f"{solver} {tol}", "all", np.concatenate(pooled), config.iterations, batches, rng)


def _row(solver: str, case: str, n: np.ndarray, cap: int, batches, rng) -> None:
    e = [expected_max(n, b, rng) for b in batches]
    print(
        f"| {solver} | {case} | {len(n):,} | {n.mean():.1f} | {np.median(n):.0f} | "
        f"{np.percentile(n, 99):.0f} | {n.max()} | {np.mean(n >= cap):.2%} | "
        + " | ".join(f"{x:.0f}" for x in e)
        + f" | {e[-1] / max(n.mean(), 1e-9):.1f}x |",
        flush=True,
    )


if __name__ == "__main__":
    main()
