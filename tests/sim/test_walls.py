"""Wall maths: nearest wall of balls ∪ catheter, local piece placement, full decomposition."""

import math

import mujoco
import numpy as np
import pytest

from coronarybench.errors import InputError
from coronarybench.sim.config import SimConfig
from coronarybench.sim.full_walls import full_decomposition
from coronarybench.sim.walls import (
    Catheter,
    local_pool,
    lumen_signed_distance,
    lumen_wall,
    lumen_wall_source,
    moving_wall_shift,
    place_local_pieces,
    quat_z_to,
)
from coronarybench.vessels import shapes


def test_lumen_wall_matches_vessel_tree():
    tree = shapes.y_bifurcation()
    q = np.random.default_rng(0).uniform(tree.bbox[0] - 1, tree.bbox[1] + 1, size=(200, 3))
    w, n, sd = lumen_wall(q, tree.points, tree.radii, tree.tangent, None)
    w_ref, n_ref, sd_ref = tree.nearest_wall(q)
    np.testing.assert_allclose(sd, sd_ref, atol=1e-12)
    np.testing.assert_allclose(w, w_ref, atol=1e-12)
    np.testing.assert_allclose(n, n_ref, atol=1e-12)


CREASE = np.array([[-0.8, 0.0, 0.0], [0.8, 0.0, 0.0]])  # two unit balls: a crease at x = 0


def _crease_walls(q: np.ndarray, blend_mm: float):
    return lumen_wall_source(q, CREASE, np.ones(2), np.zeros((2, 3)), None, blend_mm=blend_mm)


def test_blended_normal_rounds_a_crease_off():
    """The nearest ball's normal jumps by 90 deg across the crease; the blended one turns
    smoothly through the bisector there and is the nearest ball's away from it."""
    x = np.linspace(-0.1, 0.1, 201)  # 0.001 mm steps, 0.06-0.13 mm outside the crease
    q = np.stack([x, np.full_like(x, 0.8), np.zeros_like(x)], axis=1)
    turn = []
    for blend in (0.0, 0.1):
        _, n, sd, _ = _crease_walls(q, blend)
        assert np.all(sd > 0.05)
        turn.append(np.degrees(np.arccos(np.clip(np.sum(n[1:] * n[:-1], 1), -1, 1))).max())
        mid = n[100]
    assert turn[0] > 80.0
    assert turn[1] < 2.0
    np.testing.assert_allclose(mid, [0.0, 1.0, 0.0], atol=1e-9)  # on the bisector
    far = np.array([[2.5, 0.5, 0.0]])  # 1.7 mm beyond ball 1, 3.3 mm from ball 0
    w, n, sd, _ = _crease_walls(far, 0.1)
    w0, n0, sd0, _ = _crease_walls(far, 0.0)
    np.testing.assert_allclose(n, n0, atol=1e-6)
    np.testing.assert_allclose(w, w0, atol=1e-6)
    assert sd == sd0


def test_pieces_turn_smoothly_across_a_crease():
    """A piece whose segment slides across the crease (samples 0.06-0.13 mm outside) turns its
    plane through the bisector with the blend, and flips from one ball's wall to the other's
    without it (the substep-to-substep flip of synthetic test/6)."""
    x = np.linspace(-0.1, 0.1, 101)
    z = np.linspace(-0.5, 0.5, 5)  # the segment runs along z, across the line of centres
    samples = np.stack(
        [np.stack([np.full_like(z, xi), np.full_like(z, 0.8), z], axis=1) for xi in x]
    )
    frac = np.broadcast_to(np.linspace(0.0, 1.0, 5), (len(x), 5))
    direction = np.broadcast_to([0.0, 0.0, 1.0], (len(x), 3))
    turn = []
    for blend in (0.0, 0.1):
        _, quat, _, _ = place_local_pieces(
            samples,
            frac,
            direction,
            CREASE,
            np.ones(2),
            np.zeros((2, 3)),
            None,
            0.178,
            at_clearance=True,
            blend_mm=blend,
        )
        inward = []
        for q in quat:
            m = np.zeros(9)
            mujoco.mju_quat2Mat(m, q)
            inward.append(m.reshape(3, 3)[:, 2])
        inward = np.asarray(inward)
        turn.append(np.degrees(np.arccos(np.clip(np.sum(inward[1:] * inward[:-1], 1), -1, 1))))
    assert turn[0].max() > 80.0
    assert turn[1].max() < 5.0


