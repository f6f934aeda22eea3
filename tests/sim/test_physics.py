"""CPU physics quality: the wire advances as commanded and stays inside the moving lumen."""

import numpy as np
import pytest

from coronarybench.errors import InputError
from coronarybench.sim import CpuSim, MotionSpec, SimConfig, build_scene, load_guidewire
from coronarybench.sim.walls import relative_wall_velocity
from coronarybench.vessels import shapes


def test_full_insertion_advances_the_tip():
    """4 s at full speed (100 mm commanded) in a straight 200 mm vessel: tip moves >= 90 %."""
    sim = CpuSim(
        build_scene(shapes.straight_tube(), load_guidewire("workhorse"), MotionSpec.static())
    )
    tip0 = sim.tip().copy()
    for _ in range(30):  # 30 control steps = 4.0 s
        sim.step([1.0, 0.0])
    commanded = 25.0 * 30 / 7.5
    assert sim.is_finite()
    assert sim.insertion == pytest.approx(commanded, rel=0.02)
    assert (sim.tip() - tip0)[0] >= 0.9 * commanded


def test_rotation_turns_the_j_tip():
    sim = CpuSim(
        build_scene(shapes.straight_tube(), load_guidewire("workhorse"), MotionSpec.static())
    )
    for _ in range(4):
        sim.step([0.5, 0.0])
    before = sim.tip()[1:].copy()
    for _ in range(4):  # half a turn at π/2 rad/s... 4 steps · 0.133 s · π/2 ≈ 0.84 rad
        sim.step([0.0, 0.5])
    after = sim.tip()[1:]
    angle = np.arccos(np.dot(before, after) / np.linalg.norm(before) / np.linalg.norm(after))
    assert angle == pytest.approx(4 / 7.5 * np.pi / 2, abs=0.2)


def test_contact_skin_keeps_a_pressed_wire_inside_the_lumen():
    """Full-speed insertion through a 15 mm bend presses the shaft on the outer wall. Without
    a skin it settles on the wall (measured -0.003 .. +0.02 mm); with contact_margin_mm the
    planes act that far inside the lumen, and the wire stays about that far in (-0.15 mm)."""
    settled = {}
    for skin in (0.0, 0.15):
        config = SimConfig(contact_margin_mm=skin)
        tree, wire = shapes.curved_tube(), load_guidewire("workhorse")
        sim = CpuSim(build_scene(tree, wire, MotionSpec.static(), config))
        pen = []
        for _ in range(20):
            sim.step([1.0, 0.0])
            pen.append(sim.penetration())
        assert sim.is_finite()
        settled[skin] = max(pen[8:])
    assert settled[0.0] > -0.05  # on the wall
    assert settled[0.15] < settled[0.0] - 0.1


@pytest.mark.slow
def test_random_actions_stay_inside_moving_lumen():
    """Random insert/retract/rotate with cardiac + respiratory motion: no NaN, <= 0.2 mm out."""
    wire = load_guidewire("workhorse")
    # 15 mm bend and Y bifurcation: the stiff shaft follows the tip through both.
    cases = (
        (shapes.straight_tube(), 0, 50),
        (shapes.curved_tube(), 1, 70),
        (shapes.y_bifurcation(), 1, 70),
    )
    for tree, seed, steps in cases:
        sim = CpuSim(build_scene(tree, wire, MotionSpec()))
        rng = np.random.default_rng(seed)
        worst = -np.inf
        a = np.zeros(2)
        for k in range(steps):
            if k % 4 == 0:
                a = rng.uniform(-1.0, 1.0, 2)
                a[0] = 0.3 + 0.7 * abs(a[0]) if rng.uniform() < 0.75 else -abs(a[0])
            sim.step(a)
            assert sim.is_finite(), f"{tree.name}: unstable at step {k}"
            worst = max(worst, sim.penetration())
        assert worst <= 0.2, f"{tree.name}: wire {worst:.3f} mm outside the lumen"
        _check_piece_sources(sim)


