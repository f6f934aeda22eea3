"""Wall pieces for the lumen M = ∪ B(c_n, r_n) ∪ (guide catheter tube): placement maths.

Two modes share one definition of the wall (the union of balls, plus the catheter tube):

* `local`: a fixed pool of half-spaces (MuJoCo planes on mocap bodies), a few per wire
  segment, each paired only with the capsule of its part [f0, f1] of that segment (each segment
  carries one capsule per piece, scene.py). Every substep a piece's plane is put through the
  wall point nearest the worst (most outward) sample of its part of the segment, facing the
  lumen and parallel to the segment; a piece whose samples are all far from the wall
  (including the degenerate "wire on the axis" case, where the normal is undefined) is
  parked far outside. Contact work is O(wire segments) and the compiled model does not
  depend on the vessel case.
* `full`: a ring of boxes around every centerline segment (`full_walls.py`), for export and
  as a CPU reference.

The placement functions take an array namespace `xp` (numpy or jax.numpy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coronarybench.sim.config import SimConfig
from coronarybench.vessels import geometry

FAR = 1.0e6  # signed distance standing for "not inside this part of the lumen"


@dataclass(frozen=True)
class Catheter:
    """Straight guide-catheter tube behind the ostium: axial range [0, length] behind `origin`.

    `axis` is the unit inlet direction pointing into the vessel; the tube occupies the points
    o - u·axis + ρ with 0 <= u <= length and |ρ| < radius (ρ ⟂ axis).
    """

    origin: tuple[float, float, float]
    axis: tuple[float, float, float]
    radius: float
    length: float


def quat_z_to(v, xp=np):
    """Unit quaternions (w, x, y, z) rotating +z onto the unit vectors v (..., 3)."""
    v = xp.asarray(v)
    # Half-way quaternion [1 + z·v, z × v]; at v = -z use a half turn about x (the 1e-6
    # margin also catches v = -z in float32, where -1 + 1e-9 rounds to -1).
    q = xp.stack([1.0 + v[..., 2], -v[..., 1], v[..., 0], xp.zeros_like(v[..., 0])], axis=-1)
    flip = (v[..., 2] < -1.0 + 1e-6)[..., None]
    q = xp.where(flip, xp.asarray([0.0, 1.0, 0.0, 0.0]), q)
    return q / xp.linalg.norm(q, axis=-1, keepdims=True)


def relative_wall_velocity(displacement, t, dt: float, ball, xp=np):
    """Velocity (P, 3) over the substep ending at t of the walls on balls `ball` (P,), from
    `displacement(t, index)` (MotionBasis or mjx_bank.displacement_of), relative to ball 0
    (s = 0, where the catheter is): the wire's velocities are relative to its mocap parent."""
    idx = xp.append(ball, 0)
    step = displacement(t, idx) - displacement(t - dt, idx)
    return (step[:-1] - step[-1]) / dt


def moving_wall_shift(pos, quat, velocity, tau: float, mode: str = "both", xp=np):
    """Pieces (P, 3) moved along their inward normal by tau · (v · m) for wall velocities v.

    MuJoCo's contact reference acceleration is -b J qdot - k r, with J qdot the wire's normal
    velocity alone: a mocap wall has no velocity, so a wall moving at v damps a wire that moves
    with it, and a wire wedged across a moving lumen is squeezed by both walls (the moving
    walls' wall-force errors, benchmarks.md session 21). Moving the plane by tau v·m with
    tau = b / k turns the law into -b (J qdot - v·m) - k r (less a timestep where the plane
    already stands at its end-of-step place: SimConfig.wall_velocity_lead). `mode` "approach"
    / "recede" keeps only v·m > 0 / < 0, walls moving into / out of the lumen.
    """
    w, x, y, z = (quat[..., i] for i in range(4))
    m = xp.stack([2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)], -1)
    u = xp.sum(velocity * m, axis=-1)
    if mode == "approach":
        u = xp.maximum(u, 0.0)
    elif mode == "recede":
        u = xp.minimum(u, 0.0)
    return pos + (tau * u)[..., None] * m


def _perpendicular(v, xp=np):
    """A unit vector perpendicular to each row of v (xp version of geometry.any_perpendicular)."""
    a = xp.abs(v)
    axis = xp.where(
        (a[..., 0] <= a[..., 1])[..., None] & (a[..., 0] <= a[..., 2])[..., None],
        xp.asarray([1.0, 0.0, 0.0]),
        xp.where(
            (a[..., 1] <= a[..., 2])[..., None],
            xp.asarray([0.0, 1.0, 0.0]),
            xp.asarray([0.0, 0.0, 1.0]),
        ),
    )
    p = xp.cross(v, axis)
    return p / xp.linalg.norm(p, axis=-1, keepdims=True)


