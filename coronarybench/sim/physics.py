"""CPU MuJoCo stepping helper: actions in, wall pieces placed every substep, wire points out."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from coronarybench.errors import InputError
from coronarybench.sim.motion import displacement
from coronarybench.sim.neighbours import anchor_walk, distinct_radii
from coronarybench.sim.scene import Case, Scene
from coronarybench.sim.walls import (
    Catheter,
    candidate_balls,
    moving_wall_shift,
    place_local_pieces,
    placement_options,
    quat_z_to,
    relative_wall_velocity,
)


class CpuSim:
    """One environment on CPU MuJoCo (float64).

    `step(action)` runs one control step: action in [-1, 1]² scales the insertion and rotation
    velocity commands; before every substep the walls are moved to where the displacement field
    puts them at the end of that substep (local pieces are also re-placed along the wire).
    """

    def __init__(
        self, scene: Scene, case: Case | None = None, candidates: int = 32, refresh: int = 8
    ) -> None:
        import mujoco

        self._mj = mujoco
        self.scene = scene
        self.config = scene.config
        self.model = scene.model()
        self.data = mujoco.MjData(self.model)
        self.case = case if case is not None else scene.case
        if self.case is None:
            raise InputError("CpuSim", "no vessel case: pass `case` for the case-free model")
        self.n_seg = scene.chain.n_segments
        body = [
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"seg{i}")
            for i in range(self.n_seg)
        ]
        self._seg_body = np.asarray(body)
        self._drag = None  # SimConfig.lateral_drag_s: per-segment coefficient (g/s)
        if self.config.lateral_drag_s > 0:
            self._drag = self.model.body_mass[self._seg_body] / self.config.lateral_drag_s
            self._drag_root = self.model.body_rootid[self._seg_body]
        self._seg_len = scene.chain.length
        self._mocap_of = lambda name: int(
            self.model.body_mocapid[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)]
        )
        self._cath_mocap = self._mocap_of("catheter")
        # Candidate balls per piece (the `candidates` smallest signed distances), refreshed every
        # `refresh` substeps: the wire moves < 0.5 mm in that time at full speed.
        self._n_candidates = candidates
        self._refresh = refresh
        self._since_refresh = 0
        self._cand: np.ndarray | None = None
        if scene.pool is not None:
            self._wall_mocap = np.asarray(
                [self._mocap_of(f"wall{p}") for p in range(scene.pool.n_pieces)]
            )
            self._fractions = scene.pool.spaced_fractions(
                self._seg_len, self.config.piece_sample_mm
            )
        else:
            self._group_mocap = np.asarray(
                [self._mocap_of(f"wallgroup{g}") for g in scene.box_groups]
            )
            self._group_ref = self.model.body_pos[
                [
                    mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"wallgroup{g}")
                    for g in scene.box_groups
                ]
            ].copy()
            arc = self.case.arclength
            par = self.case.tree.parent
            # Arclength of each group: the segment midpoint (group 0 = catheter, s = 0).
            g = scene.box_groups
            self._group_arc = np.where(g > 0, 0.5 * (arc[g] + arc[np.maximum(par[g], 0)]), 0.0)
        self.reset()

    # ----------------------------------------------------------------- state
    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def insertion(self) -> float:
        """Slide position (mm inserted since reset)."""
        return float(self.data.qpos[0])

    def reset(self) -> None:
        self._mj.mj_resetData(self.model, self.data)
        self._cand = None
        self._piece_src: np.ndarray | None = None  # local mode: set by each placement
        self._anchor: np.ndarray | None = None
        self._place_walls(0.0)
        self._mj.mj_forward(self.model, self.data)
        self.data.warning[self._mj.mjtWarning.mjWARN_BADQACC].number = 0

    def step(self, action: np.ndarray, after_substep: Callable[[], None] | None = None) -> None:
        """One control step (config.substeps physics steps); `after_substep()` runs after each.

        Contacts are intermittent at the substep scale (a wire leaning into a bend touched in
        2-13 of 67 substeps of a control step), so force statistics sample every substep.
        """
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        self.data.ctrl[0] = a[0] * self.config.max_insertion_mm_s
        self.data.ctrl[1] = a[1] * self.config.max_rotation_rad_s
        dt = self.model.opt.timestep
        for _ in range(self.config.substeps):
            self._place_walls(self.data.time + dt)
            if self._drag is not None:
                self._apply_lateral_drag()
            self._mj.mj_step(self.model, self.data)
            if after_substep is not None:
                after_substep()
        self._mj.mj_kinematics(self.model, self.data)

    def _apply_lateral_drag(self) -> None:
        """xfrc_applied = -c v_lat at each segment's centre of mass (v_lat: its velocity across
        the segment's axis; from the last step's cvel, a substep old)."""
        d, b = self.data, self._seg_body
        # cvel: [angular; linear] velocity at the subtree centre of mass of the body's root
        w = d.cvel[b, :3]
        v = d.cvel[b, 3:] + np.cross(w, d.xipos[b] - d.subtree_com[self._drag_root])
        axis = d.xmat[b].reshape(-1, 3, 3)[:, :, 2]
        lateral = v - axis * np.sum(axis * v, axis=1, keepdims=True)
        d.xfrc_applied[b, :3] = -self._drag[:, None] * lateral

    # ----------------------------------------------------------------- wire geometry
    def segment_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """Proximal end (n, 3) and unit direction (n, 3) of every wire segment."""
        start = self.data.xpos[self._seg_body]
        direction = self.data.xmat[self._seg_body].reshape(-1, 3, 3)[:, :, 2]
        return start.copy(), direction.copy()

    def wire_points(self) -> np.ndarray:
        """(n + 1, 3) joint positions and the tip, proximal -> distal (mm)."""
        start, direction = self.segment_frames()
        tip = start[-1] + self._seg_len[-1] * direction[-1]
        return np.vstack([start, tip])

    def wire_samples(self, spacing_mm: float = 0.5) -> np.ndarray:
        """Points along the wire axis at about `spacing_mm` (for containment checks)."""
        start, direction = self.segment_frames()
        out = []
        for i, length in enumerate(self._seg_len):
            f = np.linspace(0.0, 1.0, max(2, int(np.ceil(length / spacing_mm)) + 1))
            out.append(start[i] + (length * f)[:, None] * direction[i])
        return np.concatenate(out)

    def tip(self) -> np.ndarray:
        return self.wire_points()[-1]

    def penetration(self) -> float:
        """How far the wire surface reaches outside the moving lumen ∪ catheter (mm)."""
        sd = self.case.signed_distance(self.wire_samples(), self.time)
        return float(sd.max() + self.scene.chain.radius)

    def is_finite(self) -> bool:
        """False after any NaN/huge acceleration (MuJoCo then resets the state silently)."""
        bad = int(self.data.warning[self._mj.mjtWarning.mjWARN_BADQACC].number)
        finite = np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))
        return bool(finite and bad == 0)

    # ----------------------------------------------------------------- walls
    @property
    def piece_ball(self) -> np.ndarray | None:
        """The tree node whose ball gave each piece its wall at the last placement (-1: the
        catheter); for diagnostics, so derived on demand rather than every substep."""
        if self._piece_src is None:
            return None
        src = self._piece_src
        ball = np.take_along_axis(self._cand, np.maximum(src, 0)[:, None], axis=1)[:, 0]
        return np.where(src >= 0, ball, -1)

    def placement_inputs(
        self, t: float, samples: np.ndarray, directions: np.ndarray, cath: Catheter | None = None
    ) -> tuple:
        """place_local_pieces' positional arguments for wire samples (P, S, 3) and segment
        directions (P, 3) at time t, on the current candidate balls (`cath`: the catheter at
        t when the caller has it already)."""
        case, idx = self.case, self._cand
        return (
            samples,
            self._fractions,
            directions,
            case.centers_at(t, idx),
            distinct_radii(idx, case.radii),
            case.tangents[idx],
            case.catheter_at(t) if cath is None else cath,
            self.scene.chain.radius,
        )

    def _place_walls(self, t: float) -> None:
        case = self.case
        cath = case.catheter_at(t)
        self.data.mocap_pos[self._cath_mocap] = cath.origin
        self.data.mocap_quat[self._cath_mocap] = quat_z_to(np.asarray(cath.axis))
        # Wire pose with the catheter (its parent) where it is now: the pieces follow the wire.
        self._mj.mj_kinematics(self.model, self.data)
        if self.scene.pool is None:
            d = displacement(self._group_arc, t, case.motion)
            self.data.mocap_pos[self._group_mocap] = self._group_ref + d
            return
        pool = self.scene.pool
        start, direction = self.segment_frames()
        seg = pool.segment
        along = self._fractions * self._seg_len[seg][:, None]
        samples = start[seg][:, None, :] + along[..., None] * direction[seg][:, None, :]
        if self._cand is None or self._since_refresh >= self._refresh:
            mid = samples[:, samples.shape[1] // 2]
            if case.neighbours is None:
                self._cand = candidate_balls(
                    mid, case.centers_at(t), case.radii, self._n_candidates
                )
            else:  # walk each piece's anchor along the tree; its neighbourhood are candidates
                walk = anchor_walk(self.config.geodesic_walk)
                self._anchor = walk(mid, case.centers_at(t), case.radii, case.neighbours)
                self._cand = case.neighbours[self._anchor]
            self._since_refresh = 0
        self._since_refresh += 1
        pos, quat, _, src = place_local_pieces(
            *self.placement_inputs(t, samples, direction[seg], cath),
            **placement_options(self.config),
        )
        self._piece_src = src
        if self.config.wall_velocity != "off" and not case.motion.is_static:
            ball = np.maximum(self.piece_ball, 0)  # the catheter moves with ball 0
            v = relative_wall_velocity(case.basis, t, self.model.opt.timestep, ball)
            tau = self.config.wall_velocity_lead
            pos = moving_wall_shift(pos, quat, v, tau, self.config.wall_velocity)
        self.data.mocap_pos[self._wall_mocap] = pos
        self.data.mocap_quat[self._wall_mocap] = quat
