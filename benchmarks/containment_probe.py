"""Where does the wire leave the lumen? Replays sim_cpu.py's random policy on one case and dumps
every control step whose penetration exceeds a threshold: the worst wire point's segment and
position along it, the local wall piece(s) serving it, how far the point is through that
piece's plane, and the piece's contacts with their forces.

    .venv/bin/python benchmarks/containment_probe.py synthetic:test/5 [--steps 400] [--over 0.3]
    .venv/bin/python benchmarks/containment_probe.py synthetic:test/1 --steps 40 --substeps-at 39
        # and every substep of control step 39: how the worst point got out
    .venv/bin/python benchmarks/containment_probe.py synthetic:test/6 --set geodesic_reach_mm=0
        # with a SimConfig override (and --wire NAME for another guidewire)
    .venv/bin/python benchmarks/containment_probe.py synthetic:test/7 --steps 1000 --episode 500
        # sim_cpu.py --steps 1000 --episode 500 --workers 1: a reset every 500 steps
"""

from __future__ import annotations

import argparse
import functools
import itertools

import mujoco
import numpy as np
from sim_cpu import parse_settings

from coronarybench.cli.bench import random_actions
from coronarybench.datasets import load_tree
from coronarybench.sim import CpuSim, MotionSpec, SimConfig, build_scene, load_guidewire, make_case
from coronarybench.sim.walls import lumen_wall
from coronarybench.vessels import shapes

UN_TO_N = 1e-6


def _worst_point(sim: CpuSim) -> tuple[float, int, float, np.ndarray]:
    """(penetration, segment, fraction along it, point) of the wire's most outward point."""
    start, d = sim.segment_frames()
    best = (-np.inf, 0, 0.0, start[0])
    f = np.linspace(0.0, 1.0, 13)
    for i, length in enumerate(sim._seg_len):
        pts = start[i] + (length * f)[:, None] * d[i]
        sd = sim.case.signed_distance(pts, sim.time) + sim.scene.chain.radius
        j = int(np.argmax(sd))
        if sd[j] > best[0]:
            best = (float(sd[j]), i, float(f[j]), pts[j])
    return best


def _dump(sim: CpuSim, k: int, pen: float) -> None:
    m, data, pool = sim.model, sim.data, sim.scene.pool
    _, i, frac, p = _worst_point(sim)
    start, d = sim.segment_frames()
    t = sim.time
    _, n, _ = lumen_wall(
        p[None], sim.case.centers_at(t), sim.case.radii, sim.case.tangents, sim.case.catheter_at(t)
    )
    pieces = [q for q in np.flatnonzero(pool.segment == i) if pool.f0[q] <= frac <= pool.f1[q]]
    print(
        f"step {k}: {pen:.3f} mm out at segment {i}/{sim.n_seg} (length "
        f"{sim._seg_len[i]:.2f} mm, fraction {frac:.2f}); segment·wall normal {d[i] @ n[0]:.2f}"
    )
    names = {f"wall{q}" for q in pieces}
    for q in pieces:
        mq = data.mocap_quat[sim._wall_mocap[q]]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, mq)
        inward = rot.reshape(3, 3)[:, 2]  # +z of a piece faces the lumen
        height = (p - data.mocap_pos[sim._wall_mocap[q]]) @ inward
        print(
            f"  piece {q} [{pool.f0[q]:.2f}, {pool.f1[q]:.2f}]: plane·wall normal "
            f"{-inward @ n[0]:.3f}, point {height:.3f} mm above the plane"
        )
    force = np.zeros(6)
    for c in range(data.ncon):
        con = data.contact[c]
        g = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, x) for x in (con.geom1, con.geom2)}
        if g & names:
            mujoco.mj_contactForce(m, data, c, force)
            print(
                f"  contact {sorted(g)}: dist {con.dist:.3f} mm, normal force "
                f"{force[0] * UN_TO_N:.2f} N"
            )