def lumen_wall(queries, centers, radii, tangents, catheter: Catheter | None, xp=np):
    """Nearest wall of the lumen for each query: (wall point, outward normal, signed distance).

    See `lumen_wall_source`, which also says which ball (or the catheter) gave each wall.
    """
    return lumen_wall_source(queries, centers, radii, tangents, catheter, xp)[:3]


def lumen_wall_source(
    queries, centers, radii, tangents, catheter: Catheter | None, xp=np, blend_mm: float = 0.0
):
    """(wall point, outward normal, signed distance, source) for each query.

    source is the index of the ball whose wall it is (along the ball axis of `centers`), or -1
    for the catheter.
    `blend_mm` > 0: the normal is the mean of the balls' normals weighted by
    exp(-(sd_i - sd_min) / blend_mm), and the wall point lies |sd| from the query along it. A
    union of balls is creased where two spheres meet; a wire point at a crease is nearly
    equidistant from both, and the nearest ball's normal jumped between them from one substep to
    the next (at a side branch's lip, by up to 170 deg: synthetic test/6, pieces 52-53), so each
    plane held for one substep and the wire worked its way out. Blending rounds the crease off
    over about `blend_mm`; far from a crease the normal is the nearest ball's. A ball repeated
    among the candidates counts once per copy (neighbours.distinct_radii disables copies).

    queries (K, 3); centers (N, 3) / radii (N,) / tangents (N, 3) shared by all queries, or
    (K, C, 3) / (K, C) / (K, C, 3) per-query candidate balls. As in VesselTree.nearest_wall the
    wall is that of the most-containing ball; at a ball centre the normal is taken perpendicular
    to the centerline tangent. The catheter tube (origin/axis already displaced) joins the union.
    """
    q = xp.asarray(queries)
    c = xp.asarray(centers)
    r = xp.asarray(radii)
    tan = xp.asarray(tangents)
    if c.ndim == 2:
        diff = q[:, None, :] - c[None]
        rr = r[None]
    else:
        diff = q[:, None, :] - c
        rr = r
    dist = xp.sqrt(xp.sum(diff * diff, axis=-1))
    sd_all = dist - rr
    j = xp.argmin(sd_all, axis=1)
    rows = xp.arange(q.shape[0])
    sd = sd_all[rows, j]
    v = diff[rows, j]
    norm = dist[rows, j][:, None]
    t_j = tan[j] if tan.ndim == 2 else tan[rows, j]
    degenerate = norm < 1e-6
    normal = v / xp.where(degenerate, 1.0, norm)
    if xp is not np or degenerate.any():  # numpy: build the fallback only when needed
        normal = xp.where(degenerate, _perpendicular(t_j, xp), normal)
    if blend_mm > 0.0:
        weight = xp.exp(-(sd_all - sd[:, None]) / blend_mm)
        unit = diff / xp.maximum(dist, 1e-6)[..., None]  # a query at a centre adds nothing
        mixed = xp.sum(weight[..., None] * unit, axis=1)
        size = xp.linalg.norm(mixed, axis=-1, keepdims=True)
        # opposed normals that cancel (a query midway between two centres): the nearest's
        normal = xp.where(size > 1e-3, mixed / xp.maximum(size, 1e-3), normal)
        wall = q - sd[:, None] * normal
    else:
        r_j = rr[0, j] if c.ndim == 2 else rr[rows, j]
        wall = q - v + r_j[:, None] * normal
    if catheter is None:
        return wall, normal, sd, j
    o = xp.asarray(catheter.origin)
    a = xp.asarray(catheter.axis)
    u = (o - q) @ a  # distance behind the ostium
    on_axis = o - u[:, None] * a
    rho = q - on_axis
    rn = xp.sqrt(xp.sum(rho * rho, axis=-1))
    inside_range = (u >= 0.0) & (u <= catheter.length)
    sd_c = xp.where(inside_range, rn - catheter.radius, FAR)
    deg_c = (rn < 1e-6)[:, None]
    n_c = rho / xp.where(deg_c, 1.0, rn[:, None])
    if xp is not np or deg_c.any():
        n_c = xp.where(deg_c, _perpendicular(xp.broadcast_to(a, q.shape), xp), n_c)
    w_c = on_axis + catheter.radius * n_c
    use_c = (sd_c < sd)[:, None]
    return (
        xp.where(use_c, w_c, wall),
        xp.where(use_c, n_c, normal),
        xp.minimum(sd, sd_c),
        xp.where(use_c[:, 0], -1, j),
    )


