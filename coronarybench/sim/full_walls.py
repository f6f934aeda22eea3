"""`full` wall mode: a ring of boxes around every centerline segment (export, CPU reference).

Inner faces are tangent to the segment's balls; boxes that would intrude into another
segment's lumen (junctions, side-branch openings) are dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coronarybench.sim.walls import Catheter
from coronarybench.vessels import geometry


@dataclass(frozen=True)
class BoxSet:
    """Boxes of the full decomposition; `group` is the tree node of the segment (0: catheter)."""

    group: np.ndarray  # (B,)
    center: np.ndarray  # (B, 3) mm, world frame at t = 0
    quat: np.ndarray  # (B, 4)
    half: np.ndarray  # (B, 3) half sizes; local z is the outward normal (thickness)


def _ring(a, b, r, n_around, thickness, overlap):
    """Boxes around the axis a -> b whose inner faces are tangent to the circle of radius r."""
    axis = b - a
    h = float(np.linalg.norm(axis))
    axis = axis / h
    e1 = geometry.any_perpendicular(axis)[0]
    e2 = np.cross(axis, e1)
    ang = 2.0 * math.pi * np.arange(n_around) / n_around
    normal = np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2
    mid = 0.5 * (a + b)
    center = mid + (r + 0.5 * thickness) * normal
    # Box frame: x along the circumference, y along the axis, z = outward normal.
    x_dir = np.cross(axis[None], normal)
    mats = np.stack([x_dir, np.broadcast_to(axis, normal.shape), normal], axis=2)
    quat = np.array([_mat_to_quat(m) for m in mats])
    half = np.tile(
        [r * math.tan(math.pi / n_around) * 1.05, 0.5 * h + overlap, 0.5 * thickness], (n_around, 1)
    )
    return center, quat, half, normal, axis, h


def _mat_to_quat(m: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(m).reshape(9))
    return q


def full_decomposition(
    points: np.ndarray,
    radii: np.ndarray,
    parent: np.ndarray,
    catheter: Catheter | None,
    n_around: int = 8,
    thickness: float = 0.5,
    drop_tol: float = 0.05,
) -> BoxSet:
    """Boxes tiling the wall of every centerline segment (and the catheter), at t = 0.

    A segment's ring uses the larger of its two radii, so no box intrudes into its own balls;
    a box is dropped where its inner face lies more than `drop_tol` inside any other ball
    (the openings of side branches at junctions).
    """
    groups, centers, quats, halves = [], [], [], []
    for i in range(1, len(points)):
        a, b = points[parent[i]], points[i]
        r = float(max(radii[parent[i]], radii[i]))
        h = float(np.linalg.norm(b - a))
        if h < 1e-9:
            continue
        center, quat, half, normal, axis, h = _ring(a, b, r, n_around, thickness, 0.1 * min(r, h))
        face = center - 0.5 * thickness * normal
        samples = np.concatenate([face, face + 0.5 * h * axis, face - 0.5 * h * axis], axis=0)
        others = np.ones(len(points), dtype=bool)
        others[[i, parent[i]]] = False
        sd = geometry.ball_signed_distance(samples, points[others], radii[others])[0]
        keep = np.all(sd.reshape(3, n_around) >= -drop_tol, axis=0)
        groups += [i] * int(keep.sum())
        centers.append(center[keep])
        quats.append(quat[keep])
        halves.append(half[keep])
    if catheter is not None:
        o, ax = np.asarray(catheter.origin), np.asarray(catheter.axis)
        # Thick enough to close the annulus between the catheter and the inlet ball.
        thick = max(thickness, float(radii[0]) - catheter.radius + thickness)
        center, quat, half, _, _, _ = _ring(
            o - catheter.length * ax, o, catheter.radius, n_around, thick, 0.0
        )
        groups += [0] * n_around
        centers.append(center)
        quats.append(quat)
        halves.append(half)
    return BoxSet(
        np.asarray(groups, dtype=np.int64),
        np.concatenate(centers),
        np.concatenate(quats),
        np.concatenate(halves),
    )
