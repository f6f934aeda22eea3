"""Geodesic ball neighbourhoods and the anchor walk that keeps wall pieces in their vessel."""

import math

import numpy as np

from coronarybench.sim.neighbours import geodesic_neighbours, path_anchors, walk_anchor
from coronarybench.sim.walls import candidate_balls, place_local_pieces
from coronarybench.vessels import shapes


def _narrow_y():
    """Trunk to x = 30 mm, then branches at +9.6 and -16 deg (radius 1 mm): their lumens part
    4.5 mm past the junction and run on side by side, a thin septum between them."""
    return shapes.y_bifurcation(angle_deg=16.0, radii=(1.8, 1.0, 1.0), branch_mm=30.0)


def _geodesic(tree, i: int, j: int) -> float:
    def up(k):
        out = [k]
        while tree.parent[out[-1]] >= 0:
            out.append(int(tree.parent[out[-1]]))
        return out

    a = set(up(i))
    lca = next(k for k in up(j) if k in a)
    arc = tree.arclength
    return float(arc[i] + arc[j] - 2.0 * arc[lca])


def test_neighbours_are_within_reach_along_the_tree_nearest_first():
    tree = _narrow_y()
    nb = geodesic_neighbours(tree.parent, tree.points, 6.0, 64)
    for i in (0, 40, 60, 70, 130):
        row = nb[i]
        assert row[0] == i
        real = list(dict.fromkeys(row.tolist()))  # padding repeats the node itself
        d = [_geodesic(tree, i, j) for j in real]
        assert max(d) <= 6.0 + 1e-9
        assert np.all(np.diff(d) > -1e-9)
        # every node within reach is listed (the row is long enough here)
        within = [j for j in range(tree.n_nodes) if _geodesic(tree, i, j) <= 6.0 - 1e-9]
        assert set(within) <= set(real)


def test_anchor_stays_in_its_branch_across_a_septum():
    """A wire down the trunk into the +y branch; its last piece's middle sample lies in the
    septum 6 mm past the junction, nearer the other branch's balls. Nearest balls in space
    put its wall plane on the other branch (which pushes the wire through the septum); the
    anchor walk keeps it on its own branch's wall."""
    tree = _narrow_y()
    junction = tree.points[60]
    a = np.array([math.cos(math.radians(9.6)), math.sin(math.radians(9.6)), 0.0])
    b = np.array([math.cos(math.radians(16.0)), -math.sin(math.radians(16.0)), 0.0])
    mids = [np.array([x, 0.0, 0.0]) for x in (10.0, 16.0, 22.0, 28.0)]
    mids += [junction + 2.0 * a, junction + 4.0 * a]
    on_a, on_b = junction + 6.0 * a, junction + 6.0 * b
    mids.append(on_a + 0.6 * (on_b - on_a))  # in the septum, nearer branch -y
    mid = np.asarray(mids)
    nb = geodesic_neighbours(tree.parent, tree.points, 8.0, 64)
    anchors = walk_anchor(mid, tree.points, tree.radii, nb)
    assert tree.points[anchors[-1], 1] > 0.5  # on the +y branch
    nearest = candidate_balls(mid[-1:], tree.points, tree.radii, 1)[0, 0]
    assert tree.points[nearest, 1] < -0.5  # in space, the -y branch is nearer

    d = (on_b - on_a) / np.linalg.norm(on_b - on_a)
    direction = np.cross(d, [0.0, 0.0, 1.0])  # the piece runs across the gap's direction
    samples = mid[-1] + np.linspace(-0.5, 0.5, 5)[:, None] * direction
    for cand, branch_sign in (
        (candidate_balls(mid[-1:], tree.points, tree.radii, 32), -1.0),
        (nb[anchors[-1:]], 1.0),
    ):
        _, _, worst, src = place_local_pieces(
            samples[None], np.linspace(0.0, 1.0, 5)[None], direction[None],
            tree.points[cand], tree.radii[cand], tree.tangent[cand], None, 0.178,
            at_clearance=True,
        )  # fmt: skip
        assert worst[0] > 0.0  # outside the lumen either way
        ball = cand[0, src[0]]
        assert np.sign(tree.points[ball, 1]) == branch_sign


def _take_off():
    """0: trunk; 1, 4: a side branch (off +y); 2, 3: the main vessel on along x. The second
    sample lies in the side branch's first ball (first in the trunk's neighbour row), deeper
    than in the main vessel's; the third only in the main vessel's next ball."""
    centers = np.array([[0, 0, 0], [1.5, 1.0, 0], [2.0, 0, 0], [4.0, 0, 0], [2.2, 3.0, 0.0]])
    radii = np.array([1.5, 1.4, 1.5, 1.5, 1.0])
    neighbours = np.array([[0, 1, 2, 0], [1, 0, 4, 1], [2, 0, 3, 2], [3, 2, 3, 3], [4, 1, 4, 4]])
    mid = np.array([[0.0, 0, 0], [1.7, 0.6, 0], [4.2, 0, 0]])
    return centers, radii, neighbours, mid


def test_path_anchors_keep_the_wire_out_of_a_side_branch_take_off():
    """The piece-by-piece walk takes the side branch's ball for the second sample (it is
    first in the row and contains it), and the third piece's candidates then miss the wire;
    the chain chosen over all pieces stays in the main vessel (synthetic test/3)."""
    centers, radii, neighbours, mid = _take_off()
    sd = np.linalg.norm(mid[1] - centers[[1, 2]], axis=1) - radii[[1, 2]]
    assert np.all(sd < 0) and sd[0] < sd[1]  # in both balls, deeper in the side branch's
    assert walk_anchor(mid, centers, radii, neighbours).tolist() == [0, 1, 1]
    assert path_anchors(mid, centers, radii, neighbours).tolist() == [0, 2, 3]


def test_path_anchors_are_the_same_in_jax():
    import jax.numpy as jnp

    centers, radii, neighbours, mid = _take_off()
    tree = _narrow_y()
    nb = geodesic_neighbours(tree.parent, tree.points, 8.0, 64)
    line = np.array([[x, 0.2 * np.sin(x), 0.0] for x in np.arange(0.0, 30.0, 2.0)])  # trunk
    for args in ((mid, centers, radii, neighbours), (line, tree.points, tree.radii, nb)):
        ref = path_anchors(*args)
        j = [jnp.asarray(a) for a in args[:3]] + [jnp.asarray(args[3], jnp.int32)]
        np.testing.assert_array_equal(np.asarray(path_anchors(*j, xp=jnp)), ref)
    sd = np.linalg.norm(line - tree.points[ref], axis=1) - tree.radii[ref]
    assert np.all(sd < 0)  # the second case: a chain of balls that contain the samples
