"""One CoronaryNav episode on CPU MuJoCo: observation, Eq. 3 reward, termination, metrics.

Points in the observation are relative to the guidewire tip (mm, vessel frame at time t): the
tip is where the policy acts, so tip-relative coordinates make the observation invariant to
where the case sits in space and to the rigid part of the displacement field, and the
target enters as the vector still to go. The centerline and target move with the field
(Case.centers_at(t)). The maths is nav_math's (shared with the MJX backend).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coronarybench.sim import CpuSim, MotionSpec, build_scene, load_guidewire
from coronarybench.sim.contact_load import MODEL_FORCE_PER_N, control_step_load
from coronarybench.sim.scene import wire_geom_segments
from coronarybench.tasks import nav_math
from coronarybench.tasks.config import NavConfig
from coronarybench.vessels.arrays import geodesic_to_node, tree_arrays
from coronarybench.vessels.tree import VesselTree

UN_TO_N = 1.0 / MODEL_FORCE_PER_N  # model force unit g·mm/s² in N


def resample_from_tip(points: np.ndarray, n: int, spacing: float) -> np.ndarray:
    """(n, 3) points along a polyline (proximal -> distal) at `spacing` mm from its distal end."""
    return nav_math.resample_from_tip(np, points, n, spacing)


@dataclass
class Target:
    """The target node of an episode and its planned path quantities."""

    node: int
    path: np.ndarray  # nodes inlet -> target
    on_path: np.ndarray  # (n_nodes,) node j's segment parent[j] -> j is on the planned path
    dist: np.ndarray  # (n_nodes,) geodesic distance of every node to the target (mm)


class NavSim:
    """A CpuSim for one vessel case plus the per-step CoronaryNav quantities."""

    def __init__(self, tree: VesselTree, config: NavConfig) -> None:
        import mujoco

        self._mj = mujoco
        self.tree = tree
        self.config = config
        motion = MotionSpec() if config.motion == "cardiac" else MotionSpec.static()
        if config.motion == "cardiac" and config.motion_scale != 1.0:
            motion = motion.scaled(config.motion_scale)
        scene = build_scene(tree, load_guidewire(config.guidewire), motion, config.sim)
        self.sim = CpuSim(scene)
        self.case = self.sim.case
        self.arrays = tree_arrays(tree)
        m = self.sim.model
        self._rot_qpos = int(
            m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "rotate")]
        )
        # Wire segment of every geom (-1: walls) and the segments of the distal `tip_length_mm`.
        lengths = np.asarray(scene.chain.length)
        from_tip = np.cumsum(lengths[::-1])[::-1] - lengths  # distance tip -> segment's distal end
        self._geom_seg = wire_geom_segments(scene, m)
        self._tip_seg = from_tip < config.tip_length_mm
        self._force = np.zeros(6)
        self._substep_forces: list[np.ndarray] = []
        self._step_forces = (0.0, 0.0)

    def target(self, node: int) -> Target:
        path = self.tree.path_to_inlet(int(node))
        on_path = np.zeros(self.tree.n_nodes, dtype=bool)
        on_path[path[1:]] = True
        return Target(int(node), path, on_path, geodesic_to_node(self.tree, int(node)))

    def reset(self, roll: float = 0.0) -> None:
        """Wire back in the catheter; `roll` (rad) turns the J-tip about the wire axis."""
        self.sim.reset()
        self._step_forces = (0.0, 0.0)
        if roll:
            self.sim.data.qpos[self._rot_qpos] = roll
            self._mj.mj_forward(self.sim.model, self.sim.data)

    # ------------------------------------------------------------- per-step quantities
    def centers(self) -> np.ndarray:
        return self.case.centers_at(self.sim.time)

    def remaining(self, tgt: Target, tip: np.ndarray, centers: np.ndarray) -> tuple[float, int]:
        """Remaining centerline path to the target (mm) and the segment the tip projects onto."""
        a = self.arrays
        j, _, _ = nav_math.centerline_projection(np, centers, a.parent, a.valid, tip)
        rem = nav_math.remaining_path(np, centers, a.parent, a.valid, tgt.dist, tip)
        return float(rem), int(j)

    def step(self, action: np.ndarray) -> None:
        """One control step; contact forces are sampled after every substep (contact_forces)."""
        self._substep_forces.clear()
        self.sim.step(action, self._sample_forces)
        load = control_step_load(np, np.asarray(self._substep_forces), self.config.sim.force_cap_n)
        self._step_forces = (float(load.max()), float(load[self._tip_seg].max(initial=0.0)))

    def _sample_forces(self) -> None:
        d, m = self.sim.data, self.sim.model
        now = np.zeros(len(self._tip_seg))
        for i in range(d.ncon):
            c = d.contact[i]
            seg = max(self._geom_seg[c.geom1], self._geom_seg[c.geom2])
            if seg >= 0:
                self._mj.mj_contactForce(m, d, i, self._force)
                now[seg] = max(now[seg], float(np.linalg.norm(self._force[:3])) * UN_TO_N)
        self._substep_forces.append(now)

    def contact_forces(self) -> tuple[float, float]:
        """(wall load on the wire, on the distal tip) in N over the last control step: per wire
        segment the capped mean of its largest contact force of every substep
        (contact_load.control_step_load, which says why), then the largest segment. The MJX
        backend's SimState.seg_force is the same quantity."""
        return self._step_forces

    def observation(self, tgt: Target, last_action: np.ndarray) -> dict[str, np.ndarray]:
        """Structured observation parts (tip-relative mm) and the privileged state."""
        cfg = self.config
        wire = self.sim.wire_points()
        tip = wire[-1]
        centers = self.centers()
        near = nav_math.nearest_centerline_points(
            np, centers, np.ones(len(centers), dtype=bool), tip, cfg.n_centerline
        )
        if len(near) < cfg.n_centerline:
            near = np.vstack([near, np.repeat(near[-1:], cfg.n_centerline - len(near), axis=0)])
        parts = {
            "wire": resample_from_tip(wire, cfg.n_wire, cfg.wire_spacing_mm) - tip,
            "centerline": near - tip,
            "target": centers[tgt.node] - tip,
        }
        if cfg.include_last_action:
            parts["last_action"] = np.asarray(last_action, dtype=np.float64)
        return parts


def flatten(parts: dict[str, np.ndarray]) -> np.ndarray:
    """The flat float32 observation (wire, centerline, target, [last action]); finite always."""
    keys = ("wire", "centerline", "target", "last_action")
    flat = np.concatenate([np.ravel(parts[k]) for k in keys if k in parts]).astype(np.float32)
    return np.nan_to_num(flat, nan=0.0, posinf=0.0, neginf=0.0)
