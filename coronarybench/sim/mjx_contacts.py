"""Wall contact forces on the wire in MJX: per contact, and the largest per wire segment."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np


def contact_forces(mx: Any, d: Any, geom_segment: np.ndarray) -> tuple[jax.Array, jax.Array]:
    """Per contact |force| (normal + friction, model units) and its wire segment (-1: none).

    `geom_segment` is `scene.wire_geom_segments`: the wire segment of every geom.
    """
    from mujoco.mjx._src import support

    force, idx = support.contact_force_dim(mx, d, 3)
    seg = jnp.asarray(geom_segment)[d._impl.contact.geom[idx]]
    return jnp.linalg.norm(force[:, :3], axis=-1), jnp.max(seg, axis=-1)


def segment_forces(mx: Any, d: Any, geom_segment: np.ndarray, n_seg: int) -> jax.Array:
    """(n_seg,) the largest contact force on each wire segment now (model units)."""
    force, seg = contact_forces(mx, d, geom_segment)
    out = jnp.zeros(n_seg, force.dtype)
    return out.at[jnp.maximum(seg, 0)].max(jnp.where(seg >= 0, force, 0.0))
