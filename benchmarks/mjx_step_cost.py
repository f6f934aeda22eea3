"""Where a training step's time goes: the physics alone, the task on top, the wrappers, a scan.

    python benchmarks/mjx_step_cost.py --cases 100 --batch 4096 --steps 5
    python benchmarks/mjx_step_cost.py --programs sim,nav --batch 8      # CPU: ratios only
    python benchmarks/mjx_step_cost.py --programs mjx --set sim_cone=pyramidal  # a variant
    python benchmarks/mjx_step_cost.py --programs mjx --lower-only --by-stage   # HLO by stage

Programs, each compiled ahead of time (compile timed apart) and vmapped over `--batch` envs of
the first `--cases` synthetic training cases, bank of cases passed as an argument:

- ``sim``: `MjxSim.step` (the control step's substeps, walls placed each substep);
- ``nav``: `CoronaryNavMjx.step` (physics + checks, observation, Eq. 3 reward);
- ``wrapped``: the training wrappers' step (+ auto-reset computed every step, episode sums);
- ``chunk``: ``lax.scan`` of `--length` wrapped steps (the training loop's and
  benchmarks/mjx_stability.py's shape), per control step.

and the parts of one substep (the body of `sim`'s scan), to see where compile and run time go:

- ``substep``: `MjxSim.substep` (catheter pose, wall placement, `mjx.step`, segment forces);
- ``place``: the wall placement alone (`MjxSim._placement`: chain kinematics, candidate
  refresh, `walls.place_local_pieces`);
- ``mjx``: `mjx.step` alone (the catheter written into the model, as the substep does);
- ``forces``: the per-segment contact-force maximum alone.

Prints a markdown row per program: compile s, HLO size, ms per call, and control steps/s
(for the substep parts: as if every substep of a control step cost that call).
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import sys
import time


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--cases", type=int, default=100)
    p.add_argument("--batch", type=int, default=4096)
    p.add_argument("--steps", type=int, default=5, help="timed calls per program")
    p.add_argument("--length", type=int, default=4, help="wrapped steps per chunk")
    p.add_argument(
        "--programs", default="sim,nav,wrapped,chunk", help="also: substep,place,mjx,forces"
    )
    p.add_argument("--schedule", choices=["episode", "control"], default="control")
    p.add_argument(
        "--set",
        dest="settings",
        action="append",
        default=[],
        help="task config override key=value (sim_<field> for SimConfig), e.g. sim_cone=pyramidal",
    )
    p.add_argument("--lower-only", action="store_true", help="HLO sizes only: no compile, no run")
    p.add_argument(
        "--by-stage",
        action="store_true",
        help="with --lower-only: each program's HLO split by JAX name stack (MJX's stages)",
    )
    args = p.parse_args(argv)

    from coronarybench.sim.mjx_xla import cpu_backend_env

    os.environ.update(cpu_backend_env())
    import jax
    import jax.numpy as jnp
    from mujoco import mjx

    from coronarybench.cli.bench import versions
    from coronarybench.cli.options import parse_overrides
    from coronarybench.sim.mjx_contacts import segment_forces
    from coronarybench.sim.mjx_xla import MATMUL_PRECISION
    from coronarybench.tasks.coronary_nav_mjx import CoronaryNavMjx
    from coronarybench.tasks.functional import with_env_arrays, wrap_for_training

    env = CoronaryNavMjx(
        dataset="synthetic",
        n_cases=args.cases,
        sim_options={"schedule": args.schedule},
        **parse_overrides(tuple(args.settings)),
    )
    train = wrap_for_training(env, args.batch)
    key = jax.random.PRNGKey(0)
    g, arrays = with_env_arrays(env, train.reset)
    wrapped_state = jax.block_until_ready(jax.jit(g)(arrays, key))
    action = jnp.full((args.batch, 2), 0.5, jnp.float32)

    def sim_step(bank, st, a):
        return jax.vmap(env.sim.step, in_axes=(None, 0, 0))(bank.cases, st, a)

    def chunk(s, a):
        return jax.lax.scan(lambda c, _: (train.step(c, a), None), s, None, length=args.length)[0]

    sim = env.sim
    parts = {
        "substep": lambda c, s: sim.substep(c, s.replace(data=None), s.data, jnp.int32(0)),
        "place": lambda c, s: sim._placement(c, s, s.data, sim.time(s), jnp.bool_(True)),
        "mjx": lambda c, s: mjx.step(*sim._at(c, s.data, sim.time(s))[:2]),
        "forces": lambda c, s: segment_forces(sim.mx, s.data, sim.geom_segment, sim.n_segments),
    }

    def part(fn):
        def program(bank, st, a):
            with jax.default_matmul_precision(MATMUL_PRECISION):
                return jax.vmap(lambda s: fn(bank.cases.case(s.case), s))(st)

        return program

    per_substep = 1.0 / env.sim.config.substeps
    programs = {
        "sim": (sim_step, wrapped_state.data.sim, 1),
        "nav": (with_env_arrays(env, jax.vmap(env.step))[0], wrapped_state, 1),
        "wrapped": (with_env_arrays(env, train.step)[0], wrapped_state, 1),
        "chunk": (with_env_arrays(env, chunk)[0], wrapped_state, args.length),
        **{k: (part(f), wrapped_state.data.sim, per_substep) for k, f in parts.items()},
    }
    feeds_back = ("sim", "wrapped", "chunk")  # output is the next input
    dev = jax.devices()[0]
    v = versions()
    print(
        f"Device: {dev.platform} ({getattr(dev, 'device_kind', '')}); jax {v.get('jax')}, "
        f"mujoco-mjx {v.get('mujoco-mjx')}, commit {v.get('commit')}\n"
        f"Command: python benchmarks/mjx_step_cost.py {' '.join(argv or sys.argv[1:])}\n"
        f"{env.n_cases} cases, {args.batch} envs, schedule {args.schedule}\n\n"
        "| program | compile (s) | HLO (M chars) | ms per call | control steps/s |\n"
        "|---|---:|---:|---:|---:|",
        flush=True,
    )
    for name in args.programs.split(","):
        fn, state, per_call = programs[name]
        t0 = time.perf_counter()
        lowered = jax.jit(fn).lower(arrays, state, action)
        if args.lower_only:
            print(f"| {name} | - | {len(lowered.as_text()) / 1e6:.2f} | - | - |", flush=True)
            if args.by_stage:
                for stage, share in hlo_by_stage(lowered.as_text(debug_info=True)):
                    print(f"|   {stage} | | {share:.1%} of the ops' text | | |")
            continue
        compiled = lowered.compile()
        compile_s = time.perf_counter() - t0
        hlo = len(lowered.as_text()) / 1e6
        out = jax.block_until_ready(compiled(arrays, state, action))  # warm-up
        t0 = time.perf_counter()
        for _ in range(args.steps):
            out = compiled(arrays, out if name in feeds_back else state, action)
        jax.block_until_ready(out)
        ms = 1e3 * (time.perf_counter() - t0) / args.steps
        rate = 1e3 * args.batch * per_call / ms
        print(f"| {name} | {compile_s:.1f} | {hlo:.2f} | {ms:.1f} | {rate:,.0f} |", flush=True)


def hlo_by_stage(text: str, depth: int = 2, top: int = 8) -> list[tuple[str, float]]:
    """Shares of the StableHLO ops' text (with debug info) by the first `depth` parts of their
    JAX name stack (e.g. forward/fwd_position: MJX names its pipeline stages), largest first.

    Each op ends in loc(#locN); a loc is a name stack ("jit(f)/vmap(step)/forward/...") or a
    callsite / file location that refers to other locs, followed until a name stack is found.
    Transform and control-flow parts (jit, vmap, while, ...) are dropped from the name.
    """
    locs = dict(re.findall(r"^#(loc\d+) = loc\((.*)\)$", text, re.M))
    names: dict[str, str] = {}

    def name_of(loc: str, hops: int = 0) -> str:
        if loc not in names:
            v = locs.get(loc, "")
            m = re.match(r'^"(jit\([^"]*)"', v)
            refs = re.findall(r"#(loc\d+)", v) if not m and hops < 40 else []
            names[loc] = (
                m.group(1)
                if m
                else next((n for n in (name_of(r, hops + 1) for r in refs) if n), "")
            )
        return names[loc]

    skip = ("jit(", "vmap", "while", "body", "cond", "checkpoint", "remat", "pjit", "scan")
    size: collections.Counter = collections.Counter()
    for line in text.splitlines():
        m = re.search(r"loc\(#(loc\d+)\)\s*$", line)
        if m is None or line.startswith("#loc"):
            continue
        parts = [q for q in name_of(m.group(1)).split("/") if not q.startswith(skip)]
        size["/".join(parts[:depth]) or "(unnamed)"] += len(line)
    total = sum(size.values()) or 1
    return [(k, v / total) for k, v in size.most_common(top)]


if __name__ == "__main__":
    main()
