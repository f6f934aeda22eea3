"""Geodesic ball neighbourhoods: which balls a wall piece may take its wall from.

The nearest balls in space include those of a neighbouring branch where two daughter vessels
run side by side past a bifurcation. A wire pushed against the thin septum between them then
met one plane from each vessel, facing each other; the pinch guard parked one of them and the
wire went through the septum into the other vessel (synthetic test/6 and test/9: 0.4-0.6 mm
out, the worst pieces' samples nearest balls 9-16 mm apart along the tree but 3-4 mm apart in
space, benchmarks/containment_probe.py). Walking each piece's anchor ball along the tree and
taking candidates only within `reach_mm` of it along the centerline keeps a piece in the
vessel it came along.
"""

from __future__ import annotations

import heapq

import numpy as np


def geodesic_neighbours(
    parent: np.ndarray, points: np.ndarray, reach_mm: float, count: int
) -> np.ndarray:
    """(N, count) for every tree node, the nodes within `reach_mm` of it along the tree,
    nearest first; rows with fewer are padded with the node itself (a repeated candidate
    changes no minimum). Nodes beyond `count` are dropped, the farthest first."""
    n = len(parent)
    adj: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for i in range(1, n):
        p = int(parent[i])
        if p < 0:
            continue
        w = float(np.linalg.norm(points[i] - points[p]))
        adj[i].append((p, w))
        adj[p].append((i, w))
    out = np.empty((n, count), dtype=np.int64)
    for i in range(n):
        seen = {i: 0.0}
        heap = [(0.0, i)]
        order = []
        while heap and len(order) < count:
            d, j = heapq.heappop(heap)
            if d > seen.get(j, np.inf):
                continue
            order.append(j)
            for k, w in adj[j]:
                dk = d + w
                if dk <= reach_mm and dk < seen.get(k, np.inf):
                    seen[k] = dk
                    heapq.heappush(heap, (dk, k))
        out[i, : len(order)] = order
        out[i, len(order) :] = i
    return out


def walk_anchor(mid, centers, radii, neighbours, xp=np):
    """(P,) an anchor ball for each piece, whose middle samples `mid` (P, 3) run proximal to
    distal along the wire; `centers` (N, 3) displaced now, `neighbours` (N, L).

    The wire enters the tree at the ostium (node 0) and runs on through it: each piece's anchor
    is found among the neighbours of the previous piece's, the first (nearest along the tree)
    ball that contains its sample, or, where none does (the wire outside), the nearest one. So
    an anchor cannot jump across a septum to a vessel that is close in space but far along the
    tree. Stateless: it depends on the wire's pose only (no history to diverge between
    backends).
    """

    def step(prev, m):
        cand = neighbours[prev]
        d = xp.linalg.norm(m[None] - centers[cand], axis=-1) - radii[cand]
        inside = d < 0.0
        anchor = cand[xp.where(xp.any(inside), xp.argmax(inside), xp.argmin(d))]
        return anchor, anchor

    if xp is np:
        prev, out = 0, []
        for m in mid:
            prev, _ = step(prev, m)
            out.append(prev)
        return np.asarray(out)
    import jax

    return jax.lax.scan(step, xp.zeros((), neighbours.dtype), mid)[1]


def path_anchors(mid, centers, radii, neighbours, xp=np):
    """(P,) anchors of all pieces chosen together: the chain of balls b_0..b_P-1, each among
    the previous one's neighbours (b_0 among the ostium's), that keeps the samples `mid`
    (P, 3) inside, summed over pieces (cost relu(sd) + 0.01 sd: outside costs, among balls
    that contain the sample the deeper ones win ties). A dynamic programme over the pieces
    (Viterbi), N balls x L neighbours per piece.

    walk_anchor decides piece by piece; past a side branch's take-off a sample in the main
    vessel also lies in the branch's first balls, the walk can follow the branch, and every
    piece after it takes its wall from the wrong vessel (synthetic test/3, benchmarks.md
    session 16). Here one ambiguous sample cannot do that: a chain into the branch costs the
    distal samples that lie outside it. Treats the neighbourhoods as symmetric (b is a
    neighbour of a iff a is one of b), true of geodesic_neighbours up to its count cut.
    """
    sd = xp.linalg.norm(mid[:, None, :] - centers[None], axis=-1) - radii[None]  # (P, N)
    cost = xp.maximum(sd, 0.0) + 0.01 * sd
    n = centers.shape[0]
    big = xp.asarray(1.0e9, cost.dtype)
    # the walk's virtual start: the ostium (node 0), so b_0 is among its neighbours
    start = xp.where(xp.arange(n) == 0, xp.asarray(0.0, cost.dtype), big)

    def forward(v, c):
        # best predecessor of each ball among its neighbours (symmetric neighbourhoods)
        best = xp.argmin(v[neighbours], axis=1)
        pred = xp.take_along_axis(neighbours, best[:, None], axis=1)[:, 0]
        return xp.minimum(v[pred] + c, big), pred

    if xp is np:
        v, preds = start, []
        for c in cost:
            v, pred = forward(v, c)
            preds.append(pred)
        out = [int(np.argmin(v))]
        for pred in preds[:0:-1]:
            out.append(int(pred[out[-1]]))
        return np.asarray(out[::-1])
    import jax

    v, preds = jax.lax.scan(forward, start, cost)
    last = xp.argmin(v).astype(neighbours.dtype)

    def back(b, pred):
        return pred[b], b

    first, chain = jax.lax.scan(back, last, preds[1:], reverse=True)
    return xp.concatenate([first[None], chain])


def anchor_walk(name: str):
    """The anchor function of SimConfig.geodesic_walk: "greedy" walk_anchor, "path"
    path_anchors."""
    return path_anchors if name == "path" else walk_anchor


def distinct_radii(cand, radii, xp=np):
    """radii[cand] with geodesic_neighbours' padding (copies of a row's first entry, the anchor)
    made -1e6, so that no copy is ever the nearest or weighs in a blended normal."""
    first = cand[..., :1]
    copy = (cand == first) & (xp.arange(cand.shape[-1]) > 0)
    return xp.where(copy, -1.0e6, radii[cand])


def piece_candidates(mid, centers, radii, valid, neighbours, k: int, geodesic: bool, walk: str):
    """(P, K) int32 candidate balls of each piece in JAX (MjxSim): its anchor's neighbours
    (`anchor_walk(walk)`, walk = SimConfig.geodesic_walk) or, without the walk, the k balls
    nearest its middle sample in space."""
    import jax
    import jax.numpy as jnp

    if geodesic:
        return neighbours[anchor_walk(walk)(mid, centers, radii, neighbours, jnp)]
    dist = jnp.linalg.norm(mid[:, None, :] - centers[None], axis=-1) - radii[None]
    dist = jnp.where(valid[None], dist, jnp.inf)
    return jax.lax.top_k(-dist, k)[1].astype(jnp.int32)


def candidate_count(config, neighbours, n_nearest: int, max_nodes: int) -> int:
    """Candidate balls per piece: the geodesic neighbourhood's size, or the `n_nearest`."""
    if config.geodesic_reach_mm > 0.0:
        return int(neighbours.shape[-1])
    return min(n_nearest, max_nodes)
