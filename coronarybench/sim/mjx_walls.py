"""The `local` wall pieces of one MJX env: their placement for a wire pose, as pure JAX.

`place_walls` is CpuSim._place_walls with jax.numpy: per-piece candidate balls (refreshed where
asked, from the geodesic walk or the nearest balls in space), then `walls.place_local_pieces`
on the moving balls and the catheter, each piece shifted for its wall's velocity
(`SimConfig.wall_velocity`). `carried_walls` moves the last placement with the
displacement of each piece's source ball, for ``wall_every > 1``. Used by mjx_sim.MjxSim.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from coronarybench.sim.config import SimConfig
from coronarybench.sim.mjx_bank import CaseBank, catheter_at, centers_at, displacement_of
from coronarybench.sim.neighbours import candidate_count, distinct_radii, piece_candidates
from coronarybench.sim.walls import (
    moving_wall_shift,
    place_local_pieces,
    placement_options,
    relative_wall_velocity,
)

__all__ = ["carried_walls", "place_walls"]


def place_walls(
    config: SimConfig,
    case: CaseBank,
    frames: tuple[jax.Array, jax.Array],
    t: jax.Array,
    cand: jax.Array,
    refresh: jax.Array,
    *,
    segment: np.ndarray,
    fractions: np.ndarray,
    seg_len: np.ndarray,
    n_candidates: int,
    wire_radius: float,
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Local pieces for the wire pose `frames` = (start, direction) at time t.

    `case` is one case's arrays. Returns (pos (P, 3), quat (P, 4), source ball (P,),
    candidates (P, K)); the candidates are recomputed where `refresh`.
    """
    start, direction = frames
    dtype = start.dtype
    along = jnp.asarray(fractions * seg_len[segment][:, None], dtype)
    samples = start[segment][:, None, :] + along[..., None] * direction[segment][:, None, :]
    k = candidate_count(config, case.neighbours, n_candidates, case.max_nodes)
    geodesic = config.geodesic_reach_mm > 0.0

    def new_candidates() -> jax.Array:
        mid, c = samples[:, samples.shape[1] // 2], centers_at(case, t)
        return piece_candidates(
            mid, c, case.radii, case.node_valid, case.neighbours, k, geodesic,
            config.geodesic_walk,
        )  # fmt: skip

    cand = jax.lax.cond(refresh, new_candidates, lambda: cand)
    pos, quat, _, src = place_local_pieces(
        samples,
        jnp.asarray(fractions, dtype),
        direction[segment],
        centers_at(case, t, cand),
        distinct_radii(cand, case.radii, jnp),
        case.tangents[cand],
        catheter_at(case, t),
        wire_radius,
        xp=jnp,
        **placement_options(config),
    )
    ball = jnp.take_along_axis(cand, jnp.maximum(src, 0)[:, None], axis=1)[:, 0]
    # The catheter moves with the ostium: ball 0 (s = 0) carries the same displacement.
    src = jnp.where(src < 0, 0, ball).astype(jnp.int32)
    if config.wall_velocity != "off":  # each wall moves with its source ball over the substep
        dt = jnp.asarray(config.timestep, dtype)
        v = relative_wall_velocity(partial(displacement_of, case), t, dt, src, xp=jnp)
        tau = config.wall_velocity_lead
        pos = moving_wall_shift(pos, quat, v, tau, config.wall_velocity, xp=jnp)
    return pos, quat, src, cand


def carried_walls(
    case: CaseBank, pos: jax.Array, src: jax.Array, t_placed: jax.Array, t: jax.Array
) -> jax.Array:
    """Piece positions at time t when placed at `pos` at t_placed: each rides with its ball."""
    return pos + displacement_of(case, t, src) - displacement_of(case, t_placed, src)
