"""Replay the error snapshots of a stability count (`mjx_stability.py --save-errors FILE`).

    python benchmarks/mjx_replay.py errors.npz                 # MJX's JAX implementation
    python benchmarks/mjx_replay.py errors.npz --impl warp     # MuJoCo Warp (warp-lang)
    python benchmarks/mjx_replay.py errors.npz --x64           # JAX in float64 (CPU)

Each snapshot is one env's state before the chunk of control steps in which it left the lumen
(or went non-finite) and that chunk's actions. The replay runs every snapshot as one batch
through the same training wrappers, action by action, and prints per snapshot the wire's
largest distance outside the lumen at each step as the count saw it and as the replay does.
On the implementation and device that recorded it, the replay gives the same numbers (the
check that the snapshot is whole); another implementation or float64 from the same state
tells whether the error is the model's or that implementation's.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stability_snapshots import fill, load  # noqa: E402


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("snapshots", help="a --save-errors file of mjx_stability.py")
    p.add_argument("--impl", choices=["jax", "warp"], default="jax", help="MJX implementation")
    p.add_argument("--x64", action="store_true", help="float64 (JAX implementation)")
    p.add_argument("--first", type=int, default=None, help="only the first N snapshots")
    p.add_argument("--json", metavar="FILE", help="per snapshot: recorded and replayed pen")
    args = p.parse_args(argv)

    from coronarybench.sim.mjx_xla import cpu_backend_env

    os.environ.update(cpu_backend_env())
    import jax

    if args.x64:
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    from coronarybench.cli.options import parse_overrides
    from coronarybench.errors import InputError
    from coronarybench.tasks.coronary_nav_mjx import CoronaryNavMjx
    from coronarybench.tasks.functional import env_jit, wrap_for_training

    try:
        meta, arrays, actions = load(args.snapshots)
    except InputError as e:
        sys.exit(f"error: {e}")
    snaps, run = meta["snapshots"], meta["run"]
    n = len(snaps) if args.first is None else min(args.first, len(snaps))
    snaps, actions = snaps[:n], actions[:n]
    arrays = {k: v[:n] for k, v in arrays.items()}
    env = CoronaryNavMjx(
        dataset="synthetic",
        split=run["split"],
        n_cases=run["cases"],
        sim_options={"schedule": run["schedule"], "impl": args.impl},
        **parse_overrides(tuple(run["settings"])),
    )
    train = wrap_for_training(env, n)
    template = env_jit(env, train.reset)(jax.random.PRNGKey(0))
    try:
        state = fill(template, arrays, args.snapshots)
    except InputError as e:
        sys.exit(f"error: {e}")
    step = env_jit(env, train.step)
    pen, kinds = [], []
    for t in range(actions.shape[1]):
        state = step(state, jnp.asarray(actions[:, t], jnp.float32))
        m = jax.device_get(state.metrics)
        pen.append(np.asarray(m["penetration_mm"], np.float64))
        kinds.append({k: np.asarray(m[f"error/{k}"]) > 0 for k in ("nonfinite", "outside")})
    pen = np.stack(pen, 1)  # (n, chunk)
    dev = jax.devices()[0]
    print(
        f"{n} snapshot(s) recorded on {run['impl']} ({run['versions'].get('jax')}), replayed on "
        f"{args.impl} {'float64' if args.x64 else 'float32'}, {dev.platform}; chunk "
        f"{actions.shape[1]} control steps; pen = the wire's largest distance outside (mm)\n"
    )
    print("| # | case | target | episode step | recorded pen per step | replayed | replay error |")
    print("|---:|---:|---:|---:|---|---|---|")
    rows = []
    for i, s in enumerate(snaps):
        rec = " ".join(f"{x:.2f}" for x in s["pen_mm"])
        rep = " ".join(f"{x:.2f}" for x in pen[i])
        err = [f"{k}@{t}" for t in range(pen.shape[1]) for k in kinds[t] if kinds[t][k][i]]
        print(
            f"| {i} | {s['case']} | {s['target']} | {s['episode_step']} | {rec} | {rep} | "
            f"{' '.join(err) or 'none'} |"
        )
        rows.append({**s, "replayed_pen_mm": [float(x) for x in pen[i]], "replay_errors": err})
    again = sum(bool(r["replay_errors"]) for r in rows)
    print(f"\n{again} of {n} snapshots end in an error again in the replay")
    if args.json:
        from coronarybench.eval.results import write_json_atomic

        setup = {"impl": args.impl, "x64": args.x64, "device": dev.platform}
        write_json_atomic(args.json, {"replay": setup, "run": run, "snapshots": rows})
        print(json.dumps({"written": args.json}), file=sys.stderr)


if __name__ == "__main__":
    main()