def test_distinct_radii_ignores_the_padding_copies():
    """A padded candidate row (copies of its anchor) blends as its distinct balls do."""
    from coronarybench.sim.neighbours import distinct_radii

    rng = np.random.default_rng(3)
    centers = rng.normal(size=(6, 3))
    radii = rng.uniform(0.5, 1.0, 6)
    q = rng.normal(size=(4, 3)) * 2.0
    padded = np.array([[2, 0, 1, 2, 2, 2]] * 4)  # anchor 2, then its neighbours, then padding
    args = (centers[padded], distinct_radii(padded, radii), np.zeros((4, 6, 3)), None)
    ref = (centers[padded[:, :3]], radii[padded[:, :3]], np.zeros((4, 3, 3)), None)
    for a, b in zip(
        lumen_wall_source(q, *args, blend_mm=0.3),
        lumen_wall_source(q, *ref, blend_mm=0.3),
        strict=True,
    ):
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_catheter_joins_the_lumen():
    tree = shapes.straight_tube(length_mm=20.0)  # along +x from the origin, radius 1.5
    cath = Catheter((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.9, 50.0)
    q = np.array([[-10.0, 0.5, 0.0], [-10.0, 1.2, 0.0], [-60.0, 0.0, 0.0], [5.0, 1.0, 0.0]])
    sd = lumen_signed_distance(q, tree.points, tree.radii, cath)
    np.testing.assert_allclose(sd[:2], [0.5 - 0.9, 1.2 - 0.9], atol=1e-12)
    assert sd[2] > 40.0  # behind the catheter's far end: outside
    assert sd[3] == pytest.approx(-0.5)
    w, n, _ = lumen_wall(q[:2], tree.points, tree.radii, tree.tangent, cath)
    np.testing.assert_allclose(w, [[-10.0, 0.9, 0.0], [-10.0, 0.9, 0.0]], atol=1e-12)
    np.testing.assert_allclose(n, [[0.0, 1.0, 0.0]] * 2, atol=1e-12)


def test_quat_z_to_rotates_z_onto_v():
    v = np.random.default_rng(1).normal(size=(20, 3))
    v = np.vstack([v / np.linalg.norm(v, axis=1, keepdims=True), [[0, 0, -1.0], [0, 0, 1.0]]])
    q = quat_z_to(v)
    for qi, vi in zip(q, v, strict=True):
        m = np.zeros(9)
        mujoco.mju_quat2Mat(m, qi)
        np.testing.assert_allclose(m.reshape(3, 3)[:, 2], vi, atol=1e-12)


def test_local_pieces_tangent_parallel_and_parked():
    tree = shapes.straight_tube(length_mm=40.0)  # radius 1.5 around the x axis
    r_wire = 0.178
    # Piece 0: segment near the +y wall; piece 1: exactly on the axis (degenerate) -> parked.
    samples = np.array(
        [
            [[10.0, 1.2, 0.0], [11.0, 1.2, 0.0], [12.0, 1.25, 0.0]],
            [[20.0, 0.0, 0.0], [21.0, 0.0, 0.0], [22.0, 0.0, 0.0]],
        ]
    )
    fractions = np.array([[0.0, 0.5, 1.0]] * 2)
    directions = np.array([[1.0, 0.0, 0.0]] * 2)
    pos, quat, worst, _ = place_local_pieces(
        samples, fractions, directions, tree.points, tree.radii, tree.tangent, None, r_wire
    )
    assert worst[0] == pytest.approx(1.25 - 1.5, abs=0.01)
    assert pos[0, 1] == pytest.approx(1.5, abs=0.01)  # plane on the wall
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, quat[0])
    np.testing.assert_allclose(m.reshape(3, 3)[:, 2], [0.0, -1.0, 0.0], atol=1e-9)  # faces in
    assert np.linalg.norm(pos[1] - samples[1, 1]) > 20.0  # parked far away
    assert np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))


