"""CoronaryNav as a gymnasium env (CPU MuJoCo): ``gymnasium.make("coronarybench/CoronaryNav-v0")``.

Action in [-1, 1]²: insertion (× 25 mm/s) and rotation (× π rad/s) velocity at 7.5 Hz.
Reward Eq. 3 (weights in `default_config()`); each term is in ``info["metrics"]["reward/<t>"]``.
The episode ends on success (tip within 2 mm of the target), on a simulation error (NaN,
wire outside the lumen, wall force over the limit: ``sim_error`` and the error term), or after
400 steps (truncated). ``info`` also holds the structured observation parts (``obs_parts``)
and privileged state for scripted experts (tip, planned path, remaining path, on-path flag).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from coronarybench.errors import InputError
from coronarybench.tasks import nav_math
from coronarybench.tasks.cases import CaseSet, case_targets, resolve_cases
from coronarybench.tasks.config import NavConfig, default_config
from coronarybench.tasks.nav_task import NavSim, Target, flatten
from coronarybench.vessels.tree import VesselTree

ENV_ID = "coronarybench/CoronaryNav-v0"
OBS_BOUND_MM = 1000.0


class CoronaryNavEnv(gym.Env):
    """Navigate the guidewire tip from the ostium to a target node of a coronary tree."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 7.5}

    def __init__(
        self,
        dataset: str | None = "synthetic",
        split: str = "test",
        n_cases: int | None = None,
        cases: Sequence[VesselTree | str] | None = None,
        config: NavConfig | None = None,
        data_dir: str | os.PathLike | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        self.config = (config or default_config()).override(**overrides)
        if render_mode not in (None, "rgb_array"):
            raise InputError("render_mode", f"unsupported {render_mode!r} (only 'rgb_array')")
        self.render_mode = render_mode
        self.cases: CaseSet = resolve_cases(dataset, split, n_cases, cases, data_dir)
        self.dataset = dataset if cases is None else "cases"
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        # Tip-relative mm (and the last action); flatten() clips to these finite bounds.
        self.observation_space = gym.spaces.Box(
            -OBS_BOUND_MM, OBS_BOUND_MM, (self.config.obs_size,), np.float32
        )
        self._sims: dict[int, NavSim] = {}
        self._targets: dict[int, np.ndarray] = {}
        self._nav: NavSim | None = None
        self._renderer = None

    # ------------------------------------------------------------------ cases
    def targets(self, case: int) -> np.ndarray:
        """The target nodes of case `case` (seeded by its name)."""
        if case not in self._targets:
            cfg = self.config
            self._targets[case] = case_targets(
                self.cases.tree(case),
                self.cases.names[case],
                cfg.n_targets,
                cfg.target_min_distance_mm,
                cfg.target_min_radius_mm,
            )
        return self._targets[case]

    def _nav_sim(self, case: int) -> NavSim:
        if case not in self._sims:
            self._sims[case] = NavSim(self.cases.tree(case), self.config)
        return self._sims[case]

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = options or {}
        rng = self.np_random
        case = options.get("case")
        case = int(rng.integers(len(self.cases))) if case is None else self.cases.index(case)
        targets = self.targets(case)
        k = options.get("target")
        k = int(rng.integers(len(targets))) if k is None else int(k)
        if not 0 <= k < len(targets):
            raise InputError("target", f"target index {k} out of range (0..{len(targets) - 1})")
        roll = 0.0
        if self.config.random_initial_rotation:  # a seeded reset: the same roll as on MJX
            roll = nav_math.initial_roll(seed) if seed is not None else rng.uniform(-np.pi, np.pi)
        self._nav = nav = self._nav_sim(case)
        nav.reset(roll)
        self._case, self._k = case, k
        self._tgt: Target = nav.target(int(targets[k]))
        self._steps = 0
        self._last_action = np.zeros(2)
        self._stuck_run = 0
        tip = nav.sim.tip()
        self._rem0, _ = nav.remaining(self._tgt, tip, nav.centers())
        n_wp = int(np.floor((self._rem0 - 1e-6) / self.config.waypoint_spacing_mm))
        self._wp_rem = self._rem0 - self.config.waypoint_spacing_mm * np.arange(1, n_wp + 1)
        self._wp_passed = 0
        self._prev = {"rem": self._rem0, "tip": tip, "ins": nav.sim.insertion}
        self._ep = {"max_tip_force_n": 0.0, "contact_steps": 0, "sim_error": False}
        self._ep["success"] = False
        self._forces = (0.0, 0.0)
        obs, info = self._observe(sim_ok=True)
        info["metrics"] = self._metrics(self._rem0, {})
        return obs, info

    def step(self, action):
        if self._nav is None:
            raise InputError("CoronaryNavEnv", "call reset() before step()")
        cfg, nav, sim = self.config, self._nav, self._nav.sim
        a = np.clip(np.nan_to_num(np.asarray(action, dtype=np.float64).reshape(2)), -1.0, 1.0)
        nav.step(a)
        self._steps += 1
        self._last_action = a
        error, why = self._check_error()
        tip = sim.tip() if not error else self._prev["tip"]
        centers = nav.centers()
        rem, _ = nav.remaining(self._tgt, tip, centers) if not error else (self._prev["rem"], 0)
        reached = bool(np.linalg.norm(tip - centers[self._tgt.node]) <= cfg.success_mm)
        passed = int(nav_math.waypoints_passed(np, rem, self._wp_rem)) if not error else 0
        new_wp = max(0, passed - self._wp_passed)
        self._wp_passed = max(passed, self._wp_passed)
        moved = np.linalg.norm(tip - self._prev["tip"])
        inserted = abs(sim.insertion - self._prev["ins"])
        self._stuck_run = self._stuck_run + 1 if max(moved, inserted) < cfg.stuck_mm else 0
        stuck = self._stuck_run >= cfg.stuck_steps
        terms = nav_math.eq3_reward(
            np,
            cfg.weights,
            np.asarray(reached and not error),
            np.asarray(float(new_wp)),
            np.asarray(len(self._wp_rem)),
            np.asarray(0.0 if error else self._prev["rem"] - rem),
            np.asarray(error),
            np.asarray(stuck),
        )
        self._prev = {"rem": rem, "tip": tip, "ins": sim.insertion}
        self._ep["success"] = reached and not error
        self._ep["sim_error"] = error
        terminated = bool(self._ep["success"] or error)
        truncated = bool(not terminated and self._steps >= cfg.max_steps)
        obs, info = self._observe(sim_ok=not error)
        info["metrics"] = self._metrics(rem, terms)
        info["sim_error_reason"] = why
        return obs, float(terms["total"]), terminated, truncated, info

    # ------------------------------------------------------------------ helpers
    def _check_error(self) -> tuple[bool, str]:
        """Instability checks (and contact bookkeeping when the state is sane)."""
        sim = self._nav.sim
        if not sim.is_finite():
            return True, "non-finite state"
        pen = sim.penetration()
        if not np.isfinite(pen) or pen > self.config.max_penetration_mm:
            return True, f"wire {pen:.2f} mm outside the lumen"
        wall, tip = self._nav.contact_forces()
        self._forces = (wall, tip)
        if wall > self.config.max_wall_force_n:
            return True, f"wall force {wall:.2f} N over the limit"
        self._ep["max_tip_force_n"] = max(self._ep["max_tip_force_n"], tip)
        self._ep["contact_steps"] += int(tip > 0.0)
        return False, ""

    def _metrics(self, rem: float, terms: dict[str, Any]) -> dict[str, float]:
        cfg = self.config
        out = {f"reward/{k}": float(v) for k, v in terms.items()}
        success = self._ep["success"]
        rd = 0.0 if success else max(0.0, rem) / max(self._rem0, 1e-9)
        out.update(
            {
                "success": float(success),
                "relative_distance": float(rd),
                "remaining_path_mm": float(rem),
                "initial_path_mm": float(self._rem0),
                "steps": float(self._steps),
                "procedure_time_s": self._steps / cfg.control_hz,
                "max_tip_force_n": float(self._ep["max_tip_force_n"]),
                "wall_contact_fraction": self._ep["contact_steps"] / max(self._steps, 1),
                "sim_error": float(self._ep["sim_error"]),
                "waypoints_passed": float(self._wp_passed),
                "n_waypoints": float(len(self._wp_rem)),
            }
        )
        return out

    def _observe(self, sim_ok: bool) -> tuple[np.ndarray, dict[str, Any]]:
        nav, tgt = self._nav, self._tgt
        parts = nav.observation(tgt, self._last_action)
        wire = nav.sim.wire_points()
        centers = nav.centers()
        tip = wire[-1]
        rem, seg = nav.remaining(tgt, tip, centers) if sim_ok else (self._prev["rem"], 0)
        d = wire[-1] - wire[-2]
        info = {
            "case": self.cases.names[self._case],
            "case_index": self._case,
            "target_index": self._k,
            "target_node": tgt.node,
            "obs_parts": {k: v.astype(np.float32) for k, v in parts.items()},
            # Privileged state (world / vessel frame, mm) for scripted experts and analysis.
            "tip": tip,
            "tip_direction": d / max(np.linalg.norm(d), 1e-12),
            "wire_points": wire,
            "target": centers[tgt.node].copy(),
            "planned_path": centers[tgt.path],
            "path_radii": nav.tree.radii[tgt.path],  # lumen radius at each planned-path node
            "remaining_path_mm": float(rem),
            "on_path": bool(tgt.on_path[seg]),
            "time_s": nav.sim.time,
            "wall_force_n": self._forces[0],  # largest wire-wall force of the last step (N)
            "tip_force_n": self._forces[1],  # the same over the tip segments (N)
            "insertion_mm": nav.sim.insertion,
        }
        return np.clip(flatten(parts), -OBS_BOUND_MM, OBS_BOUND_MM), info

    def render(self):
        """An RGB frame of the scene (mujoco.Renderer; needs MUJOCO_GL=egl or osmesa headless)."""
        if self.render_mode != "rgb_array" or self._nav is None:
            return None
        import mujoco

        sim = self._nav.sim
        if self._renderer is None or self._renderer_model is not sim.model:
            self._renderer = mujoco.Renderer(sim.model, 480, 640)
            self._renderer_model = sim.model
        cam = mujoco.MjvCamera()
        cam.lookat[:] = sim.tip()
        cam.distance, cam.elevation, cam.azimuth = 60.0, -60.0, 90.0
        self._renderer.update_scene(sim.data, camera=cam)
        self._draw_overlay(self._renderer.scene)
        return self._renderer.render()

    def _draw_overlay(self, scn) -> None:
        """Centerline (thin grey, planned path blue) and the target (green sphere) as decor."""
        import mujoco

        centers = self._nav.centers()
        tree = self._nav.tree
        path = set(self._tgt.path.tolist())
        step = max(1, tree.n_nodes // 300)
        for j in range(1, tree.n_nodes, step):
            if scn.ngeom >= scn.maxgeom - 1:
                break
            a, b = centers[tree.parent[j]], centers[j]
            on = j in path
            g = scn.geoms[scn.ngeom]
            rgba = np.array([0.2, 0.5, 1.0, 0.9] if on else [0.6, 0.6, 0.6, 0.5], np.float32)
            mujoco.mjv_initGeom(
                g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba
            )
            mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.15 if on else 0.08, a, b)
            scn.ngeom += 1
        if scn.ngeom < scn.maxgeom:
            mujoco.mjv_initGeom(
                scn.geoms[scn.ngeom],
                mujoco.mjtGeom.mjGEOM_SPHERE,
                np.array([self.config.success_mm, 0, 0]),
                centers[self._tgt.node],
                np.eye(3).ravel(),
                np.array([0.1, 0.9, 0.2, 0.6], np.float32),
            )
            scn.ngeom += 1

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
