"""Where a wall-force error of the random policy comes from: one CPU episode, one control step.

    python benchmarks/force_probe.py --episode 0 --step 183      # cpu_stability.py's episode 0

Replays episode `--episode` of `cpu_stability.py` (reset seed and random actions seeded alike)
up to the step before `--step`, copies the env, and runs step `--step` from the copy: as run,
without rotation, without insertion, with no action, and as run with the model changed on the
copy only (the contacts' or the wire joints' damping x 4, the contacts' x 0.5; the rotation or
the insertion drive off, that proximal joint free, so a stored twist or push is let go), with
the walls stopped or at half speed from this step on, and with the planes carrying their
walls' velocity or without it (SimConfig.wall_velocity: off, both ways, approaching or
receding walls only; "as run" is the env's own setting). For
each it prints the
task's wall load (the capped mean over substeps, `contact_load.control_step_load`) of the worst
segment and how its substep forces are spread. For the step as run it then prints that
segment's mean wall force as a magnitude and as a vector (a press keeps one direction, a rattle
between opposite walls cancels), whether the segment's chord fits the lumen's bend, and every
substep's contacts of the segment and its neighbours: wall piece, depth (mm, < 0 inside the
piece), contact normal and force (N).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from take_off_probe import snapshot  # benchmarks/ is the script's folder, so on sys.path


class SlowClock:
    """A case whose motion runs at `rate` from time t0 on (0: the walls stop where they are)."""

    def __init__(self, case, t0: float, rate: float) -> None:
        self._case, self._t0, self._rate = case, t0, rate

    def __getattr__(self, name: str):
        return getattr(self._case, name)

    def _t(self, t: float) -> float:
        return self._t0 + self._rate * (t - self._t0)

    def centers_at(self, t: float, index=None):
        return self._case.centers_at(self._t(t), index)

    def catheter_at(self, t: float):
        return self._case.catheter_at(self._t(t))

    def signed_distance(self, points, t: float):
        return self._case.signed_distance(points, self._t(t))


def _segment_geometry(nav, s: int) -> None:
    """The rigid segment against its lumen: does its chord fit the bend it lies in?

    A straight segment of length l in a bend of radius R stands off the bend's arc by its
    sagitta l² / 8R; it fits only where that is below the free width 2r - d (SimConfig's
    segment-length rule)."""
    start, direction = nav.sim.segment_frames()
    length = float(nav.sim._seg_len[s])
    ends = np.stack(
        [start[s], start[s] + 0.5 * length * direction[s], start[s] + length * direction[s]]
    )
    centers, radii = nav.centers(), nav.tree.radii
    near = [int(np.argmin(np.linalg.norm(centers - p, axis=1))) for p in ends]
    c = centers[near]
    a, b, e = np.linalg.norm(c[1] - c[0]), np.linalg.norm(c[2] - c[1]), np.linalg.norm(c[2] - c[0])
    area = 0.5 * np.linalg.norm(np.cross(c[1] - c[0], c[2] - c[0]))
    bend = a * b * e / (4.0 * area) if area > 1e-9 else np.inf  # Menger: circle through three
    r = float(radii[near].min())
    free = 2.0 * (r - nav.sim.scene.chain.radius)
    off = [float(np.linalg.norm(p - q)) for p, q in zip(ends, c, strict=True)]
    print(
        f"\nsegment {s}: {length:.1f} mm; lumen radius {r:.2f} mm at its nodes {near}; centerline "
        f"bend radius there {bend:.1f} mm; sagitta {length**2 / (8 * bend):.2f} mm against a free "
        f"width of {free:.2f} mm; its ends and middle lie {np.round(off, 2).tolist()} mm off the "
        "nearest centerline node"
    )


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--episode", type=int, default=0, help="cpu_stability.py's episode index")
    p.add_argument("--step", type=int, required=True, help="the control step to look at (1-based)")
    p.add_argument("--seed", type=int, default=0, help="cpu_stability.py's --seed")
    p.add_argument("--split", default="train")
    p.add_argument("--substeps", type=int, default=30, help="substeps of contacts to print")
    p.add_argument("--set", dest="settings", action="append", default=[], help="key=value")
    args = p.parse_args(argv)
    import gymnasium
    import mujoco

    import coronarybench  # noqa: F401 (registers the env)
    from coronarybench.cli.bench import random_actions
    from coronarybench.sim.contact_load import MODEL_FORCE_PER_N, control_step_load

    UN_TO_N = 1.0 / MODEL_FORCE_PER_N  # noqa: N806

    from coronarybench.cli.options import parse_overrides

    overrides = parse_overrides(tuple(args.settings))
    env = gymnasium.make(
        "coronarybench/CoronaryNav-v0", dataset="synthetic", split=args.split, **overrides
    )
    base = env.unwrapped
    i = args.seed + args.episode
    env.reset(seed=i)
    actions = random_actions(np.random.default_rng(i), base.config.max_steps)
    for k, a in enumerate(actions[: args.step - 1]):
        *_, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            raise SystemExit(f"the episode ended at step {k + 1}, before step {args.step}")
    a = actions[args.step - 1]
    print(f"{base.cases.names[base._case]}, step {args.step}, action {np.round(a, 2).tolist()}")
    before = snapshot(base)
    cap = base.config.sim.force_cap_n
    worst = None

    def more_contact_damping(model) -> None:  # every contact pair's damping ratio x 4
        model.pair_solref[:, 1] *= 4.0

    def stiff_more_damping(model) -> None:
        # MuJoCo's direct solref (-k, -b) gives aref = -b v - k imp x with k = 1/tc^2 and
        # b = 2/tc for (tc, dampratio 1), the stiffest that (tc, 1) allows: keep k, b x 4.
        tc = model.pair_solref[:, 0].copy()
        tc = np.maximum(tc, 2.0 * model.opt.timestep)  # MuJoCo's floor for the (tc, d) form
        model.pair_solref[:, 0] = -1.0 / tc**2
        model.pair_solref[:, 1] = -8.0 / tc

    def drive_off(name: str):
        def change(model) -> None:  # the proximal joint turns / slides freely
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            model.actuator_gainprm[i, :] = 0.0
            model.actuator_biasprm[i, :] = 0.0

        return change

    def more_joint_damping(model) -> None:  # the wire's joint damping x 4
        model.dof_damping[:] *= 4.0

    def less_damping_same_stiffness(model) -> None:  # direct solref: k kept, b x 0.5
        tc = np.maximum(model.pair_solref[:, 0].copy(), 2.0 * model.opt.timestep)
        model.pair_solref[:, 0] = -1.0 / tc**2
        model.pair_solref[:, 1] = -1.0 / tc

    def lighter_joints(model) -> None:  # the bend joints' armature x 0.1, damping kept critical
        bend = np.flatnonzero(model.jnt_type[model.dof_jntid] == mujoco.mjtJoint.mjJNT_BALL)
        model.dof_armature[bend] *= 0.1
        model.dof_damping[bend] *= np.sqrt(0.1)

    def wall_velocity(mode: str):
        def change(env_k) -> None:  # the planes carry their wall's velocity (moving_wall_shift)
            sim = env_k._nav.sim
            sim.config = dataclasses.replace(sim.config, wall_velocity=mode)

        return change

    def on_model(change_model):
        return lambda env_k: change_model(env_k._nav.sim.model)

    def motion_rate(rate: float):
        def change(env_k) -> None:  # the walls' clock runs at `rate` from this step on
            nav = env_k._nav
            nav.sim.case = nav.case = SlowClock(nav.sim.case, nav.sim.time, rate)

        return change

    for label, act, change in (
        ("as run", a, None),
        ("no rotation", (a[0], 0.0), None),
        ("no insertion", (0.0, a[1]), None),
        ("no action", (0.0, 0.0), None),
        ("contact damping x4", a, on_model(more_contact_damping)),
        ("contact damping x4, same stiffness", a, on_model(stiff_more_damping)),
        ("joint damping x4", a, on_model(more_joint_damping)),
        ("rotation drive off (wire unwinds)", a, on_model(drive_off("rotate"))),
        ("insertion drive off", a, on_model(drive_off("insert"))),
        ("walls stopped (motion frozen)", a, motion_rate(0.0)),
        ("motion at half speed", a, motion_rate(0.5)),
        ("contact damping x0.5, same stiffness", a, on_model(less_damping_same_stiffness)),
        ("bend armature x0.1", a, on_model(lighter_joints)),
        ("wall velocity off (before session 22)", a, wall_velocity("off")),
        ("wall velocity, both ways", a, wall_velocity("both")),
        ("wall velocity, approaching walls", a, wall_velocity("approach")),
        ("wall velocity, receding walls", a, wall_velocity("recede")),
    ):
        env_k = snapshot(before)
        if change is not None:
            change(env_k)
        ins = env_k._nav.sim.insertion
        env_k.step(np.asarray(act, dtype=float))
        f = np.asarray(env_k._nav._substep_forces)  # (substeps, segments) N
        load = control_step_load(np, f, cap)
        s = int(load.argmax())
        worst = s if worst is None else worst
        col = f[:, s]
        print(
            f"  {label:34s} load {load.max():.2f} N on segment {s} of {f.shape[1]}; its substeps: "
            f"{int((col > 1.0).sum())} over 1 N, {int((col >= cap).sum())} at the {cap:g} N cap, "
            f"max {col.max():.1f} N; insertion {env_k._nav.sim.insertion - ins:+.2f} mm; "
            f"pen {env_k._nav.sim.penetration():+.2f} mm; {env_k._check_error()[1] or 'no error'}"
        )
    env_k = snapshot(before)
    nav = env_k._nav
    m, d = nav.sim.model, nav.sim.data
    seg_of, f6, rows = nav._geom_seg, np.zeros(6), []  # rows: one list per substep
    net, size = np.zeros(3), 0.0  # the worst segment's wall forces: vector sum, magnitudes

    def forces() -> None:
        nonlocal net, size
        got = []
        for j in range(d.ncon):
            c = d.contact[j]
            seg = max(seg_of[c.geom1], seg_of[c.geom2])
            if abs(seg - worst) <= 1:
                mujoco.mj_contactForce(m, d, j, f6)
                wall = c.geom2 if seg_of[c.geom1] >= 0 else c.geom1
                n = np.round(c.frame[:3], 2).tolist()
                fn = np.linalg.norm(f6[:3]) * UN_TO_N
                got.append(f"seg {seg} piece {wall} depth {c.dist:+.3f} n {n} {fn:.2f} N")
                if seg == worst:  # contact frame -> world (frame rows are its axes)
                    net += c.frame.reshape(3, 3).T @ f6[:3] * UN_TO_N
                    size += fn
        rows.append(got)

    nav.sim.step(np.asarray(a, dtype=float), forces)
    n_sub = len(rows)
    print(
        f"\nsegment {worst}'s wall forces over the step as run, uncapped: mean magnitude "
        f"{size / n_sub:.2f} N, magnitude of the mean vector {np.linalg.norm(net) / n_sub:.2f} N "
        "(opposite impulses cancel in the second)"
    )
    _segment_geometry(nav, worst)
    print(f"\ncontacts of segments {worst - 1}-{worst + 1}, step as run:")
    for k, got in enumerate(rows[: args.substeps]):
        print(f"  substep {k}: " + ("; ".join(got) or "none"))


if __name__ == "__main__":
    main()
