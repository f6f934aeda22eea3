"""CPU MuJoCo stability of the task: mjx_stability.py's random policy on the CPU env.

    python benchmarks/cpu_stability.py --workers 2 --max-wall 600        # the training cases
    python benchmarks/cpu_stability.py --workers 14 --max-wall 480 --json cpu_stability.json
    python benchmarks/cpu_stability.py --workers 14 --set motion=static   # a variant
    python benchmarks/cpu_stability.py --compare default.json static.json   # episode by episode

The gymnasium CoronaryNav (CPU MuJoCo, float64, Newton) over the synthetic training cases:
episode i resets with seed `--seed + i` (a random case, target and J-tip roll) and runs the
benchmarks' random policy (`cli.bench.random_actions`, seeded the same) until success, a
simulation error or 400 steps. The same policy and error checks as `mjx_stability.py`, so its
error rates per step are comparable with MJX's; they are also given by how deep into the
episode the error came (the first steps, with the wire still in the catheter, rarely fail).
Stops starting episodes after `--max-wall` s; an episode cut off by it counts its steps.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

DEPTHS = (0, 40, 100, 200, 400)  # episode-step bins for the error table
OVER_MM = 0.2  # issue 3's containment criterion: no wire point farther outside the lumen


def _episodes(worker: int, workers: int, args: argparse.Namespace) -> list[dict]:
    """Episodes worker, worker + workers, ... until the wall budget is spent."""
    import gymnasium
    import numpy as np

    import coronarybench  # noqa: F401 (registers the env)
    from coronarybench.cli.bench import random_actions
    from coronarybench.cli.options import parse_overrides

    overrides = parse_overrides(tuple(args.settings))
    env = gymnasium.make(
        "coronarybench/CoronaryNav-v0", dataset="synthetic", split=args.split, **overrides
    )
    base = env.unwrapped
    end = time.monotonic() + args.max_wall
    out = []
    for i in range(worker, args.episodes, workers):
        if time.monotonic() > end:
            break
        env.reset(seed=args.seed + i)
        actions = random_actions(np.random.default_rng(args.seed + i), base.config.max_steps)
        rec = {"episode": i, "case": base.cases.names[base._case], "steps": 0, "why": ""}
        rec.update(success=False, cut=False, max_pen_mm=-np.inf, steps_over=0)
        for a in actions:
            _, _, terminated, truncated, info = env.step(a)
            rec["steps"] += 1
            pen = base._nav.sim.penetration()  # after the step: the containment criterion
            rec["max_pen_mm"] = max(rec["max_pen_mm"], pen)
            rec["steps_over"] += int(pen > OVER_MM)
            if terminated or truncated:
                rec["why"] = info.get("sim_error_reason", "")
                rec["success"] = bool(info["metrics"]["success"])
                break
            if time.monotonic() > end + 60.0:  # the last episode: at most a minute over
                rec["cut"] = True
                break
        out.append(rec)
    return out


def _cause(why: str) -> str:
    if not why:
        return ""
    return "nonfinite" if "non-finite" in why else "outside" if "outside" in why else "force"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--workers", type=int, default=max(1, (os.cpu_count() or 2) - 1))
    p.add_argument("--episodes", type=int, default=100_000, help="at most this many")
    p.add_argument("--max-wall", type=float, default=600.0, help="seconds of episodes")
    p.add_argument("--split", default="train")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", dest="settings", action="append", default=[], help="key=value")
    p.add_argument("--json", metavar="FILE")
    p.add_argument("--compare", nargs="+", metavar="JSON", help="only tabulate these runs")
    p.add_argument("--first", type=int, default=9, help="--compare: episodes 0..N-1")
    args = p.parse_args(argv)
    if args.compare:
        compare(args.compare, args.first)
        return
    os.environ.setdefault("JAX_PLATFORMS", "cpu")

    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        parts = [pool.submit(_episodes, w, args.workers, args) for w in range(args.workers)]
        eps = sorted((e for f in parts for e in f.result()), key=lambda e: e["episode"])
    wall = time.perf_counter() - t0
    steps = sum(e["steps"] for e in eps)
    causes = {c: sum(_cause(e["why"]) == c for e in eps) for c in ("nonfinite", "outside", "force")}
    errors = sum(causes.values())
    from coronarybench.cli.bench import versions

    v = versions()
    print(
        f"mujoco {v.get('mujoco')}, commit {v.get('commit')}, {args.workers} workers, {wall:.0f} s"
    )
    print(f"Command: python benchmarks/cpu_stability.py {' '.join(argv or sys.argv[1:])}\n")
    print(
        "| control steps | episodes (cut off) | successes | sim errors | NaN / huge | outside | "
        f"force | errors per step | steps > {OVER_MM} mm out | max pen (mm) |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    over = sum(e["steps_over"] for e in eps)
    pen = max((e["max_pen_mm"] for e in eps), default=float("nan"))
    print(
        f"| {steps:,} | {len(eps)} ({sum(e['cut'] for e in eps)}) | "
        f"{sum(e['success'] for e in eps)} | {errors} | {causes['nonfinite']} | "
        f"{causes['outside']} | {causes['force']} | "
        f"{100.0 * errors / max(steps, 1):.4f} % | {over} | {pen:.3f} |\n"
    )
    print("| episode steps | control steps there | sim errors there | errors per step |")
    print("|---|---:|---:|---:|")
    bins = []
    for lo, hi in zip(DEPTHS[:-1], DEPTHS[1:], strict=True):
        n = sum(max(0, min(e["steps"], hi) - lo) for e in eps)
        k = sum(bool(e["why"]) and lo < e["steps"] <= hi for e in eps)
        bins.append({"from": lo, "to": hi, "steps": n, "errors": k})
        rate = f"{100.0 * k / n:.4f} %" if n else "-"
        print(f"| {lo + 1}-{hi} | {n:,} | {k} | {rate} |")
    for e in eps:
        if e["why"]:
            print(f"  episode {e['episode']} {e['case']} step {e['steps']}: {e['why']}")
    if args.json:
        from coronarybench.eval.results import write_json_atomic

        record = {"steps": steps, "errors": errors, "causes": causes, "bins": bins}
        record.update(steps_over=over, over_mm=OVER_MM, max_pen_mm=pen)
        record.update(episodes=eps, wall_s=wall, versions=v, workers=args.workers)
        record["settings"] = args.settings
        write_json_atomic(args.json, record)


def compare(paths: list[str], n: int) -> None:
    """Per-episode table of cpu_stability JSON files (same --seed: the same reset seeds and
    actions): the step at which a sim error ended episode i (bold), 400 without one, "(n)"
    for one the wall budget cut off at step n, "-" where a file has no episode i."""
    print("| variant | " + " | ".join(f"ep {i}" for i in range(n)) + " | errors / episodes |")
    print("|---|" + "---:|" * (n + 1))
    for path in paths:
        with open(path) as f:
            doc = json.load(f)
        eps = {e["episode"]: e for e in doc["episodes"]}
        cells, errors, seen = [], 0, 0
        for i in range(n):
            e = eps.get(i)
            if e is None:
                cells.append("-")
                continue
            seen += 1
            errors += bool(e["why"])
            if e["why"]:
                cells.append(f"**{e['steps']}**")
            elif e["cut"]:
                cells.append(f"({e['steps']})")
            else:
                cells.append("success" if e["success"] else str(e["steps"]))
        commit = str((doc.get("versions") or {}).get("commit") or "")[:7]
        label = " ".join(f"`--set {x}`" for x in doc.get("settings") or []) or "default"
        label += f" ({commit})" if commit and commit != "unknown" else ""
        print(f"| {label} | " + " | ".join(cells) + f" | {errors} / {seen} |")


if __name__ == "__main__":
    main()
