"""Polyline helpers of the scripted expert: arclength positions on the planned path and wire."""

from __future__ import annotations

import numpy as np

from coronarybench.vessels.curves import arclength


def points_at(path: np.ndarray, s: np.ndarray | float) -> np.ndarray:
    """The points at arclengths `s` along `path` (clipped to its ends); shape s.shape + (3,)."""
    cum = arclength(path)
    x = np.clip(np.asarray(s, dtype=float), 0.0, cum[-1])
    return np.stack([np.interp(x, cum, path[:, k]) for k in range(3)], axis=-1)


def point_at(path: np.ndarray, s: float) -> np.ndarray:
    """The point at arclength s along `path` (clipped to its ends)."""
    return points_at(path, float(s))


def project_on_polyline(path: np.ndarray, q: np.ndarray) -> tuple[float, float]:
    """(arclength along `path` of the point nearest q, distance of q to the path)."""
    a, b = path[:-1], path[1:]
    ab = b - a
    den = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    t = np.clip(np.sum((q - a) * ab, axis=1) / den, 0.0, 1.0)
    d = np.linalg.norm(a + t[:, None] * ab - q, axis=1)
    i = int(np.argmin(d))
    s = np.concatenate([[0.0], np.cumsum(np.sqrt(den))])
    return float(s[i] + t[i] * np.sqrt(den[i])), float(d[i])


def point_back(wire: np.ndarray, back_mm: float) -> np.ndarray:
    """The wire point `back_mm` proximal of the tip (wire points run proximal -> distal)."""
    return point_at(wire[::-1], back_mm)
