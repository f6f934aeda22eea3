"""Failures of a results file against the sharpest side-branch take-off on each planned path.

    .venv/bin/python benchmarks/take_off_failures.py \
        benchmarks/results/expert_path_synthetic_test_3x2.json

For every (case, target) of the file: its failures out of its trials, and the sharpest take-off
into a narrower branch on the planned path from the ostium (agents/ostium.py's
`take_off_turns`: the turn over 3 mm either side, the radius falling below `--max-ratio` of the
parent's), with how far the
target lies beyond it, and its approach turn: the angle between the chord of the parent over
the `--approach` mm before the junction (the line a pushed wire takes through a bend there)
and the branch's first 3 mm. Then the failure rate grouped by the turn (0: no narrower branch
on the path), by depth, by the approach turn and by the path's length, and, for each failure
with its `initial_path_mm` recorded, where along the path it ended against the next take-off
of `--sharp` deg or more. Reads only the vessel trees (no
simulation), so it takes seconds. A run's journal (`coronarybench run`'s OUT/NAME.partial.jsonl)
gives its finished episodes.
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np

from coronarybench.agents.ostium import take_off_turns
from coronarybench.agents.polyline import point_at
from coronarybench.datasets import load_tree
from coronarybench.eval.journal import read_run
from coronarybench.tasks.cases import case_targets
from coronarybench.tasks.config import default_config
from coronarybench.vessels.curves import arclength


def approach_turn(pts: np.ndarray, s_j: float, back_mm: float, span_mm: float = 3.0) -> float:
    """Angle (deg) between the chord of the polyline `pts` over [s_j - back_mm, s_j] and its
    direction over [s_j, s_j + span_mm]: how far a wire that comes in along the chord must
    turn (a take-off 53 deg off the parent's local axis just after a bend away from the branch
    is ~90 deg off the chord)."""
    a = point_at(pts, s_j) - point_at(pts, max(s_j - back_mm, 0.0))
    b = point_at(pts, s_j + span_mm) - point_at(pts, s_j)
    cos = a @ b / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-12)
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def sharpest_take_off(
    tree, node: int, max_ratio: float, back_mm: float = 10.0
) -> tuple[float, ...]:
    """(turn in degrees, mm from it to the target, its arclength from the inlet, the parent's
    and the branch's radius 3 mm either side, the approach turn in degrees over `back_mm`) of
    the sharpest take-off into a narrower branch (agents/ostium.py's `take_off_turns`) on the
    path from the inlet to `node`; zeros if there is none."""
    path = tree.path_to_inlet(int(node))
    pts = tree.points[path]
    found = take_off_turns(pts, tree.radii[path], min_turn_rad=0.0, max_ratio=max_ratio)
    if not found:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    s, r_in, turn = max(found, key=lambda x: x[2])
    sp = arclength(pts)
    r_out = float(np.interp(s + 3.0, sp, tree.radii[path]))  # take_off_turns' span
    approach = approach_turn(pts, s, back_mm)
    return float(np.degrees(turn)), float(sp[-1] - s), float(s), float(r_in), r_out, approach


def failure_end(tree, node: int, ep, initial_mm: float, max_ratio: float, sharp: float):
    """(arclength from the inlet where the failed episode `ep` ended, the next take-off of
    `sharp` deg or more at or ahead of it, or None): the end is the path length less the
    remaining path (RD x the initial path), so a tip drawn back at the end counts where it
    was drawn back to; "at or ahead" takes the take-offs up to 3 mm behind the end."""
    path = tree.path_to_inlet(int(node))
    pts = tree.points[path]
    s_end = float(arclength(pts)[-1]) - ep.relative_distance * initial_mm
    found = take_off_turns(pts, tree.radii[path], min_turn_rad=0.0, max_ratio=max_ratio)
    ahead = [s for s, _, t in found if np.degrees(t) >= sharp and s > s_end - 3.0]
    return s_end, (min(ahead) if ahead else None)


def print_bins(title: str, rows: list[tuple], col: int, bins: str) -> None:
    """Markdown table of the pairs, episodes and failures of `rows` (case, target, failed,
    trials, ...) binned by `rows[k][col]` at the comma-separated edges `bins` (the last bin
    holds its upper edge)."""
    edges = [float(x) for x in bins.split(",")]
    print(f"\n| {title} | (case, target) pairs | episodes | failed |")
    print("|---|---:|---:|---:|")
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = [r for r in rows if lo <= r[col] < hi or (hi == edges[-1] and r[col] == hi)]
        n_ep, n_f = sum(r[3] for r in sel), sum(r[2] for r in sel)
        print(f"| {lo:g}-{hi:g} | {len(sel)} | {n_ep} | {n_f} ({100 * n_f / max(n_ep, 1):.0f} %) |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("results", help="a results JSON file, or a run's journal (.jsonl)")
    ap.add_argument("--max-ratio", type=float, default=0.75, help="child / parent radius below")
    ap.add_argument("--bins", default="0,30,45,53,60,90", help="turn bins (deg) for the summary")
    ap.add_argument("--sharp", type=float, default=45.0, help="turn (deg) of the depth summary")
    ap.add_argument("--depth-bins", default="0,35,100,250", help="take-off arclength bins (mm)")
    ap.add_argument("--approach", type=float, default=10.0, help="chord before the junction (mm)")
    ap.add_argument("--approach-bins", default="0,60,75,90,180", help="approach turn bins (deg)")
    ap.add_argument("--length-bins", default="0,50,100,150,250", help="path length bins (mm)")
    ap.add_argument("--steep", type=float, default=60.0, help="approach turn (deg) called steep")
    args = ap.parse_args()
    run = read_run(args.results)[1]  # a journal: the episodes finished
    episodes = [ep for ep, _ in run.values()]
    cfg = default_config()
    fails: dict[tuple[str, int], list[bool]] = defaultdict(list)
    for e in episodes:
        fails[(e.case, e.target)].append(not e.success)
    rows, trees = [], {}  # case -> (tree, its target nodes)
    for case, target in sorted(fails, key=lambda k: (int(k[0].rsplit("/", 1)[-1]), k[1])):
        if case not in trees:
            tree = load_tree(case)
            nodes = case_targets(
                tree, case, cfg.n_targets, cfg.target_min_distance_mm, cfg.target_min_radius_mm
            )
            trees[case] = tree, nodes
        tree, nodes = trees[case]
        turn, beyond, s_j, r_in, r_out, appr = sharpest_take_off(
            tree, int(nodes[target]), args.max_ratio, args.approach
        )
        n_f, n = sum(fails[(case, target)]), len(fails[(case, target)])
        length = float(arclength(tree.points[tree.path_to_inlet(int(nodes[target]))])[-1])
        rows.append((case, target, n_f, n, turn, s_j, appr, length))
        print(f"{case:20s} target {target:2d}: {n_f}/{n} failed | sharpest narrow take-off "
              f"{turn:3.0f} deg, target {beyond:5.1f} mm beyond | at {s_j:5.1f} mm, "
              f"r {r_in:.2f} -> {r_out:.2f} mm | approach {appr:3.0f} deg")  # fmt: skip
    print_bins("sharpest narrow take-off (deg)", rows, 4, args.bins)
    # the sharp take-offs again, by how deep in the tree they lie (session 24: the deep ones
    # fail, also with static walls)
    sharp = [r for r in rows if r[4] >= args.sharp]
    title = f"take-off at (mm from the inlet), turns >= {args.sharp:g} deg"
    print_bins(title, sharp, 5, args.depth_bins)
    title = f"approach turn (deg) over {args.approach:g} mm, turns >= {args.sharp:g} deg"
    print_bins(title, sharp, 6, args.approach_bins)
    print_bins("path length from the inlet (mm), every pair", rows, 7, args.length_bins)
    print_by_take_off(rows, args.sharp, args.steep)
    print_failure_ends(run, trees, args)


def print_by_take_off(rows: list[tuple], sharp: float, steep: float) -> None:
    """The failures at each sharp take-off (targets beyond one take-off share it), and what the
    steep ones (>= `steep` deg to the approach) cost: the success rate were every other episode
    a success."""
    by: dict[tuple[str, float], list] = defaultdict(lambda: [0, 0, 0.0, 0.0])
    for case, _, n_f, _, turn, s_j, appr, _ in rows:
        if turn >= sharp and n_f:
            g = by[(case, round(s_j, 1))]
            g[0], g[1], g[2], g[3] = g[0] + 1, g[1] + n_f, turn, appr
    n_fail, n_ep = sum(r[2] for r in rows), sum(r[3] for r in rows)
    print(f"\nfailures by take-off >= {sharp:g} deg (targets beyond it, failed episodes)")
    for (case, s_j), (pairs, n_f, turn, appr) in sorted(by.items(), key=lambda kv: -kv[1][1]):
        print(f"{case:20s} at {s_j:5.1f} mm, {turn:3.0f} deg, approach {appr:3.0f} deg: "
              f"{pairs} target(s), {n_f} failed")  # fmt: skip
    steep_f = sum(r[2] for r in rows if r[4] >= sharp and r[6] >= steep)
    steep_n = sum(r[3] for r in rows if r[4] >= sharp and r[6] >= steep)
    print(
        f"{sum(g[1] for g in by.values())} of {n_fail} failures at {len(by)} take-offs; "
        f"{steep_f} of {steep_n} episodes through one >= {steep:g} deg to the approach failed: "
        f"were all others successes, SR {100 * (n_ep - steep_f) / max(n_ep, 1):.1f} %"
    )


def print_failure_ends(run: dict, trees: dict, args) -> None:
    """Where each failure ended against the next sharp take-off, and a count of the three
    cases: within 5 mm before it (stopped at its mouth), further before it, none ahead."""
    kinds: dict[str, int] = defaultdict(int)
    print(f"\nfailures: where the tip ended, and the next take-off >= {args.sharp:g} deg")
    for (case, target, trial), (ep, extra) in sorted(run.items()):
        if ep.success or "initial_path_mm" not in extra:
            continue
        tree, nodes = trees[case]
        s_end, s_next = failure_end(
            tree, int(nodes[target]), ep, extra["initial_path_mm"], args.max_ratio, args.sharp
        )
        if s_next is None:
            kinds["none ahead"] += 1
            where = "none ahead"
        else:
            kinds["within 5 mm before" if s_end - s_next >= -5 else "further before"] += 1
            where = f"at {s_next:5.1f} mm ({s_end - s_next:+5.1f} mm)"
        print(
            f"{case:20s} target {target:2d} trial {trial}: ended at {s_end:5.1f} mm | next {where}"
        )
    print(
        f"within 5 mm before a take-off: {kinds['within 5 mm before']}; further before one: "
        f"{kinds['further before']}; none ahead: {kinds['none ahead']}"
    )


if __name__ == "__main__":
    main()