def _check_piece_sources(sim: CpuSim) -> None:
    """CpuSim.piece_ball names the ball each placed piece's wall point lies on (measured
    within 0.015 mm on the Y bifurcation; a wrong ball is millimetres off), give or take the
    plane's shift for its wall's velocity (SimConfig.wall_velocity: lead x speed)."""
    ball = sim.piece_ball
    pos = sim.data.mocap_pos[sim._wall_mocap]
    start, _ = sim.segment_frames()
    placed = np.linalg.norm(pos - start[sim.scene.pool.segment], axis=1) < 20.0  # not parked
    on_ball = placed & (ball >= 0)
    assert on_ball.any() and np.all(ball < sim.case.tree.n_nodes)
    centers, radii = sim.case.centers_at(sim.time)[ball[on_ball]], sim.case.radii[ball[on_ball]]
    off = np.abs(np.linalg.norm(pos[on_ball] - centers, axis=1) - radii)
    v = relative_wall_velocity(sim.case.basis, sim.time, sim.model.opt.timestep, ball[on_ball])
    shift = sim.config.wall_velocity_lead * np.linalg.norm(v, axis=1)
    assert shift.max() > 0.0  # the walls move, and the planes with them
    off = off - shift
    assert off.max() < 0.05, f"{sim.case.tree.name}: a wall point {off.max():.3f} mm off its ball"


@pytest.fixture(scope="module")
def synthetic_random_run() -> dict:
    """60 random control steps on synthetic test/1 (0.6 mm-radius distal bends), motion on."""
    from coronarybench.datasets import load_tree

    sim = CpuSim(build_scene(load_tree("synthetic:test/1"), load_guidewire("workhorse")))
    rng = np.random.default_rng(0)
    pen, finite = [], []
    a = np.zeros(2)
    for k in range(60):
        if k % 4 == 0:
            a = rng.uniform(-1.0, 1.0, 2)
            a[0] = 0.3 + 0.7 * abs(a[0]) if rng.uniform() < 0.75 else -abs(a[0])
        sim.step(a)
        finite.append(sim.is_finite())
        pen.append(sim.penetration())
    return {"finite": finite, "penetration": np.asarray(pen), "insertion": sim.insertion}


@pytest.mark.slow
def test_random_actions_stay_finite_in_synthetic_tree(synthetic_random_run):
    """NaN at control step 35 before the per-piece wire capsules and 0.5 mm wall sampling."""
    run = synthetic_random_run
    assert all(run["finite"]), f"unstable at step {run['finite'].index(False)}"
    assert run["insertion"] > 35.0  # the wire reached the narrow distal part


@pytest.mark.slow
def test_random_actions_stay_inside_synthetic_tree(synthetic_random_run):
    """0.089 mm worst with the wall planes at the clearance and the pinch guard (0.205 mm
    through the wall point, 0.3-1.5 mm with pyramidal cones)."""
    worst = float(synthetic_random_run["penetration"].max())
    assert worst <= 0.2, f"wire {worst:.3f} mm outside the lumen"


def test_lateral_drag_opposes_motion_across_the_wire_only():
    """SimConfig.lateral_drag_s: F = -(m / tau) v_lat at each segment's centre of mass, with
    v_lat from mj_objectVelocity (an independent path to the cvel it uses); none for sliding
    along the wire."""
    import mujoco

    cfg = SimConfig(lateral_drag_s=0.05)
    sim = CpuSim(build_scene(shapes.straight_tube(), load_guidewire("workhorse"), None, cfg))
    m, d = sim.model, sim.data
    seg = sim._seg_body  # noqa: SLF001
    axis = d.xmat[seg].reshape(-1, 3, 3)[:, :, 2]
    straight = np.abs(axis @ axis[0]) > 1.0 - 1e-9  # the shaft (not the J-tip's bend)
    assert straight.sum() > 5
    d.qvel[:] = 0.0
    d.qvel[0] = 20.0  # insertion, mm/s: along the shaft
    mujoco.mj_forward(m, d)
    sim._apply_lateral_drag()  # noqa: SLF001
    assert np.abs(d.xfrc_applied[seg[straight], :3]).max() < 1e-9 * m.body_mass[seg].max()
    d.qvel[:] = 0.0
    d.qvel[m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "bend3")]] = 0.5
    mujoco.mj_forward(m, d)
    sim._apply_lateral_drag()  # noqa: SLF001
    vel = np.zeros(6)
    expect = []
    for b in seg:
        # mjOBJ_BODY: the velocity at the body's centre of mass (xipos), world orientation
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, int(b), vel, 0)
        v = vel[3:]
        a = d.xmat[b].reshape(3, 3)[:, 2]
        expect.append(-m.body_mass[b] / 0.05 * (v - a * (a @ v)))
    expect = np.asarray(expect)
    assert np.abs(expect).max() > 0.0  # segments beyond bend3 swing across the wire
    np.testing.assert_allclose(d.xfrc_applied[seg, :3], expect, atol=1e-9 * np.abs(expect).max())
    with pytest.raises(InputError, match="lateral_drag_s"):
        SimConfig(lateral_drag_s=1e-4)