@pytest.mark.parametrize("at_clearance", [False, True])
def test_projected_plane_at_the_true_clearance(at_clearance):
    """A segment at 60° to the tube axis, its middle sample 0.5 mm from the +y wall: the
    segment-parallel plane through the wall point is 0.5 · sin 30° = 0.25 mm from it; with
    `at_clearance` it is the full 0.5 mm (the pinch of benchmarks/containment_probe.py)."""
    tree = shapes.straight_tube(length_mm=40.0)  # radius 1.5 around the x axis
    samples = np.array([[[10.0, 0.8, 0.0], [11.0, 1.0, 0.0], [12.0, 0.8, 0.0]]])
    direction = np.array([[np.cos(np.pi / 3), np.sin(np.pi / 3), 0.0]])
    pos, quat, worst, _ = place_local_pieces(
        samples,
        np.array([[0.0, 0.5, 1.0]]),
        direction,
        tree.points,
        tree.radii,
        tree.tangent,
        None,
        0.178,
        at_clearance=at_clearance,
    )
    assert worst[0] == pytest.approx(-0.5, abs=1e-9)
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, quat[0])
    inward = m.reshape(3, 3)[:, 2]
    assert inward @ direction[0] == pytest.approx(0.0, abs=1e-9)  # parallel to the segment
    height = (samples[0, 1] - pos[0]) @ inward
    assert height == pytest.approx(0.5 if at_clearance else 0.25, abs=1e-9)


def _inward(quat) -> np.ndarray:
    """(P, 3) the pieces' plane normals facing the lumen (their local z)."""
    out = []
    for q in quat:
        m = np.zeros(9)
        mujoco.mju_quat2Mat(m, q)
        out.append(m.reshape(3, 3)[:, 2])
    return np.asarray(out)


def _plane_heights(samples, pos, quat):
    """(P, S) height of every sample above its piece's plane."""
    return np.einsum("psk,pk->ps", samples - pos[:, None], _inward(quat))


@pytest.mark.parametrize("offset", [0.05, 0.0])
def test_plane_at_clearance_leaves_an_ostium_open(offset):
    """A 4 mm segment entering a 0.8 mm side branch at 60° from a 1.8 mm trunk, 0.45 mm inside
    the lumen everywhere. Near the ostium its samples' nearest wall is the trunk's, ahead of
    them (the normal along the segment). Through the wall point, the projected plane claimed
    0.15 mm of penetration (a plane across the segment, 0.9 mm, with the segment on the branch
    axis); at the clearance none (synthetic test/8: 300 N on such a pair)."""
    tree = shapes.y_bifurcation(radii=(1.8, 1.8, 0.8), angle_deg=60.0)
    a = math.radians(60.0)
    d = np.array([math.cos(a), -math.sin(a), 0.0])  # the 0.8 mm branch's axis
    across = np.array([math.sin(a), math.cos(a), 0.0])
    start = np.array([30.0, 0.0, 0.0]) - 0.5 * d + offset * across
    fr = np.linspace(0.0, 0.5, 7)
    fractions = np.stack([fr, 0.5 + fr])  # two pieces of one segment
    samples = start + (4.0 * fractions)[..., None] * d
    r_wire = 0.178
    true = lumen_signed_distance(samples.reshape(-1, 3), tree.points, tree.radii, None) + r_wire
    assert true.max() < -0.4
    claimed = {}
    for at_clearance in (False, True):
        pos, quat, _, _ = place_local_pieces(
            samples, fractions, np.stack([d, d]), tree.points, tree.radii, tree.tangent,
            None, r_wire, at_clearance=at_clearance,
        )  # fmt: skip
        claimed[at_clearance] = float((r_wire - _plane_heights(samples, pos, quat)).max())
    assert claimed[False] > 0.1
    assert claimed[True] == pytest.approx(true.max(), abs=1e-9)


