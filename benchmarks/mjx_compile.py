"""Compile time of CoronaryNavMjx programs vs the number of cases (benchmarks.md, MJX section).

    python benchmarks/mjx_compile.py --cases 4 --program step       # CoronaryNavMjx.step
    python benchmarks/mjx_compile.py --cases 100 --program wrapped  # auto-reset, metrics, vmap 2
    python benchmarks/mjx_compile.py --cases 100 --program wrapped --embed   # bank as constants

`--embed` skips `mjx_xla.hoist_closed_over_constants`, so the case bank the step closes over is
embedded in the program as HLO constants (JAX's default); the HLO size is printed too.
"""

from __future__ import annotations

import argparse
import os
import time


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--cases", type=int, default=4, help="first N synthetic training cases")
    p.add_argument("--program", choices=["step", "wrapped"], default="step")
    p.add_argument("--embed", action="store_true", help="leave the bank embedded as constants")
    args = p.parse_args()

    from coronarybench.sim.mjx_sim import cpu_xla_flags

    os.environ["XLA_FLAGS"] = cpu_xla_flags()
    import coronarybench.tasks.coronary_nav_mjx as nav

    if args.embed:
        nav.hoist_closed_over_constants = lambda: None
    import jax
    import jax.numpy as jnp

    from coronarybench.tasks.functional import wrap_for_training

    env = nav.CoronaryNavMjx(dataset="synthetic", split="train", n_cases=args.cases)
    if args.program == "step":
        fn, n_act = env.step, (2,)
        state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    else:
        train = wrap_for_training(env, 2)
        fn, n_act = train.step, (2, 2)
        state = jax.jit(train.reset)(jax.random.PRNGKey(0))
    lowered = jax.jit(fn).lower(state, jnp.zeros(n_act, jnp.float32))
    t0 = time.perf_counter()
    lowered.compile()
    print(
        f"{args.cases} cases, {args.program}, bank {'embedded' if args.embed else 'hoisted'}: "
        f"compile {time.perf_counter() - t0:.1f} s, HLO {len(lowered.as_text()):,} chars; "
        f"jax {jax.__version__}, {jax.devices()[0].platform}"
    )


if __name__ == "__main__":
    main()
