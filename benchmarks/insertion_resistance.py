"""Which contacts hold the wire back? Runs the scripted expert on one protocol episode for N
control steps, then splits the insertion slide's constraint force by contact (each contact's
force rows times their Jacobian column of the slide) and lists the largest, with where along
the wire and the planned path they are, and the path's bend radius near the tip's shaft.

    .venv/bin/python benchmarks/insertion_resistance.py --case 19 --target 0 --steps 33
    .venv/bin/python benchmarks/insertion_resistance.py --case 19 --target 0 --steps 33 --taper 0

Session 7 found the expert's stalls at ~49 mm of insertion this way: the resisting contacts
sat 26-32 mm behind the tip, where the two-section wire's full shaft stiffness began, in a
5-7 mm radius bend (pushing a beam into a bend takes EI k^2 / 2: 1.4 N at R = 5 mm).
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np
from expert_diagnose import taper_override

from coronarybench.agents import make_agent
from coronarybench.agents.expert import project_on_polyline
from coronarybench.eval.protocol import trial_seed
from coronarybench.sim.contact_load import MODEL_FORCE_PER_N
from coronarybench.tasks.coronary_nav import CoronaryNavEnv


def bend_radii(path: np.ndarray, window_mm: float = 3.0) -> list[tuple[float, float]]:
    """(start arclength, mean bend radius in mm) of consecutive `window_mm` windows."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cs = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.diff(path, axis=0) / seg[:, None]
    kappa = np.arccos(np.clip(np.sum(t[1:] * t[:-1], 1), -1, 1)) / (0.5 * (seg[1:] + seg[:-1]))
    out = []
    for s0 in np.arange(0.0, cs[-1] - window_mm, window_mm):
        m = (cs[1:-1] >= s0) & (cs[1:-1] < s0 + window_mm)
        if m.any():
            out.append((float(s0), 1.0 / max(float(kappa[m].mean()), 1e-6)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--split", default="test")
    ap.add_argument("--case", type=int, default=19)
    ap.add_argument("--target", type=int, default=0)
    ap.add_argument("--trial", type=int, default=0)
    ap.add_argument("--steps", type=int, default=33)
    ap.add_argument("--taper", type=float, default=None, help="override taper_length_mm (mm)")
    args = ap.parse_args()
    env = CoronaryNavEnv(dataset="synthetic", split=args.split, **taper_override(args.taper))
    agent = make_agent("expert")
    seed = trial_seed(0, env.cases.names[args.case], args.target, args.trial)
    obs, info = env.reset(seed=seed, options={"case": args.case, "target": args.target})
    agent.reset(seed)
    for _ in range(args.steps):
        obs, _, term, trunc, info = env.step(agent.act(obs, info))
        if term or trunc:
            break
    sim = env._nav.sim
    m, d = sim.model, sim.data
    path, tip = np.asarray(info["planned_path"]), np.asarray(info["tip"])
    wire = np.asarray(info["wire_points"])[::-1]  # tip first
    from_tip = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wire, axis=0), axis=1))])
    jac = np.zeros((d.nefc, m.nv))
    mujoco.mju_sparse2dense(jac, d.efc_J, d.efc_J_rownnz, d.efc_J_rowadr, d.efc_J_colind)
    slide = jac[:, 0] * d.efc_force  # generalized force of every constraint row on the slide
    s_tip, _ = project_on_polyline(path, tip)
    print(f"after {args.steps} steps: insertion {info['insertion_mm']:.1f} mm, tip at s "
          f"{s_tip:.1f} mm; drive {d.actuator_force[0] / MODEL_FORCE_PER_N:+.3f} N, contacts on "
          f"the slide {slide.sum() / MODEL_FORCE_PER_N:+.3f} N ({d.ncon} contacts)")  # fmt: skip
    rows = []
    f6 = np.zeros(6)
    elliptic = m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    for i in range(d.ncon):
        c = d.contact[i]
        # pyramidal cone: 2 (dim - 1) rows per contact; elliptic: dim rows
        n_rows = c.dim if elliptic or c.dim == 1 else 2 * (c.dim - 1)
        mujoco.mj_contactForce(m, d, i, f6)
        s, dist = project_on_polyline(path, c.pos)
        k = int(np.argmin(np.linalg.norm(wire - c.pos, axis=1)))
        rows.append((slide[c.efc_address : c.efc_address + n_rows].sum(), f6[0], from_tip[k], s))
    print("| on the slide (N) | normal (N) | behind the tip (mm) | path s (mm) |")
    print("|---:|---:|---:|---:|")
    for on_slide, normal, behind, s in sorted(rows)[:8]:
        print(f"| {on_slide / MODEL_FORCE_PER_N:+.4f} | {normal / MODEL_FORCE_PER_N:.4f} | "
              f"{behind:.1f} | {s:.1f} |")  # fmt: skip
    radii = " ".join(f"{s0:.0f}:{r:.0f}" for s0, r in bend_radii(path) if s0 < s_tip)
    print(f"path bend radius (mm) per 3 mm window up to the tip, start:R — {radii}")


if __name__ == "__main__":
    main()
