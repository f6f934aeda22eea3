"""MJX physics of one environment as pure JAX: the case-free `local` model, cases as arrays.

`MjxSim` mirrors `CpuSim` (physics.py) step for step: per control step `config.substeps`
`mjx.step`s under `lax.scan`; before each substep the catheter mocap follows the ostium and the
local wall pieces are placed (mjx_walls: `walls.place_local_pieces`, the same xp-generic code,
with jax.numpy) from per-piece candidate balls, refreshed every `refresh` placements. A case
enters only as arrays (`CaseBank`, every case padded to the same sizes), so one compiled
program serves every case and a new case needs no recompilation. Vmap `reset`/`step` over envs.

Variants for profiling (defaults = CpuSim). ``wall_every=k`` re-places the pieces every k
substeps and carries them with the displacement of their source ball in between.
``schedule="episode"`` counts placements and refreshes from the reset, as CpuSim does (exact
parity); under vmap those counters differ per env, so `lax.cond` becomes a select and both
branches run every substep. ``schedule="control"`` counts them within each control step (the
scan index, the same for every env), so the skipped work is really skipped.

``impl="warp"`` steps the physics with MJX's Warp implementation (MuJoCo Warp, float32; needs
warp-lang) instead of its JAX one; everything around `mjx.step` stays JAX (mjx_impl).

The cases as arrays are mjx_bank's, the wire's kinematics mjx_chain's, the contact forces
mjx_contacts', the MJX implementations mjx_impl's and the XLA settings mjx_xla's; the bank's
and the XLA names are re-exported here.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from coronarybench.errors import InputError
from coronarybench.sim.contact_load import MODEL_FORCE_PER_N, control_step_load
from coronarybench.sim.mjx_bank import (
    FAR_MM,
    CaseBank,
    case_bank,
    catheter_at,
    centers_at,
    displacement_of,
    signed_distance,
)
from coronarybench.sim.mjx_chain import ChainConstants, chain_constants, chain_frames
from coronarybench.sim.mjx_contacts import contact_forces, segment_forces
from coronarybench.sim.mjx_impl import make_impl
from coronarybench.sim.mjx_walls import carried_walls, place_walls
from coronarybench.sim.mjx_xla import (
    CPU_XLA_FLAG,
    MATMUL_PRECISION,
    cpu_xla_flags,
)
from coronarybench.sim.neighbours import candidate_count
from coronarybench.sim.scene import Scene, wire_geom_segments
from coronarybench.sim.walls import quat_z_to

__all__ = [
    "CPU_XLA_FLAG",
    "FAR_MM",
    "MATMUL_PRECISION",
    "MAX_ACC",
    "CaseBank",
    "MjxSim",
    "SimState",
    "case_bank",
    "catheter_at",
    "centers_at",
    "cpu_xla_flags",
    "displacement_of",
    "signed_distance",
]

MAX_ACC = 1.0e10  # mjMAXVAL: CPU MuJoCo resets (and warns) on |qacc| above this


# ----------------------------------------------------------------------------- simulator
@struct.dataclass
class SimState:
    """One env's physics state: MJX data plus the wall-placement bookkeeping of CpuSim."""

    data: Any  # mjx.Data (Warp: without its unbatched fields, mjx_impl.WarpImpl.pack)
    case: jax.Array  # int32 case index into the bank
    substep: jax.Array  # int32 substeps since reset (CpuSim._substep)
    since_refresh: jax.Array  # int32 placements since the last candidate refresh
    cand: jax.Array  # (P, K) int32 candidate balls per piece
    piece_pos: jax.Array  # (P, 3) piece positions at the last placement
    piece_src: jax.Array  # (P,) int32 source ball of each piece (0: catheter / ostium)
    piece_t: jax.Array  # time of the last placement (s)
    cath_pos: jax.Array  # (3,) catheter (wire base) pose at the last placement
    cath_quat: jax.Array  # (4,)
    # bool: a substep of the last control step had a non-finite/huge qacc (Warp: or lost
    # contacts / constraint rows to a full pool)
    bad_acc: jax.Array
    # (n_seg,) wall load on each wire segment over the last control step (model units):
    # contact_load.control_step_load of its largest contact force of every substep
    seg_force: jax.Array


@dataclass(frozen=True)
class _Static(ChainConstants):
    """Host constants of the scene: the wire chain's plus the wall pieces' and the samples'."""

    seg_len: np.ndarray
    cath_body: int
    cath_mocap: int
    wall_mocap: np.ndarray
    segment: np.ndarray  # (P,) piece -> segment
    fractions: np.ndarray  # (P, S)
    sample_seg: np.ndarray  # containment samples: segment and fraction of each
    sample_frac: np.ndarray


