"""How the J-tip turns when the wire is rolled at its proximal end (torque response).

    .venv/bin/python benchmarks/roll_response.py --dataset synthetic --split test --cases 0,1,2
    .venv/bin/python benchmarks/roll_response.py --dataset shape:curved --cases 0

Per case (static walls, no initial roll, target 0's episode): insert at full speed for
`--insert` control steps, then roll at `--speed` (1: full, +pi rad/s) for `--steps` steps with the
insertion held. The tip's roll is the bend of the tip direction about the shaft (the chord
6 mm back), summed step by step about the current shaft (no fixed frame). Ratio = tip roll /
proximal roll: 1 is one-to-one, a negative ratio means the J-tip turned the other way.

`--joints universal` is a what-if: every ball joint of the wire becomes two hinges (bending
only, no twist), patched into the scene builder for this process, to tell the joints' torsional
compliance apart from the wire's whip in the vessel (CPU MuJoCo only; not a supported model).
`--twist-damping F` is another: the damping of every ball joint's twist dof (about the
segment's axis) x F, its bending dofs kept (patched into the compiled model).
"""

from __future__ import annotations

import argparse
import re

import mujoco
import numpy as np

import coronarybench.sim.scene as scene
from coronarybench.agents.expert import shaft_and_bend
from coronarybench.cli.options import parse_overrides
from coronarybench.tasks.coronary_nav import CoronaryNavEnv

NM_PER_MODEL_TORQUE = 1e-9  # g·mm²/s² -> N·m (sim/guidewire.py's units)


def use_universal_joints() -> None:
    """Patch the scene builder: each wire ball joint -> hinges about x and y (same k, damping)."""
    ball = re.compile(r'<joint name="(bend\d+)" type="ball" (.*)/>')
    build = scene._wire_bodies  # noqa: SLF001 (a what-if of this benchmark only)

    def patched(*args, **kwargs) -> list[str]:
        out = []
        for line in build(*args, **kwargs):
            m = ball.fullmatch(line)
            out += (
                [f'<joint name="{m[1]}{a}" type="hinge" axis="{ax}" {m[2]}/>'
                 for a, ax in (("x", "1 0 0"), ("y", "0 1 0"))]
                if m else [line]
            )  # fmt: skip
        return out

    scene._wire_bodies = patched  # noqa: SLF001


def scale_twist_damping(factor: float) -> None:
    """Patch Scene.model: each wire ball joint's twist dof (local z) gets damping x factor."""
    compile_model = scene.Scene.model

    def patched(self):
        m = compile_model(self)
        ball = np.flatnonzero(m.jnt_type == mujoco.mjtJoint.mjJNT_BALL)
        m.dof_damping[m.jnt_dofadr[ball] + 2] *= factor
        return m

    scene.Scene.model = patched


def static_env(dataset: str, split: str, settings: list[str]) -> CoronaryNavEnv:
    """The CPU env with static walls and no initial roll, `--set` overrides on top."""
    return CoronaryNavEnv(
        dataset=dataset,
        split=split,
        **{"motion": "static", "random_initial_rotation": False} | parse_overrides(tuple(settings)),
    )