def _substep_line(sim: CpuSim, counter: itertools.count) -> None:
    """One line per substep: the worst point and the planes of the pieces serving it."""
    j = next(counter)
    mujoco.mj_kinematics(sim.model, sim.data)  # mj_step leaves the pre-step poses in xpos
    pen, i, frac, p = _worst_point(sim)
    t = sim.time
    _, n, _ = lumen_wall(
        p[None], sim.case.centers_at(t), sim.case.radii, sim.case.tangents, sim.case.catheter_at(t)
    )
    pool, data = sim.scene.pool, sim.data
    out = []
    for q in np.flatnonzero(pool.segment == i):
        if pool.f0[q] <= frac <= pool.f1[q]:
            inward = _inward(sim, [q])[0]
            height = (p - data.mocap_pos[sim._wall_mocap[q]]) @ inward
            out.append(
                f"piece {q}: n·wall {-inward @ n[0]:+.2f}, above {height:+.3f}, {_source(sim, q)}"
            )
    force, top = np.zeros(6), (0.0, "")
    for c in range(data.ncon):  # the largest contact force of this substep, and its piece
        mujoco.mj_contactForce(sim.model, data, c, force)
        if force[0] * UN_TO_N > top[0]:
            names = (data.contact[c].geom1, data.contact[c].geom2)
            g = [mujoco.mj_id2name(sim.model, mujoco.mjtObj.mjOBJ_GEOM, x) for x in names]
            top = (force[0] * UN_TO_N, next((x for x in g if x.startswith("wall")), ""))
    if top[1]:  # how the loaded piece faces its neighbours, and how near it is to a joint
        q = int(top[1][4:])
        inward = _inward(sim, [q - 1, q, q + 1] if 0 < q < pool.n_pieces - 1 else [q, q, q])
        joints = sim.segment_frames()[0]
        gap = np.abs((joints - data.mocap_pos[sim._wall_mocap[q]]) @ inward[1]).min()
        out.append(
            f"{top[1]}: n·n(prev) {inward[1] @ inward[0]:+.2f}, n·n(next) "
            f"{inward[1] @ inward[2]:+.2f}, plane {gap:.2f} mm from the nearest joint"
        )
    print(
        f"  substep {j:2d}: {pen:+.3f} mm at segment {i} ({frac:.2f}); max contact "
        f"{top[0]:.2f} N ({top[1]}); " + "; ".join(out)
    )


def _source(sim: CpuSim, q: int) -> str:
    """Which ball gave piece q its wall: a flip between two balls (a crease of the union of
    balls, e.g. a side branch's lip) shows as the ball and branch changing substep by substep."""
    b = int(sim.piece_ball[q])
    if b < 0:
        return "catheter"
    tree = sim.case.tree
    return f"ball {b} ({tree.branch_names[tree.branch[b]]})"


def _inward(sim: CpuSim, pieces: list[int]) -> np.ndarray:
    """(len(pieces), 3) lumen-facing normals (+z) of the pieces' current poses."""
    rot = np.zeros(9)
    out = []
    for q in pieces:
        mujoco.mju_quat2Mat(rot, sim.data.mocap_quat[sim._wall_mocap[q]])
        out.append(rot.reshape(3, 3)[:, 2].copy())
    return np.asarray(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("case")
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--over", type=float, default=0.3, help="dump steps beyond this (mm)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episode", type=int, default=0, help="reset every N control steps")
    ap.add_argument("--substeps-at", type=int, default=-1, help="trace this control step")
    ap.add_argument("--wire", default="workhorse")
    ap.add_argument("--set", action="append", default=[], help="SimConfig field=value (repeatable)")
    args = ap.parse_args()
    config, motion = SimConfig(**parse_settings(args.set)), MotionSpec()
    free = build_scene(None, load_guidewire(args.wire), motion, config)
    tree = shapes.SHAPES[args.case]() if args.case in shapes.SHAPES else load_tree(args.case)
    sim = CpuSim(free, case=make_case(tree, motion, config))
    actions = random_actions(np.random.default_rng(args.seed), args.steps)  # sim_cpu.run's
    worst = -np.inf
    for k, a in enumerate(actions):
        if args.episode > 0 and k > 0 and k % args.episode == 0:
            sim.reset()  # as sim_cpu.run --episode
        if k == args.substeps_at:
            print(f"step {k}, action {np.round(a, 2)}:")
            sim.step(a, functools.partial(_substep_line, sim, itertools.count()))
        else:
            sim.step(a)
        if not sim.is_finite():
            print(f"step {k}: unstable")
            break
        pen = sim.penetration()
        worst = max(worst, pen)
        if pen > args.over:
            _dump(sim, k, pen)
    print(f"max penetration {worst:.3f} mm over {args.steps} control steps")


if __name__ == "__main__":
    main()
