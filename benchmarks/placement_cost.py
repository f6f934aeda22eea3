"""CPU cost of the local wall placement with and without blended normals, in one run.

    .venv/bin/python benchmarks/placement_cost.py [--case synthetic:test/6] [--steps 150]
        [--blend 0,0.1] [--repeats 200]

Drives the random policy of sim_cpu.py for `--steps` control steps (so the wire is deep in the
tree and touching walls), then times CpuSim's placement call (`walls.place_local_pieces` on the
candidate balls) for each `SimConfig.wall_blend_mm` value, interleaved so that a shared
machine's load affects all alike, and one control step of the simulation for scale. Prints
milliseconds per call and the ratio to blend 0 (CPU ratios only; absolute times are noisy),
then the candidate refresh's anchor walk for each `SimConfig.geodesic_walk`.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from coronarybench.cli.bench import random_actions
from coronarybench.datasets import load_tree
from coronarybench.sim import CpuSim, MotionSpec, SimConfig, build_scene, load_guidewire, make_case
from coronarybench.sim.neighbours import anchor_walk
from coronarybench.sim.walls import place_local_pieces, placement_options


def placement_args(sim: CpuSim) -> tuple:
    """CpuSim's placement arguments at the current pose (its samples, as _place_walls)."""
    pool = sim.scene.pool
    start, direction = sim.segment_frames()
    along = sim._fractions * sim._seg_len[pool.segment][:, None]
    samples = start[pool.segment][:, None, :] + along[..., None] * direction[pool.segment][:, None]
    return sim.placement_inputs(sim.time, samples, direction[pool.segment])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--case", default="synthetic:test/6")
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--blend", default="0,0.1", help="wall_blend_mm values (comma-separated)")
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args()
    blends = [float(b) for b in args.blend.split(",")]
    config, motion = SimConfig(), MotionSpec()
    scene = build_scene(None, load_guidewire("workhorse"), motion, config)
    sim = CpuSim(scene, case=make_case(load_tree(args.case), motion, config))
    for a in random_actions(np.random.default_rng(0), args.steps):
        sim.step(a)
    call, options = placement_args(sim), placement_options(sim.config)
    spent = dict.fromkeys(blends, 0.0)
    for _ in range(args.repeats):
        for b in blends:
            t0 = time.perf_counter()
            place_local_pieces(*call, **{**options, "blend_mm": b})
            spent[b] += time.perf_counter() - t0
    t0 = time.perf_counter()
    n_ctrl = 5
    for a in random_actions(np.random.default_rng(1), n_ctrl):
        sim.step(a)
    ctrl = (time.perf_counter() - t0) / n_ctrl
    per_step = config.substeps  # one placement per substep
    print(
        f"{args.case}, {sim.scene.pool.n_pieces} pieces x {call[0].shape[1]} samples x "
        f"{call[3].shape[1]} candidates; control step {ctrl * 1e3:.0f} ms "
        f"({per_step} placements, default config)"
    )
    print("| wall_blend_mm | ms per placement | ratio to first | per control step (% of it) |")
    print("|---:|---:|---:|---:|")
    base = spent[blends[0]]
    for b in blends:
        ms = spent[b] / args.repeats * 1e3
        share = 100.0 * ms * per_step / (ctrl * 1e3)
        print(f"| {b:g} | {ms:.3f} | {spent[b] / base:.2f} | {share:.0f} % |")
    # The candidate refresh (every `refresh` placements): the anchor walks of geodesic_walk.
    mid = call[0][:, call[0].shape[1] // 2]
    centers, case = sim.case.centers_at(sim.time), sim.case
    print("\n| geodesic_walk | ms per candidate refresh | per control step (% of it) |")
    print("|---|---:|---:|")
    for name in ("greedy", "path"):
        t0 = time.perf_counter()
        for _ in range(args.repeats):
            anchor_walk(name)(mid, centers, case.radii, case.neighbours)
        ms = (time.perf_counter() - t0) / args.repeats * 1e3
        share = 100.0 * ms * per_step / sim._refresh / (ctrl * 1e3)
        print(f"| {name} | {ms:.2f} | {share:.0f} % |")


if __name__ == "__main__":
    main()
