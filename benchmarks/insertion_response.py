"""How far the wire goes in when pushed blind: the drive's insertion against its command.

    python benchmarks/insertion_response.py --cases 8,15 --steps 70
    python benchmarks/insertion_response.py --cases 8 --speed 0.3 --set sim_damping_ratio=0.1

Per case (static walls, no initial roll, target 0's episode): `--steps` control steps at
insertion command `--speed` (1: 25 mm/s, 3.33 mm a step) with no roll. Every `--every` steps
it prints the slide's insertion (mm) and the wall load (N, the env's `wall_force_n`). The tip
goes where the vessel leads it, not along a planned path: this measures how much of the push
the wire passes on through the bends behind the tip, not navigation.

Why: the bend joints' damping resists any change of a joint's angle, and wire that slides through
a bend that stays put in space changes its joints' angles as it goes (as a bent wire rolled in
place does, benchmarks/roll_response.py). The velocity servo's force (stall 0.5 N at full
command) then goes into that drag.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from coronarybench.tasks.coronary_nav import CoronaryNavEnv


def insertion_response(
    env: CoronaryNavEnv, case: int, steps: int, speed: float = 1.0, every: int = 5
) -> list[tuple[int, float, float]]:
    """(step, insertion mm, wall load N) every `every` steps of a blind push at `speed`."""
    env.reset(seed=0, options={"case": case, "target": 0})
    out = []
    for i in range(1, steps + 1):
        info = env.step(np.array([speed, 0.0]))[4]
        if i % every == 0 or i == steps:
            out.append((i, float(info["insertion_mm"]), float(info["wall_force_n"])))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--dataset", default="synthetic")
    ap.add_argument("--split", default="test")
    ap.add_argument("--cases", default="8,15", help="comma-separated case indices")
    ap.add_argument("--steps", type=int, default=70)
    ap.add_argument("--speed", type=float, default=1.0, help="insertion command (1: 25 mm/s)")
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--set", dest="settings", action="append", default=[], help="task config")
    args = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).parent))
    from roll_response import static_env

    env = static_env(args.dataset, args.split, args.settings)
    print(
        f"Command: python benchmarks/insertion_response.py --dataset {args.dataset} --split "
        f"{args.split} --cases {args.cases} --steps {args.steps} --speed {args.speed:g} "
        f"--every {args.every}" + "".join(f" --set {s}" for s in args.settings)
    )
    per_step = args.speed * env.config.sim.max_insertion_mm_s / env.config.control_hz
    for c in (int(x) for x in args.cases.split(",")):
        rows = insertion_response(env, c, args.steps, args.speed, args.every)
        print(f"\n{env.cases.names[c]} (commanded {per_step:.2f} mm a step)")
        print("| step | commanded (mm) | insertion (mm) | fraction | wall load (N) |")
        print("|---:|---:|---:|---:|---:|")
        for step, ins, wall in rows:
            cmd = step * per_step
            print(f"| {step} | {cmd:.0f} | {ins:.1f} | {ins / cmd:.2f} | {wall:.2f} |", flush=True)


if __name__ == "__main__":
    main()