def _septum_pieces(pinch_guard: bool, gap: float):
    """Two pieces of a segment along +y crossing from one ball (radius 1) to another, whose
    centres lie either side of the segment's line (x = -/+0.3) with `gap` between them."""
    centers = np.array([[-0.3, -1.0 - gap / 2, 0.0], [0.3, 1.0 + gap / 2, 0.0]])
    y = np.stack([np.linspace(-1.0, -0.02, 5), np.linspace(0.02, 1.0, 5)])
    samples = np.stack([np.zeros_like(y), y, np.zeros_like(y)], axis=-1)
    pos, quat, worst, _ = place_local_pieces(
        samples, np.stack([np.linspace(0, 0.49, 5), np.linspace(0.51, 1, 5)]),
        np.array([[0.0, 1.0, 0.0]] * 2), centers, np.ones(2), np.array([[0.0, 0.0, 1.0]] * 2),
        None, 0.178, at_clearance=True, pinch_guard=pinch_guard,
    )  # fmt: skip
    return _plane_heights(samples, pos, quat), worst


def test_pinch_guard_parks_the_shallower_of_two_opposed_planes():
    """Where the segment crosses outside between the balls, the two balls' normals are opposed
    across it: each piece's plane claims the sample 0.25 mm deep from opposite sides (no pose
    satisfies both: the 200-300 N squeeze of synthetic test/6). The guard parks one."""
    heights, worst = _septum_pieces(False, gap=0.1)
    assert np.all(heights < 0.178)  # both planes cut the wire
    guarded, _ = _septum_pieces(True, gap=0.1)
    kept = np.flatnonzero(guarded.min(axis=1) < 10.0)
    assert len(kept) == 1
    np.testing.assert_allclose(guarded[kept[0]], heights[kept[0]], atol=1e-12)
    assert worst[kept[0]] >= worst[1 - kept[0]]


def test_pinch_guard_keeps_a_wire_across_a_narrow_tube():
    """A segment crossing a 0.5 mm tube diagonally touches both walls: opposed planes, but 1 mm
    apart, room for the wire. Nothing is parked."""
    tree = shapes.straight_tube(length_mm=20.0, radius_mm=0.5)
    d = np.array([math.cos(0.15), math.sin(0.15), 0.0])
    start = np.array([5.0, -0.3, 0.0])
    fractions = np.stack([np.linspace(0.0, 0.5, 5), np.linspace(0.5, 1.0, 5)])
    samples = start + (4.0 * fractions)[..., None] * d
    out = []
    for guard in (False, True):
        pos, quat, _, _ = place_local_pieces(
            samples, fractions, np.stack([d, d]), tree.points, tree.radii, tree.tangent,
            None, 0.178, at_clearance=True, pinch_guard=guard,
        )  # fmt: skip
        out.append(_plane_heights(samples, pos, quat))
        inward = _inward(quat)
        assert inward[0] @ inward[1] < -0.9  # the planes face each other
    assert out[0].min(axis=1).max() < 0.3  # both pieces near a wall
    np.testing.assert_allclose(out[1], out[0], atol=1e-12)


def test_local_pool_two_pieces_per_segment_at_least():
    pool = local_pool(np.array([12.0, 4.0, 1.0]), piece_mm=4.0)
    assert list(np.bincount(pool.segment)) == [3, 2, 2]
    fr = pool.sample_fractions(3)
    assert fr.min() == 0.0 and fr.max() == 1.0


def test_full_decomposition_does_not_block_the_lumen():
    tree = shapes.y_bifurcation(trunk_mm=10.0, branch_mm=15.0).resample(1.0)
    cath = Catheter(tuple(tree.points[0]), (1.0, 0.0, 0.0), 0.9, 30.0)
    boxes = full_decomposition(tree.points, tree.radii, tree.parent, cath, n_around=8)
    assert len(boxes.group) > 8 * (tree.n_nodes - 1) * 0.8
    # Inner-face centres lie on or outside the union of balls (nothing intrudes deeply).
    normal = np.array([_z(q) for q in boxes.quat])
    face = boxes.center - boxes.half[:, 2:3] * normal
    vessel = boxes.group > 0
    sd = lumen_signed_distance(face[vessel], tree.points, tree.radii, None)
    assert sd.min() > -0.06
    # Both branches stay open: no centerline point (junction included) is inside any box.
    for p in tree.points:
        outside = np.any(np.abs(_box_local(p, boxes)) >= boxes.half - 1e-9, axis=1)
        assert outside.all()


