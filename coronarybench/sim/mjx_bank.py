"""Vessel cases as arrays for MJX: a padded `CaseBank` and the moving geometry of one case.

Every case is padded to the same number of nodes and stacked, so one compiled program serves
every case. The functions here are MotionBasis, the catheter and the signed distance of
scene.Case in JAX, for one case's arrays (`bank.case(i)`); they are pure and traceable.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from coronarybench.errors import InputError
from coronarybench.sim.scene import Case
from coronarybench.sim.walls import Catheter

FAR_MM = 1.0e4  # padded balls sit this far from the inlet with radius 0 (never the nearest)


@struct.dataclass
class CaseBank:
    """Arrays of every case, padded to N nodes and stacked (leading axis C; `case(i)` drops it).

    Motion is MotionBasis split into space and time: d(s_n, t) = factors_n @ G(t) + offset_n
    + resp_amp sin²(resp_omega t) resp_dir with G(t) = [sin(omega_h t) dir_h; cos(...) dir_h].
    """

    centers: jax.Array  # (C, N, 3) ball centres at t = 0 (mm); padding FAR_MM away
    radii: jax.Array  # (C, N); padding 0
    tangents: jax.Array  # (C, N, 3)
    arclength: jax.Array  # (C, N)
    node_valid: jax.Array  # (C, N) bool: a real node
    seg_valid: jax.Array  # (C, N) bool: a real segment parent[n] -> n (TreeArrays.valid)
    parent: jax.Array  # (C, N) int32
    n_nodes: jax.Array  # (C,) int32
    factors: jax.Array  # (C, N, 2H)
    offset: jax.Array  # (C, N, 3)
    omega: jax.Array  # (C, H) 2π h f_c
    dirs: jax.Array  # (C, H, 3)
    resp_amp: jax.Array  # (C,)
    resp_omega: jax.Array  # (C,) π f_r
    resp_dir: jax.Array  # (C, 3)
    ostium_factors: jax.Array  # (C, 2H) the catheter moves with s = 0
    ostium_offset: jax.Array  # (C, 3)
    cath_origin: jax.Array  # (C, 3)
    cath_axis: jax.Array  # (C, 3)
    cath_radius: jax.Array  # (C,)
    cath_length: jax.Array  # (C,)
    # (C, N, L) int32 geodesic neighbourhoods (SimConfig.geodesic_reach_mm; L = 1: unused)
    neighbours: jax.Array

    @property
    def n_cases(self) -> int:
        return int(self.centers.shape[0])

    @property
    def max_nodes(self) -> int:
        return int(self.centers.shape[-2])

    def case(self, index: jax.Array | int) -> CaseBank:
        """One case's arrays (the leading axis indexed away; traceable)."""
        return jax.tree.map(lambda x: x[index], self)


