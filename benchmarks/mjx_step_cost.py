"""Where a training step's time goes: the physics alone, the task on top, the wrappers, a scan.

    python benchmarks/mjx_step_cost.py --cases 100 --batch 4096 --steps 5
    python benchmarks/mjx_step_cost.py --programs sim,nav --batch 8      # CPU: ratios only

Programs, each compiled ahead of time (compile timed apart) and vmapped over `--batch` envs of
the first `--cases` synthetic training cases, bank of cases passed as an argument:

- ``sim``: `MjxSim.step` (the control step's substeps, walls placed each substep);
- ``nav``: `CoronaryNavMjx.step` (physics + checks, observation, Eq. 3 reward);
- ``wrapped``: the training wrappers' step (+ auto-reset computed every step, episode sums);
- ``chunk``: ``lax.scan`` of `--length` wrapped steps (the training loop's and
  benchmarks/mjx_stability.py's shape), per control step.

Prints a markdown row per program: compile s, ms per control step, control steps/s.
"""

from __future__ import annotations

import argparse
import os
import sys
import time


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--cases", type=int, default=100)
    p.add_argument("--batch", type=int, default=4096)
    p.add_argument("--steps", type=int, default=5, help="timed calls per program")
    p.add_argument("--length", type=int, default=4, help="wrapped steps per chunk")
    p.add_argument("--programs", default="sim,nav,wrapped,chunk")
    p.add_argument("--schedule", choices=["episode", "control"], default="control")
    args = p.parse_args(argv)

    from coronarybench.sim.mjx_xla import cpu_backend_env

    os.environ.update(cpu_backend_env())
    import jax
    import jax.numpy as jnp

    from coronarybench.cli.bench import versions
    from coronarybench.tasks.coronary_nav_mjx import CoronaryNavMjx
    from coronarybench.tasks.functional import with_env_arrays, wrap_for_training

    env = CoronaryNavMjx(
        dataset="synthetic", n_cases=args.cases, sim_options={"schedule": args.schedule}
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

    programs = {
        "sim": (sim_step, wrapped_state.data.sim, 1),
        "nav": (with_env_arrays(env, jax.vmap(env.step))[0], wrapped_state, 1),
        "wrapped": (with_env_arrays(env, train.step)[0], wrapped_state, 1),
        "chunk": (with_env_arrays(env, chunk)[0], wrapped_state, args.length),
    }
    dev = jax.devices()[0]
    v = versions()
    print(
        f"Device: {dev.platform} ({getattr(dev, 'device_kind', '')}); jax {v.get('jax')}, "
        f"mujoco-mjx {v.get('mujoco-mjx')}, commit {v.get('commit')}\n"
        f"Command: python benchmarks/mjx_step_cost.py {' '.join(argv or sys.argv[1:])}\n"
        f"{env.n_cases} cases, {args.batch} envs, schedule {args.schedule}\n\n"
        "| program | compile (s) | ms per control step | control steps/s |\n|---|---:|---:|---:|",
        flush=True,
    )
    for name in args.programs.split(","):
        fn, state, per_call = programs[name]
        t0 = time.perf_counter()
        compiled = jax.jit(fn).lower(arrays, state, action).compile()
        compile_s = time.perf_counter() - t0
        out = jax.block_until_ready(compiled(arrays, state, action))  # warm-up
        t0 = time.perf_counter()
        for _ in range(args.steps):
            out = compiled(arrays, out if name != "nav" else state, action)
        jax.block_until_ready(out)
        ms = 1e3 * (time.perf_counter() - t0) / (args.steps * per_call)
        print(f"| {name} | {compile_s:.1f} | {ms:.1f} | {1e3 * args.batch / ms:,.0f} |", flush=True)


if __name__ == "__main__":
    main()