def lumen_signed_distance(queries, centers, radii, catheter: Catheter | None) -> np.ndarray:
    """Signed distance (mm, negative inside) to the union of balls ∪ catheter (numpy, chunked)."""
    q = np.asarray(queries, dtype=np.float64).reshape(-1, 3)
    sd = geometry.ball_signed_distance(q, np.asarray(centers), np.asarray(radii))[0]
    if catheter is None:
        return sd
    o, a = np.asarray(catheter.origin), np.asarray(catheter.axis)
    u = (o - q) @ a
    rho = q - (o - u[:, None] * a)
    sd_c = np.where(
        (u >= 0.0) & (u <= catheter.length), np.linalg.norm(rho, axis=1) - catheter.radius, FAR
    )
    return np.minimum(sd, sd_c)


def candidate_balls(queries: np.ndarray, centers: np.ndarray, radii: np.ndarray, k: int):
    """Indices (K, k) of the k balls with the smallest signed distance to each query.

    Refreshed once per control step, they keep the per-substep wall search O(K k) instead of
    O(K N) (the wire and wall move a few mm at most between refreshes).
    """
    q = np.asarray(queries).reshape(-1, 3)
    k = min(k, len(centers))
    d = np.linalg.norm(q[:, None, :] - centers[None], axis=-1) - radii[None]
    return np.argpartition(d, k - 1, axis=1)[:, :k]


@dataclass(frozen=True)
class LocalPool:
    """Which wire segment each local wall piece serves and the part of it [f0, f1] (fractions)."""

    segment: np.ndarray  # (P,) int
    f0: np.ndarray  # (P,)
    f1: np.ndarray  # (P,)

    @property
    def n_pieces(self) -> int:
        return len(self.segment)

    def sample_fractions(self, n_samples: int = 3) -> np.ndarray:
        """(P, S) fractions along each piece's segment where the wire is tested."""
        w = np.linspace(0.0, 1.0, n_samples)
        return self.f0[:, None] + (self.f1 - self.f0)[:, None] * w[None]

    def spaced_fractions(self, seg_len: np.ndarray, spacing_mm: float) -> np.ndarray:
        """sample_fractions with samples at most `spacing_mm` apart along the longest piece
        (at least 3). At 1.5 mm spacing the worst point of a 3 mm piece in a 0.6 mm-radius
        bend fell between samples: the plane sat 0.2 mm too shallow (synthetic test/1)."""
        piece_len = (self.f1 - self.f0) * np.asarray(seg_len)[self.segment]
        return self.sample_fractions(max(3, int(np.ceil(piece_len.max() / spacing_mm)) + 1))


def local_pool(
    segment_lengths: np.ndarray, piece_mm: float = 4.0, min_pieces: int = 2
) -> LocalPool:
    """max(min_pieces, ceil(l / piece_mm)) pieces per segment.

    One plane constrains one direction: a segment touching two walls at once (both ends of a
    long segment in a bend; the tip in the corner of a dead end, against the cap and the side)
    needs a piece for each, or the second contact is let through (measured: the tip left a
    dead-end tube within one control step with one piece per segment).
    """
    seg, f0, f1 = [], [], []
    for i, length in enumerate(np.asarray(segment_lengths)):
        n = max(min_pieces, math.ceil(length / piece_mm - 1e-9))
        for k in range(n):
            seg.append(i)
            f0.append(k / n)
            f1.append((k + 1) / n)
    return LocalPool(np.asarray(seg), np.asarray(f0), np.asarray(f1))


