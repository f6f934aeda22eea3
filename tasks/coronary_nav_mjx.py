"""CoronaryNav on MJX: a functional env (Playground MjxEnv shape), every case in one program.

``reset(rng, case_id=None) -> State`` and ``step(state, action) -> State`` are pure JAX; wrap
with `functional.wrap_for_training` to vmap, auto-reset and count episodes. The vessel cases,
their targets (`VesselTree.sample_targets` seeded by the case name, as the CPU env) and the
planned-path arrays are padded and stacked in a `NavBank`, passed explicitly by `reset_with` /
`step_with`, so jitting those with a new bank of the same sizes does not recompile.

Observation, Eq. 3 reward, termination and metrics mirror `CoronaryNavEnv` (coronary_nav.py)
with the same nav_math functions; `metrics["reward/<term>"]` holds each weighted term.
A simulation error (NaN / huge acceleration, wire beyond `max_penetration_mm` outside the
lumen, wall force over `max_wall_force_n`) ends the episode as in the CPU env; its cause is in
``metrics["error/nonfinite" | "error/outside" | "error/force"]`` (with ``penetration_mm`` and
``wall_force_n``, NaN on a non-finite state). Wall and tip forces come from the contacts of
every wire capsule (`wirep{p}`; tip: segments within `tip_length_mm` of the tip).
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterator, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from coronarybench.sim import MotionSpec, build_scene, load_guidewire, make_case
from coronarybench.sim.mjx_sim import CaseBank, MjxSim, SimState, case_bank, centers_at
from coronarybench.tasks import nav_math
from coronarybench.tasks.cases import CaseSet, case_targets, resolve_cases
from coronarybench.tasks.config import NavConfig, default_config
from coronarybench.tasks.coronary_nav import OBS_BOUND_MM
from coronarybench.tasks.functional import State, advance_steps, initial_info
from coronarybench.tasks.nav_math import resample_from_tip
from coronarybench.tasks.nav_task import UN_TO_N
from coronarybench.vessels.arrays import geodesic_to_node
from coronarybench.vessels.tree import VesselTree

REWARD_TERMS = ("tar", "path", "err", "stuck", "total")
METRIC_KEYS = (
    "success",
    "relative_distance",
    "remaining_path_mm",
    "initial_path_mm",
    "steps",
    "procedure_time_s",
    "max_tip_force_n",
    "wall_contact_fraction",
    "sim_error",
    "waypoints_passed",
    "n_waypoints",
)


@struct.dataclass
class NavBank:
    """Cases (CaseBank) plus per-case targets: node (C, T), distance to it and on-path flags."""

    cases: CaseBank
    target_node: jax.Array  # (C, T) int32
    target_dist: jax.Array  # (C, T, N) geodesic distance of every node to the target (mm)
    on_path: jax.Array  # (C, T, N) bool: segment parent[n] -> n lies on the planned path


@struct.dataclass
class NavData:
    """State.data: the physics plus the episode bookkeeping of CoronaryNavEnv."""

    sim: SimState
    target_k: jax.Array  # int32 index into the case's targets
    target_node: jax.Array  # int32
    prev_tip: jax.Array  # (3,)
    prev_rem: jax.Array  # remaining path at the previous step (mm)
    prev_ins: jax.Array  # insertion at the previous step (mm)
    rem0: jax.Array  # initial remaining path (mm)
    wp_rem: jax.Array  # (W,) remaining path of each waypoint; -inf beyond n_wp
    n_wp: jax.Array  # int32
    wp_passed: jax.Array  # int32
    stuck_run: jax.Array  # int32
    max_tip_force: jax.Array  # float32 (N)
    contact_steps: jax.Array  # int32
    last_action: jax.Array  # (2,) float32


class CoronaryNavMjx:
    """Navigate the guidewire tip to a target node; MJX physics, pure functional API."""

    action_size = 2

    def __init__(
        self,
        dataset: str | None = "synthetic",
        split: str = "train",
        n_cases: int | None = None,
        cases: Sequence[VesselTree | str] | None = None,
        config: NavConfig | None = None,
        data_dir: str | os.PathLike | None = None,
        max_nodes: int | None = None,
        max_waypoints: int | None = None,
        sim_options: dict[str, Any] | None = None,
        **overrides: Any,
    ) -> None:
        cfg = (config or default_config()).override(**overrides)
        self.config = cfg
        self.cases: CaseSet = resolve_cases(dataset, split, n_cases, cases, data_dir)
        motion = MotionSpec() if cfg.motion == "cardiac" else MotionSpec.static()
        if cfg.motion == "cardiac" and cfg.motion_scale != 1.0:
            motion = motion.scaled(cfg.motion_scale)
        self.motion = motion
        self.scene = build_scene(None, load_guidewire(cfg.guidewire), motion, cfg.sim)
        self.sim = MjxSim(self.scene, **(sim_options or {}))
        # Tip capsules: pieces of segments whose distal end is within tip_length_mm of the tip.
        lengths = np.asarray(self.scene.chain.length)
        from_tip = np.cumsum(lengths[::-1])[::-1] - lengths
        self._tip_segment = from_tip < cfg.tip_length_mm  # (n_seg,)
        self.max_nodes = max_nodes
        trees = [self.cases.tree(i) for i in range(len(self.cases))]
        self.bank = self.make_bank(trees, self.cases.names)
        longest = float(jnp.max(self.bank.target_dist[:, :, 0]))
        self.max_waypoints = max_waypoints or int(math.ceil(longest / cfg.waypoint_spacing_mm)) + 2

    # ------------------------------------------------------------------ sizes / bank
    @property
    def observation_size(self) -> int:
        return self.config.obs_size

    @property
    def n_cases(self) -> int:
        return self.bank.cases.n_cases

    def make_bank(self, trees: Sequence[VesselTree], names: Sequence[str] | None = None) -> NavBank:
        """NavBank of `trees`; targets seeded by the case `names` (default the trees' names)."""
        cfg = self.config
        names = list(names) if names is not None else [t.name for t in trees]
        if self.max_nodes is None:
            self.max_nodes = max(t.n_nodes for t in trees)
        cases = case_bank(
            [make_case(t, self.motion, cfg.sim) for t in trees], self.max_nodes, self.sim.dtype
        )
        n = cases.max_nodes
        nodes, dist, on_path = [], [], []
        for tree, name in zip(trees, names, strict=True):
            tgt = case_targets(
                tree, name, cfg.n_targets, cfg.target_min_distance_mm, cfg.target_min_radius_mm
            )
            nodes.append(tgt)
            d = np.zeros((len(tgt), n))
            p = np.zeros((len(tgt), n), dtype=bool)
            for j, node in enumerate(tgt):
                d[j, : tree.n_nodes] = geodesic_to_node(tree, int(node))
                p[j, tree.path_to_inlet(int(node))[1:]] = True
            dist.append(d)
            on_path.append(p)
        return NavBank(
            cases=cases,
            target_node=jnp.asarray(np.stack(nodes), jnp.int32),
            target_dist=jnp.asarray(np.stack(dist), self.sim.dtype),
            on_path=jnp.asarray(np.stack(on_path)),
        )

    # ------------------------------------------------------------------ functional API
    @contextlib.contextmanager
    def bound(self, bank: NavBank) -> Iterator[None]:
        """Within it, reset and step read `bank` (a traced argument: `functional.env_jit`)."""
        saved, self.bank = self.bank, bank
        try:
            yield
        finally:
            self.bank = saved

    def reset(self, rng: jax.Array, case_id=None, target_id=None, roll=None) -> State:
        return self.reset_with(self.bank, rng, case_id, target_id, roll)

    def trial_roll(self, seed: int) -> float:
        """The J-tip roll of an episode reset with integer `seed`: the CPU env's (host side)."""
        return nav_math.initial_roll(seed) if self.config.random_initial_rotation else 0.0

    def step(self, state: State, action: jax.Array) -> State:
        return self.step_with(self.bank, state, action)

    def reset_with(
        self, bank: NavBank, rng: jax.Array, case_id=None, target_id=None, roll=None
    ) -> State:
        """A new episode: random (or given) case, target and J-tip roll (`trial_roll` gives the
        CPU env's roll for a seed; training draws it from `rng`)."""
        cfg = self.config
        k_case, k_tgt, k_roll = jax.random.split(rng, 3)
        c_n, t_n = bank.target_node.shape
        case = jax.random.randint(k_case, (), 0, c_n) if case_id is None else case_id
        k = jax.random.randint(k_tgt, (), 0, t_n) if target_id is None else target_id
        case, k = jnp.asarray(case, jnp.int32), jnp.asarray(k, jnp.int32)
        if roll is not None:
            roll = jnp.asarray(roll, self.sim.dtype)
        elif cfg.random_initial_rotation:
            roll = jax.random.uniform(k_roll, (), self.sim.dtype, -jnp.pi, jnp.pi)
        else:
            roll = jnp.zeros((), self.sim.dtype)
        sim = self.sim.reset(bank.cases, case, roll)
        arrays = bank.cases.case(case)
        node = bank.target_node[case, k]
        dist = bank.target_dist[case, k]
        wire = self.sim.wire_points(sim)
        tip = wire[-1]
        centers = centers_at(arrays, self.sim.time(sim))
        rem0 = self._remaining(arrays, dist, centers, tip)
        n_wp = jnp.floor((rem0 - 1e-6) / cfg.waypoint_spacing_mm).astype(jnp.int32)
        i = jnp.arange(1, self.max_waypoints + 1)
        wp_rem = jnp.where(i <= n_wp, rem0 - cfg.waypoint_spacing_mm * i, -jnp.inf)
        f0 = jnp.float32(0.0)
        data = NavData(
            sim=sim,
            target_k=k,
            target_node=node,
            prev_tip=tip,
            prev_rem=rem0,
            prev_ins=self.sim.insertion(sim),
            rem0=rem0,
            wp_rem=wp_rem.astype(self.sim.dtype),
            n_wp=n_wp,
            wp_passed=jnp.int32(0),
            stuck_run=jnp.int32(0),
            max_tip_force=f0,
            contact_steps=jnp.int32(0),
            last_action=jnp.zeros(2, jnp.float32),
        )
        terms = {f"reward/{t}": f0 for t in REWARD_TERMS}
        metrics = {**terms, **self._metrics(data, rem0, jnp.bool_(False), jnp.bool_(False))}
        pen0 = self.sim.penetration(bank.cases, sim).astype(jnp.float32)
        metrics.update({"penetration_mm": pen0, "wall_force_n": f0})
        metrics.update({f"error/{k}": f0 for k in ("nonfinite", "outside", "force")})
        obs = self._observe(arrays, data, wire, centers)
        info = initial_info(**self._info(bank, data, arrays, tip, centers, rem0, f0))
        return State(data, obs, f0, f0, metrics, info)

    def step_with(self, bank: NavBank, state: State, action: jax.Array) -> State:
        """One control step (7.5 Hz): physics, checks, Eq. 3 reward, termination."""
        cfg, sim = self.config, self.sim
        nd: NavData = state.data
        a = jnp.clip(jnp.nan_to_num(jnp.asarray(action, jnp.float32).reshape(2)), -1.0, 1.0)
        st = sim.step(bank.cases, nd.sim, a)
        arrays = bank.cases.case(nd.sim.case)
        # Instability checks (CoronaryNavEnv._check_error).
        pen = sim.penetration(bank.cases, st)
        # Largest contact forces over the control step's substeps (as NavSim.contact_forces).
        force_n = (st.seg_force * UN_TO_N).astype(jnp.float32)
        wall = jnp.max(force_n, initial=0.0)
        tip_f = jnp.max(jnp.where(self._tip_segment, force_n, 0.0), initial=0.0)
        ok = sim.is_finite(st) & jnp.isfinite(pen)
        outside = ok & (pen > cfg.max_penetration_mm)
        over = ok & ~outside & (wall > cfg.max_wall_force_n)
        error = ~ok | outside | over
        wire = sim.wire_points(st)
        centers = centers_at(arrays, sim.time(st))
        tip = jnp.where(error, nd.prev_tip, wire[-1])
        dist = bank.target_dist[nd.sim.case, nd.target_k]
        rem = jnp.where(error, nd.prev_rem, self._remaining(arrays, dist, centers, tip))
        target = centers[nd.target_node]
        reached = jnp.linalg.norm(tip - target) <= cfg.success_mm
        passed = jnp.where(error, 0, nav_math.waypoints_passed(jnp, rem, nd.wp_rem))
        new_wp = jnp.maximum(0, passed - nd.wp_passed)
        moved = jnp.linalg.norm(tip - nd.prev_tip)
        ins = sim.insertion(st)
        inserted = jnp.abs(ins - nd.prev_ins)
        run = jnp.where(jnp.maximum(moved, inserted) < cfg.stuck_mm, nd.stuck_run + 1, 0)
        stuck = run >= cfg.stuck_steps
        success = reached & ~error
        terms = nav_math.eq3_reward(
            jnp,
            cfg.weights,
            success,
            new_wp.astype(jnp.float32),
            nd.n_wp,
            jnp.where(error, 0.0, nd.prev_rem - rem),
            error,
            stuck,
        )
        good = ~error  # contact bookkeeping only on sane states (as the CPU env)
        data = nd.replace(
            sim=st,
            prev_tip=tip,
            prev_rem=rem,
            prev_ins=ins,
            wp_passed=jnp.maximum(passed, nd.wp_passed).astype(jnp.int32),
            stuck_run=run.astype(jnp.int32),
            max_tip_force=jnp.where(good, jnp.maximum(nd.max_tip_force, tip_f), nd.max_tip_force),
            contact_steps=nd.contact_steps + (good & (tip_f > 0.0)).astype(jnp.int32),
            last_action=a,
        )
        done, info = advance_steps(state.info, success | error, cfg.max_steps)
        metrics = {f"reward/{k}": jnp.asarray(v, jnp.float32) for k, v in terms.items()}
        metrics.update(self._metrics(data, rem, success, error, steps=info["steps"]))
        metrics.update(
            {
                "penetration_mm": jnp.where(ok, pen, jnp.nan).astype(jnp.float32),
                "wall_force_n": jnp.where(ok, wall, jnp.nan).astype(jnp.float32),
                "error/nonfinite": (~ok).astype(jnp.float32),
                "error/outside": outside.astype(jnp.float32),
                "error/force": over.astype(jnp.float32),
            }
        )
        info.update(self._info(bank, data, arrays, tip, centers, rem, wall))
        obs = self._observe(arrays, data, wire, centers)
        reward = jnp.asarray(terms["total"], jnp.float32)
        return State(data, obs, reward, done, metrics, info)

    # ------------------------------------------------------------------ helpers
    def _remaining(self, arrays: CaseBank, dist, centers, tip):
        return nav_math.remaining_path(jnp, centers, arrays.parent, arrays.seg_valid, dist, tip)

    def _observe(self, arrays: CaseBank, data: NavData, wire, centers) -> jax.Array:
        """The flat float32 observation, as nav_task.NavSim.observation + flatten."""
        cfg = self.config
        tip = wire[-1]
        near = nav_math.nearest_centerline_points(
            jnp, centers, arrays.node_valid, tip, cfg.n_centerline
        )
        parts = [
            resample_from_tip(jnp, wire, cfg.n_wire, cfg.wire_spacing_mm) - tip,
            near - tip,
            centers[data.target_node] - tip,
        ]
        if cfg.include_last_action:
            parts.append(data.last_action)
        flat = jnp.concatenate([jnp.ravel(p) for p in parts]).astype(jnp.float32)
        flat = jnp.nan_to_num(flat, nan=0.0, posinf=0.0, neginf=0.0)
        return jnp.clip(flat, -OBS_BOUND_MM, OBS_BOUND_MM)

    def _metrics(self, data: NavData, rem, success, error, steps=None) -> dict[str, jax.Array]:
        steps = jnp.int32(0) if steps is None else steps
        f = jnp.float32
        rd = jnp.where(success, 0.0, jnp.maximum(rem, 0.0) / jnp.maximum(data.rem0, 1e-9))
        return {
            "success": success.astype(f),
            "relative_distance": rd.astype(f),
            "remaining_path_mm": rem.astype(f),
            "initial_path_mm": data.rem0.astype(f),
            "steps": steps.astype(f),
            "procedure_time_s": (steps / self.config.control_hz).astype(f),
            "max_tip_force_n": data.max_tip_force.astype(f),
            "wall_contact_fraction": (data.contact_steps / jnp.maximum(steps, 1)).astype(f),
            "sim_error": error.astype(f),
            "waypoints_passed": data.wp_passed.astype(f),
            "n_waypoints": data.n_wp.astype(f),
        }

    def _info(self, bank, data: NavData, arrays, tip, centers, rem, wall) -> dict[str, Any]:
        """Privileged state for scripted experts and analysis (as the CPU env's info)."""
        j, _, _ = nav_math.centerline_projection(jnp, centers, arrays.parent, arrays.seg_valid, tip)
        case = data.sim.case
        return {
            "case_index": case,
            "target_index": data.target_k,
            "target_node": data.target_node,
            "tip": tip.astype(jnp.float32),
            "target": centers[data.target_node].astype(jnp.float32),
            "remaining_path_mm": rem.astype(jnp.float32),
            "on_path": bank.on_path[case, data.target_k, j],
            "time_s": self.sim.time(data.sim).astype(jnp.float32),
            "insertion_mm": self.sim.insertion(data.sim).astype(jnp.float32),
            "wall_force_n": jnp.asarray(wall, jnp.float32),
        }
