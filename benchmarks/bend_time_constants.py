"""Time constants of the wire's bend joints in the compiled model: how fast the tip responds.

    python benchmarks/bend_time_constants.py
    python benchmarks/bend_time_constants.py --set sim_armature_floor=0.3

Every bend joint is a ball joint with stiffness k (EI / l, guidewire.discretize) and armature
I = armature_factor · max(k, armature_floor · max k) · dt² (scene._wire_bodies): sqrt(I / k)
is the time a joint's own spring takes to move its armature, set against the 133 ms control
step. With the floor at 1 every joint carries the shaft's armature, so the soft tip's joints
are the slowest. Reads the CPU env's MjModel (case synthetic:train/0), so it shows what the
simulator runs, not a recomputation.
"""

from __future__ import annotations

import argparse

import numpy as np

from coronarybench.cli.options import parse_overrides
from coronarybench.tasks.coronary_nav import CoronaryNavEnv


def bend_time_constants(model) -> tuple[list[str], np.ndarray]:
    """(names, sqrt(armature / stiffness) in s) of the model's ball joints named bend*."""
    import mujoco

    names, tau = [], []
    for j in range(model.njnt):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or ""
        if name.startswith("bend") and model.jnt_stiffness[j] > 0:
            arm = model.dof_armature[model.jnt_dofadr[j]]
            names.append(name)
            tau.append(np.sqrt(arm / model.jnt_stiffness[j]))
    return names, np.asarray(tau)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--set", dest="settings", action="append", default=[], help="task config")
    args = ap.parse_args()
    env = CoronaryNavEnv(dataset="synthetic", split="train", **parse_overrides(args.settings))
    env.reset(seed=0, options={"case": 0})
    sim = env._nav.sim
    names, tau = bend_time_constants(sim.model)
    step = 1.0 / sim.config.control_hz
    slow = int(np.argmax(tau))
    print(f"{len(names)} bend joints, control step {1e3 * step:.0f} ms, settings {args.settings}")
    n_slow = int(np.sum(tau > step))
    print(f"tip joint ({names[-1]}): {1e3 * tau[-1]:.0f} ms; slowest ({names[slow]}): "
          f"{1e3 * tau[slow]:.0f} ms; {n_slow} joints slower than the step")  # fmt: skip


if __name__ == "__main__":
    main()
