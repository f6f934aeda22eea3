"""Compile time of CoronaryNavMjx programs vs the number of cases (benchmarks.md, MJX section).

    python benchmarks/mjx_compile.py --cases 4 --program step       # CoronaryNavMjx.step
    python benchmarks/mjx_compile.py --cases 100 --program wrapped  # auto-reset, metrics, vmap 2
    python benchmarks/mjx_compile.py --cases 100 --program wrapped --embed   # bank as constants
    python benchmarks/mjx_compile.py --cases 100 --program chunk --length 4  # scan, as training

The programs are jitted with `functional.env_jit` (the bank of cases is an argument);
`--embed` jits the closure instead, so the bank is embedded in the program as HLO constants
(JAX's default). The HLO size and its largest constant are printed too.
"""

from __future__ import annotations

import argparse
import os
import re
import time


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--cases", type=int, default=4, help="first N synthetic training cases")
    p.add_argument("--program", choices=["step", "wrapped", "chunk"], default="step")
    p.add_argument("--embed", action="store_true", help="leave the bank embedded as constants")
    p.add_argument("--length", type=int, default=4, help="wrapped steps scanned by --program chunk")
    p.add_argument("--batch", type=int, default=2, help="envs of the wrapped programs")
    p.add_argument("--lower-only", action="store_true", help="print the HLO size, skip compiling")
    args = p.parse_args()

    from coronarybench.sim.mjx_xla import cpu_backend_env

    os.environ.update(cpu_backend_env())
    import jax
    import jax.numpy as jnp

    import coronarybench.tasks.coronary_nav_mjx as nav
    from coronarybench.tasks.functional import with_env_arrays, wrap_for_training

    env = nav.CoronaryNavMjx(dataset="synthetic", split="train", n_cases=args.cases)
    if args.program == "step":
        fn, n_act = env.step, (2,)
        state = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
    else:
        train = wrap_for_training(env, args.batch)
        fn, n_act = train.step, (args.batch, 2)
        state = jax.eval_shape(train.reset, jax.random.PRNGKey(0))
    if args.program == "chunk":  # mjx_stability's and the training loop's shape: scanned steps

        def fn(state, action):
            body = lambda s, _: (train.step(s, action), s.reward)  # noqa: E731
            return jax.lax.scan(body, state, None, length=args.length)

    action = jnp.zeros(n_act, jnp.float32)
    if args.embed:
        lowered = jax.jit(fn).lower(state, action)
    else:
        g, arrays = with_env_arrays(env, fn)
        lowered = jax.jit(g).lower(arrays, state, action)
    text = lowered.as_text()
    t0 = time.perf_counter()
    if not args.lower_only:
        lowered.compile()
    print(
        f"{args.cases} cases, {args.program}, bank {'embedded' if args.embed else 'an argument'}: "
        f"compile {time.perf_counter() - t0:.1f} s, HLO {len(text):,} chars, "
        f"largest constant {_largest_constant(text):,} chars; "
        f"jax {jax.__version__}, {jax.devices()[0].platform}"
    )


def _largest_constant(text: str) -> int:
    """Length of the longest `dense<...>` constant literal in the StableHLO text."""
    return max((len(m) for m in re.findall(r"dense<[^>]*>", text)), default=0)


if __name__ == "__main__":
    main()