def _z(q):
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, q)
    return m.reshape(3, 3)[:, 2]


def _box_local(p, boxes):
    out = []
    for c, q in zip(boxes.center, boxes.quat, strict=True):
        m = np.zeros(9)
        mujoco.mju_quat2Mat(m, q)
        out.append(m.reshape(3, 3).T @ (p - c))
    return np.asarray(out)


def test_moving_wall_shift_moves_planes_along_their_inward_normal():
    m = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, -0.6, 0.8]])
    pos, quat = np.zeros((3, 3)), quat_z_to(m)
    v = np.array([[0.0, 0.0, 10.0], [-5.0, 3.0, 0.0], [1.0, 0.0, 0.0]])  # in, out, along
    both = moving_wall_shift(pos, quat, v, 0.01)
    np.testing.assert_allclose(both, [[0, 0, 0.1], [-0.05, 0, 0], [0, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(moving_wall_shift(pos, quat, v, 0.01, "approach")[1], 0.0)
    np.testing.assert_allclose(moving_wall_shift(pos, quat, v, 0.01, "recede")[0], 0.0)


def _riding_a_moving_floor(velocity: float, shift: bool) -> float:
    """Mean penetration (mm) over 0.2 s of a ball pressed by gravity onto a mocap floor that
    moves up at `velocity` (mm/s, < 0 down), after 0.3 s to settle; the floor is placed where
    it is at the end of each step, as CpuSim places the walls."""
    config = SimConfig(control_hz=25.0, substeps=20)  # dt 2 ms, contacts' timeconst 4 ms
    dt, tc = config.timestep, config.contact_timeconst_s
    xml = f"""<mujoco><option timestep="{dt}" gravity="0 0 -1000" integrator="implicitfast"/>
      <worldbody><body name="floor" mocap="true"><geom name="p" type="plane" size="5 5 0.1"
      contype="0" conaffinity="0"/></body><body name="ball" pos="0 0 0.5"><joint type="slide"
      axis="0 0 1"/><geom name="b" type="sphere" size="0.5" mass="1" contype="0"
      conaffinity="0"/></body></worldbody><contact><pair geom1="p" geom2="b" condim="1"
      solref="{tc} 1" solimp="0.99 0.999 0.02 0.5 2"/></contact></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    quat, v = quat_z_to(np.array([[0.0, 0.0, 1.0]])), np.array([[0.0, 0.0, velocity]])
    lead = config.wall_velocity_lead
    pen = []
    for i in range(250):
        floor = np.array([[0.0, 0.0, velocity * (data.time + dt)]])
        data.mocap_pos[0] = moving_wall_shift(floor, quat, v, lead)[0] if shift else floor[0]
        mujoco.mj_step(model, data)
        if i >= 150:
            pen.append(floor[0, 2] - data.qpos[0])  # the ball's lowest point is at qpos
    return float(np.mean(pen))


def test_moving_wall_shift_gives_the_contact_the_walls_velocity():
    """MuJoCo damps the ball's velocity, not its velocity relative to a mocap wall. A floor
    pushing the ball up at 20 mm/s sinks into it by (b / k - dt) · speed = 0.12 mm; one moving
    away at 20 mm/s holds it over 0.1 mm above on average (the damping repels a ball that follows:
    the squeeze on a wire wedged between two moving walls). The shifted plane rides as a
    still one does, on average, both ways."""
    still = _riding_a_moving_floor(0.0, shift=True)
    assert abs(still) < 0.005
    assert _riding_a_moving_floor(20.0, shift=False) - still > 0.1
    assert _riding_a_moving_floor(-20.0, shift=False) - still < -0.1
    assert abs(_riding_a_moving_floor(20.0, shift=True) - still) < 0.01
    assert abs(_riding_a_moving_floor(-20.0, shift=True) - still) < 0.04


def test_unknown_wall_velocity_mode_is_refused():
    with pytest.raises(InputError, match="wall_velocity"):
        SimConfig(wall_velocity="sideways")
