"""MJX simulator throughput vs batch size, with the CPU single env of the same run for the ratio.

    python benchmarks/sim_throughput.py                                # B = 256..16384
    python benchmarks/sim_throughput.py --batch 4096 --substeps 34 --iterations 20
    python benchmarks/sim_throughput.py --batch 4096 --schedule control --wall-every 4
    python benchmarks/sim_throughput.py --batch 4096 --profile /tmp/trace   # jax.profiler
    python benchmarks/sim_throughput.py --batch 4096 --impl warp   # MJX on MuJoCo Warp

Prints a markdown table (device, versions, command) for benchmarks.md; `--json FILE` also
writes the raw rows. Every B compiles once (compile time per row). The policy is
benchmarks/sim_cpu.py's random one; all envs get the same action per step. Variant flags
change SimConfig (substeps, solver iterations, segment_max_mm, ...) or MjxSim (schedule,
wall_every, jacobian, impl) so one can find where the GPU time goes; the physics tests only cover
the defaults. `--impl warp` (needs warp-lang) steps the physics with MJX's Warp implementation.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import replace


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--batch", default="256,1024,4096,16384", help="comma-separated env counts")
    p.add_argument("--steps", type=int, default=20, help="timed control steps per batch size")
    p.add_argument("--cpu-steps", type=int, default=30, help="CPU single-env control steps")
    p.add_argument(
        "--warmup",
        type=int,
        default=0,
        help="untimed control steps before the timed ones (MJX and CPU); right after reset the "
        "wire is in the catheter and a step is cheaper than deeper in an episode",
    )
    p.add_argument(
        "--case",
        default="synthetic:train/0;synthetic:train/1;synthetic:train/2;synthetic:train/3",
        help="';'-separated case specs (env i runs case i mod C)",
    )
    p.add_argument("--substeps", type=int)
    p.add_argument("--iterations", type=int, help="MJX solver iterations (cap)")
    p.add_argument("--ls-iterations", type=int, help="MJX line-search iterations (cap)")
    p.add_argument("--tolerance", type=float)
    p.add_argument("--solver", choices=["Newton", "CG"])
    p.add_argument("--cone", choices=["pyramidal", "elliptic"])
    p.add_argument("--segment-max-mm", type=float)
    p.add_argument("--wire-length-mm", type=float)
    p.add_argument("--piece-mm", type=float)
    p.add_argument("--wall-every", type=int, default=1)
    p.add_argument("--schedule", choices=["episode", "control"], default="episode")
    p.add_argument(
        "--jacobian",
        choices=["dense", "sparse", "auto"],
        help="default: dense on jax, auto on warp (MjxSim)",
    )
    p.add_argument("--impl", choices=["jax", "warp"], default="jax", help="MJX implementation")
    p.add_argument("--fk-unroll", type=int, default=1, help="lax.scan unroll of the wire FK")
    p.add_argument("--profile", metavar="DIR", help="jax.profiler trace of the last batch size")
    p.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    p.add_argument("--no-cpu", action="store_true", help="skip the CPU single-env run")
    args = p.parse_args(argv)

    from coronarybench.sim.mjx_xla import cpu_backend_env

    os.environ.update(cpu_backend_env())  # before JAX starts (CPU-only flag)
    from coronarybench.cli.bench import bench_cpu, bench_mjx, versions
    from coronarybench.sim import SimConfig

    changes = {
        k: v
        for k, v in {
            "substeps": args.substeps,
            # MJX's solver fields (SimConfig.mjx_*); the CPU row keeps the CPU defaults.
            "mjx_iterations": args.iterations,
            "mjx_ls_iterations": args.ls_iterations,
            "mjx_tolerance": args.tolerance,
            "mjx_solver": args.solver,
            "cone": args.cone,
            "segment_max_mm": args.segment_max_mm,
            "wire_length_mm": args.wire_length_mm,
            "piece_mm": args.piece_mm,
        }.items()
        if v is not None
    }
    config = replace(SimConfig(), **changes)
    opts = {
        "schedule": args.schedule,
        "wall_every": args.wall_every,
        "jacobian": args.jacobian,
        "fk_unroll": args.fk_unroll,
        "impl": args.impl,
    }
    batches = [int(b) for b in args.batch.split(",") if b]
    rows = []
    cpu = None
    if not args.no_cpu:
        cpu = bench_cpu(args.case.split(";")[0], args.cpu_steps, config, warmup=args.warmup)
        print(f"cpu: {cpu['control_steps_per_s']:.1f} control steps/s", file=sys.stderr)
    for i, b in enumerate(batches):
        prof = args.profile if (args.profile and i == len(batches) - 1) else None
        row = bench_mjx(args.case, b, args.steps, config, 0, opts, prof, args.warmup)
        rows.append(row)
        print(
            f"B={b}: {row['control_steps_per_s']:,.0f} control steps/s, "
            f"compile {row['compile_s']:.1f} s, unstable {row['unstable']}/{b}, "
            f"max pen {row['max_penetration_mm']:.3f} mm",
            file=sys.stderr,
            flush=True,
        )
    v = versions()
    dev = rows[0]["device"] if rows else "-"
    print(
        f"\nDevice: {dev}; jax {v.get('jax')} (jaxlib {v.get('jaxlib')}), mujoco "
        f"{v.get('mujoco')}, mujoco-mjx {v.get('mujoco-mjx')}, python {v.get('python')}, "
        f"commit {v.get('commit')}"
    )
    print(f"Command: python benchmarks/sim_throughput.py {' '.join(argv or sys.argv[1:])}")
    print(f"Config changes: {changes or 'none'}; MJX options: {opts}; cases: {args.case}\n")
    print(
        "| envs | control steps/s | physics steps/s | compile (s) | unstable | max pen (mm) |"
        " vs 1 CPU env |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|")
    if cpu is not None:
        print(
            f"| 1 (CPU MuJoCo) | {cpu['control_steps_per_s']:,.1f} | "
            f"{cpu['physics_steps_per_s']:,.0f} | - | {cpu['unstable']} | - | 1 |"
        )
    for r in rows:
        ratio = f"{r['control_steps_per_s'] / cpu['control_steps_per_s']:,.0f}x" if cpu else "-"
        print(
            f"| {r['batch']} | {r['control_steps_per_s']:,.0f} | "
            f"{r['physics_steps_per_s']:,.0f} | {r['compile_s']:.1f} | {r['unstable']} | "
            f"{r['max_penetration_mm']:.3f} | {ratio} |"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(
                {"cpu": cpu, "mjx": rows, "versions": v, "config": changes, "options": opts},
                f,
                indent=1,
                default=str,
            )


if __name__ == "__main__":
    main()
