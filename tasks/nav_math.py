"""CoronaryNav maths as pure array functions: one implementation for CPU MuJoCo and MJX.

Every function takes the array namespace `xp` (numpy or jax.numpy) first and uses only
operations both provide, with no Python branching on array values, so it can be traced by jit.
"""

from __future__ import annotations

from typing import Any

Array = Any


def centerline_projection(xp, points: Array, parent: Array, valid: Array, q: Array):
    """Nearest point on the centerline to q (3,): (segment child index, t in [0, 1], distance)."""
    points, parent, valid = xp.asarray(points), xp.asarray(parent), xp.asarray(valid)
    a = points[parent]
    ab = points - a
    denom = xp.sum(ab * ab, axis=-1)
    t = xp.clip(xp.sum((q - a) * ab, axis=-1) / xp.where(denom > 0, denom, 1.0), 0.0, 1.0)
    diff = q - a - t[:, None] * ab
    d2 = xp.where(valid, xp.sum(diff * diff, axis=-1), xp.inf)
    j = xp.argmin(d2)
    return j, t[j], xp.sqrt(d2[j])


def remaining_path(xp, points, parent, valid, dist_to_target: Array, q: Array) -> Array:
    """Distance along the tree from the centerline projection of q to the target (mm).

    `dist_to_target` holds the geodesic distance of every node to the target node; it is
    linear along each segment, so interpolating at the projection is exact.
    """
    j, t, _ = centerline_projection(xp, points, parent, valid, q)
    parent, dist_to_target = xp.asarray(parent), xp.asarray(dist_to_target)
    return (1.0 - t) * dist_to_target[parent[j]] + t * dist_to_target[j]


def nearest_centerline_points(xp, points: Array, node_valid: Array, q: Array, m: int) -> Array:
    """The m centerline nodes nearest to q, nearest first, shape (m, 3)."""
    points = xp.asarray(points)
    d = xp.where(node_valid, xp.linalg.norm(points - q, axis=-1), xp.inf)
    idx = xp.argsort(d)[:m]
    return points[idx]


def resample_from_tip(xp, points: Array, n: int, spacing: float) -> Array:
    """(n, 3) points along a polyline (proximal -> distal) at `spacing` mm from its distal end.

    Beyond the proximal end the points stay at that end (np.interp / jnp.interp clamp).
    """
    rev = points[::-1]
    seg = xp.linalg.norm(rev[1:] - rev[:-1], axis=1)
    s = xp.concatenate([xp.zeros(1, dtype=seg.dtype), xp.cumsum(seg)])
    q = xp.minimum(xp.arange(n) * spacing, s[-1])
    return xp.stack([xp.interp(q, s, rev[:, k]) for k in range(3)], axis=1)


def waypoints_passed(xp, remaining: Array, waypoint_remaining: Array) -> Array:
    """How many waypoints of the planned path the tip has reached (remaining path below theirs).

    Waypoints sit at fixed remaining-path distances; padded entries are -inf and never count.
    """
    return xp.sum(remaining <= waypoint_remaining)


def eq3_reward(
    xp,
    weights: dict[str, float],
    reached: Array,
    new_waypoints: Array,
    n_waypoints: Array,
    path_decrease_mm: Array,
    error: Array,
    stuck: Array,
) -> dict[str, Array]:
    """The four terms of Eq. 3 and their weighted sum.

    r_tar: 1 when the target is reached plus 1/n_waypoints per newly passed waypoint;
    r_path: decrease of the remaining centerline path (mm); error and stuck are indicators.
    R = w_tar r_tar + w_path r_path - w_err 1[error] - w_stuck r_stuck.
    """
    r_tar = reached.astype(float) + new_waypoints / xp.maximum(n_waypoints, 1)
    terms = {
        "tar": weights["tar"] * r_tar,
        "path": weights["path"] * path_decrease_mm,
        "err": -weights["err"] * error.astype(float),
        "stuck": -weights["stuck"] * stuck.astype(float),
    }
    terms["total"] = terms["tar"] + terms["path"] + terms["err"] + terms["stuck"]
    return terms


ROLL_STREAM = 0x524F4C4C  # "ROLL": the second word of initial_roll's seed


def initial_roll(seed: int) -> float:
    """The J-tip roll (rad, in [-π, π)) of an episode reset with integer `seed`.

    Host-side numpy on both backends, so a protocol trial (case, target, trial seed) starts
    from the same wire on CPU MuJoCo and on MJX. Its own stream (seed, "roll"): the env's
    ``np_random(seed)`` draws the case and target, and must not share the roll's first draw.
    """
    import math

    import numpy as np

    return float(np.random.default_rng([int(seed), ROLL_STREAM]).uniform(-math.pi, math.pi))