def case_bank(cases: list[Case], max_nodes: int | None = None, dtype: Any = None) -> CaseBank:
    """Stack `cases` (scene.make_case) padded to `max_nodes` nodes (default: the largest)."""
    if not cases:
        raise InputError("case bank", "no cases")
    n = max(c.tree.n_nodes for c in cases) if max_nodes is None else int(max_nodes)
    dtype = dtype or jnp.zeros(0).dtype  # float32, or float64 under jax_enable_x64
    rows: dict[str, list[np.ndarray]] = {}
    for c in cases:
        k = c.tree.n_nodes
        if k > n:
            raise InputError(c.tree.name, f"{k} nodes do not fit the padded size {n}")
        pad = n - k
        basis, ostium = c.basis, c._ostium_basis
        p = c.motion
        h = len(p.harmonic_weights)
        dirs = basis._dirs

        def padded(a: np.ndarray, fill: float, k: int = k, pad: int = pad) -> np.ndarray:
            a = np.array(a, dtype=np.float64)
            return np.concatenate([a, np.full((pad,) + a.shape[1:], fill)]) if pad else a

        centers = padded(c.centers, 0.0)
        centers[k:] = np.asarray(c.centers[0]) + FAR_MM
        parent = np.zeros(n, dtype=np.int32)
        parent[1:k] = c.tree.parent[1:]
        seg_valid = np.zeros(n, dtype=bool)
        seg_valid[1:k] = True
        tang = padded(c.tangents, 0.0)
        tang[k:, 2] = 1.0
        entry = {
            "centers": centers,
            "radii": padded(c.radii, 0.0),
            "tangents": tang,
            "arclength": padded(c.arclength, 0.0),
            "node_valid": np.arange(n) < k,
            "seg_valid": seg_valid,
            "parent": parent,
            "n_nodes": np.int32(k),
            "factors": padded(basis.factors, 0.0),
            "offset": padded(basis.offset, 0.0),
            "omega": 2.0 * np.pi * p.heart_rate_hz * np.arange(1, h + 1),
            "dirs": np.asarray(dirs),
            "resp_amp": np.float64(p.respiratory_range_mm),
            "resp_omega": np.float64(np.pi * p.respiratory_rate_hz),
            "resp_dir": np.asarray(basis._resp_dir),
            "ostium_factors": ostium.factors[0],
            "ostium_offset": ostium.offset[0],
            "cath_origin": np.asarray(c.catheter.origin),
            "cath_axis": np.asarray(c.catheter.axis),
            "cath_radius": np.float64(c.catheter.radius),
            "cath_length": np.float64(c.catheter.length),
            "neighbours": np.zeros((n, 1), dtype=np.int32)
            if c.neighbours is None
            else np.concatenate([c.neighbours, np.zeros((pad, c.neighbours.shape[1]), int)]),
        }
        for key, v in entry.items():
            rows.setdefault(key, []).append(v)
    shapes = {k: {np.shape(v) for v in vs} for k, vs in rows.items()}
    if len(shapes["omega"]) > 1:
        raise InputError("case bank", "all cases need the same number of cardiac harmonics")

    def stack(key: str) -> jax.Array:
        a = np.stack(rows[key])
        if a.dtype == bool:
            return jnp.asarray(a)
        if key in ("parent", "n_nodes", "neighbours"):
            return jnp.asarray(a, dtype=jnp.int32)
        return jnp.asarray(a, dtype=dtype)

    return CaseBank(**{key: stack(key) for key in rows})


def _time_rows(case: CaseBank, t: jax.Array) -> tuple[jax.Array, jax.Array]:
    """G(t) (2H, 3) and the respiratory shift (3,) of one case at time t."""
    w = case.omega * t
    rows = jnp.stack([jnp.sin(w)[:, None] * case.dirs, jnp.cos(w)[:, None] * case.dirs], axis=1)
    resp = case.resp_amp * jnp.sin(case.resp_omega * t) ** 2
    return rows.reshape(-1, 3), resp * case.resp_dir


def displacement_of(case: CaseBank, t: jax.Array, index: jax.Array | None = None) -> jax.Array:
    """d(s_n, t) (..., 3) of the balls at `index` (all if None); MotionBasis in JAX."""
    rows, resp = _time_rows(case, t)
    f = case.factors if index is None else case.factors[index]
    c = case.offset if index is None else case.offset[index]
    return f @ rows + c + resp


def centers_at(case: CaseBank, t: jax.Array, index: jax.Array | None = None) -> jax.Array:
    """Displaced ball centres at time t (Case.centers_at)."""
    c = case.centers if index is None else case.centers[index]
    return c + displacement_of(case, t, index)


def catheter_at(case: CaseBank, t: jax.Array) -> Catheter:
    """The guide catheter at time t (moves rigidly with the ostium), with array fields."""
    rows, resp = _time_rows(case, t)
    o = case.cath_origin + case.ostium_factors @ rows + case.ostium_offset + resp
    return Catheter(o, case.cath_axis, case.cath_radius, case.cath_length)


def signed_distance(case: CaseBank, points: jax.Array, t: jax.Array) -> jax.Array:
    """Signed distance (mm) of points (K, 3) to the moving lumen ∪ catheter (a fused min)."""
    c = centers_at(case, t)
    diff = points[:, None, :] - c[None]
    d = jnp.sqrt(jnp.sum(diff * diff, axis=-1)) - case.radii[None]
    sd = jnp.min(jnp.where(case.node_valid[None], d, jnp.inf), axis=1)
    cath = catheter_at(case, t)
    u = (cath.origin - points) @ cath.axis
    rho = points - (cath.origin - u[:, None] * cath.axis)
    inside = (u >= 0.0) & (u <= cath.length)
    sd_c = jnp.where(inside, jnp.linalg.norm(rho, axis=-1) - cath.radius, jnp.inf)
    return jnp.minimum(sd, sd_c)
