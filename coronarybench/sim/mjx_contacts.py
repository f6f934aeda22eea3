"""Wall contact forces on the wire in MJX: per contact, and the largest per wire segment.

Both MJX implementations: JAX data has one fixed slot per possible contact; Warp data pools the
contacts of every world of a vmapped batch in one array (``contact__*``, not batched) while the
constraint rows (``efc__*``) are per world. A Warp world therefore reads its contacts through
its own rows: each of the first `nefc` rows names its contact (``efc__id``), and the row at
that contact's first address carries the contact's force. Rows past `nefc` and contacts of
other worlds contribute nothing.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np


def contact_forces(mx: Any, d: Any, geom_segment: np.ndarray) -> tuple[jax.Array, jax.Array]:
    """Per contact |force| (normal + friction, model units) and its wire segment (-1: none).

    `geom_segment` is `scene.wire_geom_segments`: the wire segment of every geom. On Warp data
    the entries are per constraint row (force 0 and segment -1 on rows that start no contact).
    """
    from mujoco import mjx
    from mujoco.mjx._src import support

    if d.impl == mjx.Impl.WARP:
        return _warp_contact_forces(mx, d, geom_segment)
    force, idx = support.contact_force_dim(mx, d, 3)
    seg = jnp.asarray(geom_segment)[d._impl.contact.geom[idx]]
    return jnp.linalg.norm(force[:, :3], axis=-1), jnp.max(seg, axis=-1)


def _warp_contact_forces(mx: Any, d: Any, geom_segment: np.ndarray):
    """contact_forces of Warp data, one entry per constraint row of this world."""
    import mujoco

    w = d._impl
    n_rows = w.efc__force.shape[-1]
    rows = jnp.arange(n_rows)
    con = jnp.clip(w.efc__id, 0, w.contact__geom.shape[0] - 1)  # the row's contact (pool index)
    c = mujoco.mjtConstraint
    kinds = np.asarray(
        [c.mjCNSTR_CONTACT_FRICTIONLESS, c.mjCNSTR_CONTACT_PYRAMIDAL, c.mjCNSTR_CONTACT_ELLIPTIC],
        np.int32,
    )
    addr = w.contact__efc_address[con]  # (rows, k) the contact's rows
    first = (rows < w.nefc) & jnp.isin(w.efc__type, kinds) & (addr[:, 0] == rows)
    dim = w.contact__dim[con]
    elliptic = int(mx.opt.cone) == mujoco.mjtCone.mjCONE_ELLIPTIC
    used = dim if elliptic else jnp.where(dim == 1, 1, 2 * (dim - 1))  # rows of the contact
    j = jnp.arange(addr.shape[1])
    f = jnp.where(
        (addr >= 0) & (j < used[:, None]), w.efc__force[jnp.clip(addr, 0, n_rows - 1)], 0.0
    )
    if elliptic:  # normal, then the two tangential rows, in the contact frame
        vec = f[:, :3]
    else:  # support._decode_pyramid: normal = sum of the edges, friction_i = (f_2i - f_2i+1) mu_i
        i = np.arange(min(2, addr.shape[1] // 2))
        mu = w.contact__friction[con][:, i]
        vec = jnp.concatenate([f.sum(-1, keepdims=True), (f[:, 2 * i] - f[:, 2 * i + 1]) * mu], -1)
    seg = jnp.max(jnp.asarray(geom_segment)[w.contact__geom[con]], axis=-1)
    return jnp.where(first, jnp.linalg.norm(vec, axis=-1), 0.0), jnp.where(first, seg, -1)


def segment_forces(mx: Any, d: Any, geom_segment: np.ndarray, n_seg: int) -> jax.Array:
    """(n_seg,) the largest contact force on each wire segment now (model units)."""
    force, seg = contact_forces(mx, d, geom_segment)
    out = jnp.zeros(n_seg, force.dtype)
    return out.at[jnp.maximum(seg, 0)].max(jnp.where(seg >= 0, force, 0.0))