def roll_response(
    env: CoronaryNavEnv,
    case: int,
    insert: int,
    steps: int,
    speed: float = 1.0,
    settle: int = 0,
    roll_damping: float = 1.0,
) -> dict[str, float]:
    """Proximal and tip roll (rad) over `steps` roll steps at `speed` (of full) after `insert`
    pushes; `settled`: the tip's roll after `settle` more steps with no command (what a lag
    gives back, where the wound-up shaft still turns the tip). `roll_damping` scales every ball
    joint's damping after the insertion: the roll then starts from the same wire shape.
    `jump`: the tip's largest turn in one step (a whip shows as turns far above the command's)."""
    _, info = env.reset(seed=0, options={"case": case, "target": 0})
    sim = env._nav.sim  # noqa: SLF001 (a benchmark reads the simulator's hinge)
    adr = sim.model.jnt_qposadr[mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_JOINT, "rotate")]
    for _ in range(insert):
        info = env.step(np.array([1.0, 0.0]))[4]
    act = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_ACTUATOR, "rotate")
    if roll_damping != 1.0:
        m = sim.model
        ball = np.flatnonzero(m.jnt_type == mujoco.mjtJoint.mjJNT_BALL)
        dofs = (m.jnt_dofadr[ball][:, None] + np.arange(3)).ravel()
        kept = m.dof_damping.copy()  # the model may serve the next case's episode too
        m.dof_damping[dofs] *= roll_damping
    q0, tip_roll, (_, prev) = float(sim.data.qpos[adr]), 0.0, shaft_and_bend(info)
    torque, out, jump = 0.0, {}, 0.0
    for i in range(steps + settle):
        info = env.step(np.array([0.0, speed if i < steps else 0.0]))[4]
        if i < steps:
            torque += float(sim.data.actuator_force[act]) * NM_PER_MODEL_TORQUE / steps
        shaft, bend = shaft_and_bend(info)
        prev = prev - shaft * (prev @ shaft)
        turned = float(np.arctan2(np.cross(prev, bend) @ shaft, prev @ bend))
        tip_roll += turned
        jump = max(jump, abs(turned))
        prev = bend
        if i == steps - 1:
            proximal = float(sim.data.qpos[adr]) - q0
            out = {"proximal": proximal, "tip": tip_roll, "ratio": tip_roll / proximal}
    if roll_damping != 1.0:
        m.dof_damping[:] = kept
    return {**out, "torque": torque, "settled": tip_roll, "jump": jump}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--dataset", default="synthetic")
    ap.add_argument("--split", default="test")
    ap.add_argument("--cases", default="0,1,2", help="comma-separated case indices")
    ap.add_argument("--insert", type=int, default=15, help="full-speed insertion steps first")
    ap.add_argument("--steps", type=int, default=20, help="roll steps")
    ap.add_argument("--speed", type=float, default=1.0, help="roll command (1: +pi rad/s)")
    ap.add_argument("--settle", type=int, default=0, help="steps with no command after the roll")
    ap.add_argument("--roll-damping", type=float, default=1.0, help="bend damping x F, roll only")
    ap.add_argument("--set", dest="settings", action="append", default=[], help="task config")
    ap.add_argument("--joints", choices=["ball", "universal"], default="ball")
    ap.add_argument("--twist-damping", type=float, default=1.0, help="twist dof damping x F")
    args = ap.parse_args()
    if args.joints == "universal":
        use_universal_joints()
    if args.twist_damping != 1.0:
        scale_twist_damping(args.twist_damping)
    env = static_env(args.dataset, args.split, args.settings)
    print(
        f"Command: python benchmarks/roll_response.py --dataset {args.dataset} "
        f"--split {args.split} --cases {args.cases} --insert {args.insert} --steps {args.steps}"
        + "".join(f" --set {s}" for s in args.settings)
        + (" --joints universal" if args.joints == "universal" else "")
        + (f" --twist-damping {args.twist_damping:g}" if args.twist_damping != 1.0 else "")
        + (f" --speed {args.speed:g}" if args.speed != 1.0 else "")
        + (f" --settle {args.settle}" if args.settle else "")
        + (f" --roll-damping {args.roll_damping:g}" if args.roll_damping != 1.0 else "")
    )
    settled = f" tip roll after {args.settle} still steps (rad) |" if args.settle else ""
    print(
        "| case | proximal roll (rad) | tip roll (rad) | ratio | drive torque (N·m) | largest "
        f"tip turn in one step (rad; commanded {args.speed * np.pi / 7.5:.2f}) |{settled}"
    )
    print("|---|---:|---:|---:|---:|---:|" + ("---:|" if args.settle else ""))
    for c in (int(x) for x in args.cases.split(",")):
        r = roll_response(
            env, c, args.insert, args.steps, args.speed, args.settle, args.roll_damping
        )
        print(
            f"| {env.cases.names[c]} | {r['proximal']:+.2f} | {r['tip']:+.2f} "
            f"| {r['ratio']:+.2f} | {r['torque']:.2e} | {r['jump']:.2f} |"
            + (f" {r['settled']:+.2f} |" if args.settle else ""),
            flush=True,
        )


if __name__ == "__main__":
    main()
