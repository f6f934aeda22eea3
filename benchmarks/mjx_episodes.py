"""MJX solver variants on whole random-action episodes, one env at a time (no vmap).

    python benchmarks/mjx_episodes.py --cases 1,2,3,4,5                 # MJX defaults (float32)
    python benchmarks/mjx_episodes.py --x64 \
        --variant newton:sim_mjx_solver=Newton,sim_mjx_tolerance=1e-8
    python benchmarks/mjx_episodes.py --variant cg1000:sim_mjx_iterations=1000
    python benchmarks/mjx_episodes.py \
        --variant stiff:sim_cone=elliptic,sim_contact_solimp=0.99:0.999:0.02:0.5:2

Each variant runs one episode per case (target 0) of CoronaryNavMjx with benchmarks/sim_cpu.py's
random policy (seed = case index, the same actions for every variant) until success, a
simulation error or --steps. Unbatched, so MJX's solver loops stop at each env's own
convergence (under vmap every env pays the batch's slowest): this measures stability and
containment per variant, not GPU throughput. Prints a markdown table; --json writes the rows.
"""

from __future__ import annotations

import argparse
import json
import os
import time


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--split", default="train")
    p.add_argument("--cases", default="0,1,2,3,4,5", help="comma-separated case indices")
    p.add_argument("--steps", type=int, default=300, help="control steps at most per episode")
    p.add_argument(
        "--variant",
        action="append",
        default=[],
        help="NAME:key=value,key=value task-config overrides (repeatable; none: the defaults)",
    )
    p.add_argument("--x64", action="store_true", help="float64 (jax_enable_x64)")
    p.add_argument("--json", metavar="FILE")
    args = p.parse_args(argv)
    if args.x64:
        os.environ["JAX_ENABLE_X64"] = "1"

    from coronarybench.sim.mjx_xla import cpu_backend_env

    os.environ.update(cpu_backend_env())
    import jax
    import jax.numpy as jnp
    import numpy as np
    from sim_cpu import parse_settings

    from coronarybench.cli.bench import random_actions, versions
    from coronarybench.tasks.coronary_nav_mjx import CoronaryNavMjx
    from coronarybench.tasks.functional import env_jit

    cases = [int(c) for c in args.cases.split(",") if c]
    variants = []
    for v in args.variant or ["default:"]:
        name, _, sets = v.partition(":")
        # ':' separates tuple items (sim_contact_solimp=0.99:0.999:0.02:0.5:2)
        variants.append((name, parse_settings([s for s in sets.split(",") if s])))
    dtype = "float64" if args.x64 else "float32"
    print(f"{args.split} cases {cases}, {dtype}, {args.steps} control steps at most")
    print("\n| variant | case | steps | outcome | max pen (mm) | steps > 0.2 mm out | s |")
    print("|---|---:|---:|---|---:|---:|---:|")
    rows = []
    for name, ov in variants:
        env = CoronaryNavMjx(
            dataset="synthetic",
            split=args.split,
            n_cases=max(cases) + 1,
            sim_options={"schedule": "control"},
            **ov,
        )
        reset = env_jit(env, lambda key, c, e=env: e.reset(key, case_id=c, target_id=0))
        step = env_jit(env, env.step)
        for c in cases:
            s = reset(jax.random.PRNGKey(c), jnp.int32(c))
            actions = random_actions(np.random.default_rng(c), args.steps)
            t0 = time.perf_counter()
            pens, outcome = [], "timeout"
            for a in actions:
                s = step(s, jnp.asarray(a, jnp.float32))
                m = s.metrics
                pens.append(float(m["penetration_mm"]))
                if float(m["sim_error"]) > 0:
                    causes = [k for k in ("nonfinite", "outside", "force") if m[f"error/{k}"] > 0]
                    outcome = "error: " + "+".join(causes)
                    break
                if float(m["success"]) > 0:
                    outcome = "success"
                    break
            pen = np.asarray(pens)
            row = {
                "variant": name,
                "overrides": ov,
                "case": c,
                "steps": len(pens),
                "outcome": outcome,
                "max_penetration_mm": float(np.nanmax(pen)) if np.isfinite(pen).any() else None,
                "steps_over_0p2mm": int(np.sum(pen > 0.2)),
                "wall_s": time.perf_counter() - t0,
            }
            rows.append(row)
            mp = "nan" if row["max_penetration_mm"] is None else f"{row['max_penetration_mm']:.3f}"
            print(
                f"| {name} | {c} | {row['steps']} | {outcome} | {mp} | "
                f"{row['steps_over_0p2mm']} | {row['wall_s']:.0f} |",
                flush=True,
            )
    errors = {
        n: sum(r["outcome"].startswith("error") for r in rows if r["variant"] == n)
        for n, _ in variants
    }
    print("\nsim errors per variant:", errors)
    if args.json:
        meta = {"dtype": dtype, "split": args.split, "versions": versions()}
        with open(args.json, "w") as f:
            json.dump({"meta": meta, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