class MjxSim:
    """Pure-JAX CpuSim for the case-free `local` scene (`build_scene(None, ...)`).

    `reset(bank, case, roll)` and `step(bank, state, action)` are pure; jit and vmap them.
    `jacobian` (None: "dense" on JAX, overriding MuJoCo's AUTO, sparse at nv >= 60: the chain's
    mass matrix is dense anyway and MJX unrolls the sparse factorisation over all dof levels;
    "auto" on Warp, which rejects dense above 60 dofs). `impl`: "jax" or "warp" (mjx_impl).
    """

    def __init__(
        self,
        scene: Scene,
        candidates: int = 32,
        refresh: int = 8,
        schedule: str = "episode",
        jacobian: str | None = None,
        wall_every: int = 1,
        fk_unroll: int | bool = 1,
        impl: str = "jax",
    ) -> None:
        import mujoco

        if scene.pool is None:
            raise InputError("MjxSim", "needs the local wall mode")
        if schedule not in ("episode", "control"):
            raise InputError("MjxSim", "schedule must be 'episode' or 'control'")
        if scene.config.lateral_drag_s:
            raise InputError("MjxSim", "sim lateral_drag_s is CPU MuJoCo only (a what-if)")
        if wall_every < 1:
            raise InputError("MjxSim", "wall_every must be >= 1")
        self.scene = scene
        self.config = scene.config
        self.model = scene.model()
        self._impl = make_impl(impl, self.model, self.config, jacobian)
        self.impl = self._impl.name
        self.mx, self._d0 = self._impl.mx, self._impl.d0
        self.dtype = self._d0.qpos.dtype
        self.n_candidates = int(candidates)
        self.refresh = int(refresh)
        self.schedule = schedule
        self.wall_every = int(wall_every)
        self.fk_unroll = fk_unroll
        self.n_pieces = scene.pool.n_pieces
        self.wire_radius = float(scene.chain.radius)
        m = self.model

        def body(name: str) -> int:
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)

        n_seg = scene.chain.n_segments
        seg_len = np.asarray(scene.chain.length, dtype=np.float64)
        pool = scene.pool
        s_seg, s_frac = [], []  # CpuSim.wire_samples(0.5)
        for i, length in enumerate(seg_len):
            f = np.linspace(0.0, 1.0, max(2, int(np.ceil(length / 0.5)) + 1))
            s_seg.append(np.full(len(f), i))
            s_frac.append(f)
        self._s = _Static(
            seg_len=seg_len,
            cath_body=body("catheter"),
            cath_mocap=int(m.body_mocapid[body("catheter")]),
            wall_mocap=np.asarray(
                [int(m.body_mocapid[body(f"wall{p}")]) for p in range(pool.n_pieces)]
            ),
            segment=np.asarray(pool.segment),
            fractions=pool.spaced_fractions(seg_len, self.config.piece_sample_mm),
            sample_seg=np.concatenate(s_seg),
            sample_frac=np.concatenate(s_frac),
            **vars(chain_constants(m, n_seg)),
        )
        # Wire segment of every geom (-1: walls); the task applies NavConfig.tip_length_mm.
        self.geom_segment = wire_geom_segments(scene, m)
        self.n_segments = n_seg

    def _segment_forces(self, d) -> jax.Array:
        return segment_forces(self.mx, d, self.geom_segment, self.n_segments)

    # ------------------------------------------------------------- geometry of the wire
    def chain_frames(self, qpos, base_pos, base_quat) -> tuple[jax.Array, jax.Array]:
        """Proximal end (n, 3) and unit direction (n, 3) of every wire segment (mjx_chain)."""
        return chain_frames(self._s, qpos, base_pos, base_quat, self.fk_unroll)

    def segment_frames(self, state: SimState) -> tuple[jax.Array, jax.Array]:
        """(start, direction) of the wire segments in `state` (CpuSim.segment_frames)."""
        return self.chain_frames(state.data.qpos, state.cath_pos, state.cath_quat)

    def wire_points(self, state: SimState) -> jax.Array:
        """(n + 1, 3) joint positions and the tip (CpuSim.wire_points)."""
        start, direction = self.segment_frames(state)
        tip = start[-1] + self._s.seg_len[-1] * direction[-1]
        return jnp.concatenate([start, tip[None]], axis=0)

    def wire_samples(self, state: SimState) -> jax.Array:
        """Points along the wire about 0.5 mm apart (CpuSim.wire_samples)."""
        start, direction = self.segment_frames(state)
        s = self._s
        along = (s.seg_len[s.sample_seg] * s.sample_frac)[:, None]
        return start[s.sample_seg] + along * direction[s.sample_seg]

    def time(self, state: SimState) -> jax.Array:
        return state.substep.astype(self.dtype) * jnp.asarray(self.config.timestep, self.dtype)

    def insertion(self, state: SimState) -> jax.Array:
        return state.data.qpos[self._s.insert_qpos]

    def penetration(self, bank: CaseBank, state: SimState) -> jax.Array:
        """How far the wire surface reaches outside the moving lumen ∪ catheter (mm)."""
        case = bank.case(state.case)
        sd = signed_distance(case, self.wire_samples(state), self.time(state))
        return jnp.max(sd) + self.wire_radius

    def is_finite(self, state: SimState) -> jax.Array:
        """False after a NaN / huge state or acceleration (CpuSim.is_finite)."""
        d = state.data
        ok = jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))
        ok &= jnp.all(jnp.abs(d.qpos) < MAX_ACC) & jnp.all(jnp.abs(d.qvel) < MAX_ACC)
        return ok & ~state.bad_acc

    def contact_forces(self, state: SimState) -> tuple[jax.Array, jax.Array]:
        """Per contact |force| (normal + friction, model units) and its wire segment, now.

        JAX only: a Warp state keeps no contacts between steps (SimState.seg_force has them).
        """
        if self.impl == "warp":
            raise InputError("MjxSim.contact_forces", "impl='warp' states keep no contacts")
        return contact_forces(self.mx, state.data, self.geom_segment)

    # ------------------------------------------------------------- walls
    def place_walls(self, case: CaseBank, frames, t: jax.Array, cand: jax.Array, refresh):
        """Local pieces for the wire pose `frames` at time t (mjx_walls.place_walls)."""
        s = self._s
        return place_walls(
            self.config,
            case,
            frames,
            t,
            cand,
            refresh,
            segment=s.segment,
            fractions=s.fractions,
            seg_len=s.seg_len,
            n_candidates=self.n_candidates,
            wire_radius=self.wire_radius,
        )

    def _at(self, case: CaseBank, d, t: jax.Array):
        """(model, data) with the catheter where the ostium is at time t.

        MJX's kinematics writes mocap poses after its tree pass, so children of a mocap body
        (the wire under the catheter) would stay at the model's body_pos: the catheter pose is
        written into the model's body_pos/body_quat as well (CPU MuJoCo moves the children with
        the mocap body, with no velocity either way).
        """
        cath = catheter_at(case, t)
        quat = quat_z_to(cath.axis, jnp)
        b, i = self._s.cath_body, self._s.cath_mocap
        m = self.mx.replace(
            body_pos=self.mx.body_pos.at[b].set(cath.origin),
            body_quat=self.mx.body_quat.at[b].set(quat),
        )
        d = d.replace(
            mocap_pos=d.mocap_pos.at[i].set(cath.origin), mocap_quat=d.mocap_quat.at[i].set(quat)
        )
        return m, d, cath.origin, quat

    def _placement(self, case, state: SimState, d, t, refresh):
        """Place all pieces now for the wire pose in `d` (CpuSim._place_walls)."""
        frames = self.chain_frames(d.qpos, state.cath_pos, state.cath_quat)
        pos, quat, src, cand = self.place_walls(case, frames, t, state.cand, refresh)
        w = self._s.wall_mocap
        mpos, mquat = d.mocap_pos.at[w].set(pos), d.mocap_quat.at[w].set(quat)
        d = d.replace(mocap_pos=mpos, mocap_quat=mquat)
        since = jnp.where(refresh, 0, state.since_refresh) + 1
        return d, state.replace(
            since_refresh=since.astype(jnp.int32),
            cand=cand,
            piece_pos=pos,
            piece_src=src,
            piece_t=t,
        )

    def _carry(self, case, state: SimState, d, t):
        """Between placements (wall_every > 1): the pieces ride with their source balls."""
        pos = carried_walls(case, state.piece_pos, state.piece_src, state.piece_t, t)
        return d.replace(mocap_pos=d.mocap_pos.at[self._s.wall_mocap].set(pos)), state

    # ------------------------------------------------------------- reset / step
    def reset(self, bank: CaseBank, case: jax.Array, roll: jax.Array) -> SimState:
        """Wire straight in the catheter, walls placed at t = 0, then the J-tip rolled by `roll`.

        As NavSim.reset: CpuSim.reset places the walls for the unrolled wire, then the roll is
        set (the first substep re-places them).
        """
        with self._tracing():
            return self._reset(bank, case, roll)

    def _tracing(self) -> contextlib.AbstractContextManager:
        """What reset and step are traced under: full-float32 dots, MJX's line-search loop."""
        return self._impl.tracing()

    def _reset(self, bank: CaseBank, case: jax.Array, roll: jax.Array) -> SimState:
        case = jnp.asarray(case, jnp.int32)
        arrays = bank.case(case)
        p, k = (
            self.n_pieces,
            candidate_count(self.config, bank.neighbours, self.n_candidates, bank.max_nodes),
        )
        t0 = jnp.zeros((), self.dtype)
        state = SimState(
            data=self._d0,
            case=case,
            substep=jnp.int32(0),
            since_refresh=jnp.int32(0),
            cand=jnp.zeros((p, k), jnp.int32),
            piece_pos=jnp.zeros((p, 3), self.dtype),
            piece_src=jnp.zeros((p,), jnp.int32),
            piece_t=t0,
            cath_pos=jnp.zeros(3, self.dtype),
            cath_quat=jnp.zeros(4, self.dtype),
            bad_acc=jnp.bool_(False),
            seg_force=jnp.zeros(self.n_segments, self.dtype),
        )
        _, d, cpos, cquat = self._at(arrays, self._d0, t0)
        d, state = self._placement(
            arrays, state.replace(cath_pos=cpos, cath_quat=cquat), d, t0, jnp.bool_(True)
        )
        qpos = d.qpos.at[self._s.rot_qpos].set(jnp.asarray(roll, self.dtype))
        return state.replace(data=d.replace(qpos=qpos))

    def substep(self, case: CaseBank, st: SimState, d, i: jax.Array):
        """One physics step with the walls placed first: (state without data, data) -> same,
        plus the (n_seg,) largest contact force on each wire segment after it.

        `case` is one case's arrays (`bank.case(state.case)`); `i` the substep's index in the
        control step (used by ``schedule="control"``).
        """
        every, refresh = self.wall_every, self.refresh
        episode = self.schedule == "episode"
        dt = jnp.asarray(self.config.timestep, self.dtype)
        t = (st.substep + 1).astype(self.dtype) * dt
        m, d, cpos, cquat = self._at(case, d, t)
        st = st.replace(cath_pos=cpos, cath_quat=cquat)
        count = st.substep if episode else i
        # CpuSim refreshes at every `refresh`-th placement since the reset; "control"
        # refreshes at every `refresh`-th placement slot of the control step.
        do_refresh = st.since_refresh >= refresh if episode else (i // every) % refresh == 0
        if every == 1:
            d, st = self._placement(case, st, d, t, do_refresh)
        else:
            d, st = jax.lax.cond(
                count % every == 0,
                lambda: self._placement(case, st, d, t, do_refresh),
                lambda: self._carry(case, st, d, t),
            )
        d, now, lost = self._impl.step(m, d, self._segment_forces)
        bad = ~jnp.all(jnp.isfinite(d.qacc)) | (jnp.max(jnp.abs(d.qacc)) > MAX_ACC) | lost
        return st.replace(substep=st.substep + 1, bad_acc=st.bad_acc | bad), d, now

    def step(self, bank: CaseBank, state: SimState, action: jax.Array) -> SimState:
        """One control step: action in [-1, 1]² -> velocity commands, `substeps` mjx.steps."""
        with self._tracing():
            return self._step(bank, state, action)

    def _step(self, bank: CaseBank, state: SimState, action: jax.Array) -> SimState:
        cfg = self.config
        a = jnp.clip(jnp.asarray(action, self.dtype).reshape(2), -1.0, 1.0)
        ctrl = a * jnp.asarray([cfg.max_insertion_mm_s, cfg.max_rotation_rad_s], self.dtype)
        case = bank.case(state.case)

        def body(carry, i):
            st, d, now = self.substep(case, *carry, i)
            return (st, d), now

        d = state.data.replace(ctrl=ctrl)
        st = state.replace(data=None, bad_acc=jnp.bool_(False))  # data rides in the carry
        (st, d), forces = jax.lax.scan(body, (st, d), jnp.arange(cfg.substeps, dtype=jnp.int32))
        load = control_step_load(jnp, forces, cfg.force_cap_n * MODEL_FORCE_PER_N)
        return st.replace(data=d, seg_force=load)  # catheter pose: the last substep's (time(st))
