"""tests/sim/test_physics.py's insertion and rotation checks at other substep counts.

    .venv/bin/python benchmarks/substep_physics.py --substeps 67,45,34

The tests run SimConfig's default (67 physics steps per 7.5 Hz control step); fewer substeps
make a control step cheaper on every backend (benchmarks.md session 24), so the same checks
are printed for each count: the tip's advance over 4 s of full insertion in a straight 200 mm
vessel (the test asks >= 0.9 of the commanded 100 mm) and the J-tip's turn over 4 control
steps at half rotation speed (the test asks the commanded 0.84 rad within 0.2).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from coronarybench.sim import CpuSim, MotionSpec, SimConfig, build_scene, load_guidewire
from coronarybench.vessels import shapes


def _sim(substeps: int) -> CpuSim:
    config = dataclasses.replace(SimConfig(), substeps=substeps)
    scene = build_scene(
        shapes.straight_tube(), load_guidewire("workhorse"), MotionSpec.static(), config
    )
    return CpuSim(scene)


def advance(substeps: int, steps: int = 30) -> float:
    """Tip advance over `steps` full-speed control steps, as a fraction of the commanded."""
    sim = _sim(substeps)
    tip0 = sim.tip().copy()
    for _ in range(steps):
        sim.step([1.0, 0.0])
    commanded = 25.0 * steps / 7.5
    return float((sim.tip() - tip0)[0] / commanded) if sim.is_finite() else float("nan")


def turn(substeps: int) -> float:
    """The J-tip's turn (rad) about the wire over 4 control steps at half rotation speed."""
    sim = _sim(substeps)
    for _ in range(4):
        sim.step([0.5, 0.0])
    before = sim.tip()[1:].copy()
    for _ in range(4):
        sim.step([0.0, 0.5])
    after = sim.tip()[1:]
    cos = np.dot(before, after) / np.linalg.norm(before) / np.linalg.norm(after)
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--substeps", default="67,45,34", help="comma-separated counts")
    args = p.parse_args()
    print("| substeps | dt (ms) | tip advance / commanded | J-tip turn (rad), commanded 0.838 |")
    print("|---:|---:|---:|---:|")
    for n in (int(x) for x in args.substeps.split(",")):
        dt = 1e3 * dataclasses.replace(SimConfig(), substeps=n).timestep
        print(f"| {n} | {dt:.2f} | {advance(n):.3f} | {turn(n):.3f} |", flush=True)


if __name__ == "__main__":
    main()