def place_local_pieces(
    samples,
    fractions,
    directions,
    centers,
    radii,
    tangents,
    catheter: Catheter | None,
    wire_radius: float,
    park_gap: float = 0.5,
    park_distance: float = 50.0,
    end_fade: tuple[float, float] = (0.3, 0.8),
    xp=np,
    at_clearance: bool = False,
    pinch_guard: bool = False,
    blend_mm: float = 0.0,
):
    """Mocap poses (P, 3), (P, 4) of the local half-space pieces for wire samples (P, S, 3).

    Each piece takes the sample with the largest signed distance; its plane passes through the
    wall point nearest that sample, +z facing the lumen. The plane normal is the wall normal
    with its component along the segment (`directions` (P, 3)) removed: a plane tilted
    against a long segment cuts it a few mm away, where the segment is well inside (measured
    on a 15 mm bend: spurious 1-2 mm deep contacts and NaN). Only where the worst sample is
    the segment's distal end (`fractions` (P, S) = 1) and the wall is ahead of it (n·z > 0,
    e.g. the tip meeting a carina or a dead end), or its proximal end with the wall behind, is
    the true normal kept (fading in over |n·z| in `end_fade`): then the rest of the segment
    lies away from the plane and cannot be cut by it. Pieces whose worst sample's surface is
    more than `park_gap` inside the wall are moved `park_distance` outward (parked).
    `at_clearance`: put the plane at the worst sample's true clearance along the projected
    normal instead of through the wall point, which lies only D·sqrt(1 - (n·z)²) from it: in
    narrow bends the planes either side of a joint then closed in on the wire (a 1.7 kN pinch
    on synthetic test/1, benchmarks/containment_probe.py --substeps-at).
    `pinch_guard`: pieces p and p + 1 are neighbours along the wire (local_pool's order). Where
    two neighbours face each other (normals opposed) with less than the wire's diameter between
    their planes, no pose of the wire satisfies both: the shallower of the two is parked. Such
    pairs arise where the nearest-ball normal flips, at a bifurcation's crotch or a side
    branch's ostium (a wire crossing it touched two balls whose normals were opposed across
    the segment), and squeezed the wire with 200-300 N (expert_diagnose.py --contacts).
    Also returns the worst signed distance per piece (for diagnostics) and the source of each
    piece's wall (ball index along the ball axis of `centers`, -1: catheter), by which a
    caller can move the piece with the wall between placements. `blend_mm`: see
    lumen_wall_source.
    """
    s = xp.asarray(samples)
    p, n_s = s.shape[0], s.shape[1]
    flat = s.reshape(p * n_s, 3)
    per_piece = (centers, radii, tangents)
    if xp.asarray(centers).ndim == 3:  # per-piece candidates -> per-sample candidates
        centers = xp.repeat(xp.asarray(centers), n_s, axis=0)
        radii = xp.repeat(xp.asarray(radii), n_s, axis=0)
        tangents = xp.repeat(xp.asarray(tangents), n_s, axis=0)
    wall, normal, sd, src = lumen_wall_source(flat, centers, radii, tangents, catheter, xp)
    sd = sd.reshape(p, n_s)
    k = xp.argmax(sd, axis=1)
    rows = xp.arange(p)
    w = wall.reshape(p, n_s, 3)[rows, k]
    n = normal.reshape(p, n_s, 3)[rows, k]
    worst = sd[rows, k]
    source = src.reshape(p, n_s)[rows, k]
    if blend_mm > 0.0:  # only the worst sample's wall is used: blend it alone
        w, n, _, _ = lumen_wall_source(s[rows, k], *per_piece, catheter, xp, blend_mm)
    z = xp.asarray(directions)
    nz = xp.sum(n * z, axis=-1, keepdims=True)
    f = xp.asarray(fractions)[rows, k][:, None]
    end_facing = ((f > 1.0 - 1e-6) & (nz > 0.0)) | ((f < 1e-6) & (nz < 0.0))
    lo, hi = end_fade
    keep = xp.where(end_facing, xp.clip((xp.abs(nz) - lo) / (hi - lo), 0.0, 1.0), 0.0)
    n_p = n - (1.0 - keep) * nz * z
    norm = xp.linalg.norm(n_p, axis=-1, keepdims=True)
    # A wall normal along the segment has no part across it: keep the true normal there, or,
    # with the plane at the clearance, take any direction across (a plane across the segment
    # at the wall ahead of a middle sample would cut the rest of the piece).
    fallback = _perpendicular(z, xp) if at_clearance else n
    n_p = xp.where(norm > 1e-6, n_p / xp.where(norm > 1e-6, norm, 1.0), fallback)
    if at_clearance:
        w = s[rows, k] - worst[:, None] * n_p  # sd < 0 inside: the plane D outward of the sample
    parked = (worst + wire_radius < -park_gap)[:, None]
    if pinch_guard and p > 1:
        parked = parked | _pinched(w, n_p, worst, wire_radius, xp)[:, None]
    pos = xp.where(parked, w + park_distance * n_p, w)
    return pos, quat_z_to(-n_p, xp), worst, source


def placement_options(config: SimConfig) -> dict:
    """place_local_pieces' keyword options from a SimConfig (one place for both backends)."""
    return {
        "park_gap": config.park_gap_mm,
        "end_fade": config.end_fade,
        "at_clearance": config.plane_at_clearance,
        "pinch_guard": config.pinch_guard,
        "blend_mm": config.wall_blend_mm,
    }


def _pinched(w, n, worst, wire_radius: float, xp=np):
    """(P,) bool: the shallower piece of each neighbour pair (p, p + 1) whose planes (points w,
    outward normals n) face each other closer than 2 · wire_radius apart."""
    a, b = n[:-1], n[1:]
    opposed = xp.sum(a * b, axis=-1) < -0.5
    m = a - b  # the pair's common axis, pointing out through the plane of p
    m = m / xp.maximum(xp.linalg.norm(m, axis=-1, keepdims=True), 1e-9)
    gap = xp.sum((w[:-1] - w[1:]) * m, axis=-1)
    pinch = opposed & (gap < 2.0 * wire_radius)
    first_shallower = worst[:-1] < worst[1:]
    none = xp.zeros((1,), dtype=bool)
    return xp.concatenate([pinch & first_shallower, none]) | xp.concatenate(
        [none, pinch & ~first_shallower]
    )
