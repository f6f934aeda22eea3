"""Scene builder: MJCF compiles, one local model serves every case, full export loads."""

import mujoco
import numpy as np
import pytest

from coronarybench.errors import InputError
from coronarybench.sim import (
    CpuSim,
    MotionSpec,
    SimConfig,
    build_scene,
    load_guidewire,
    make_case,
)
from coronarybench.vessels import shapes


@pytest.fixture(scope="module")
def wire():
    return load_guidewire("workhorse")


def test_local_model_is_case_independent(wire):
    free = build_scene(None, wire)
    m = free.model()
    n_seg = free.chain.n_segments
    assert m.nv == 2 + 3 * (n_seg - 1)  # slide + hinge + ball joints
    assert m.npair == free.pool.n_pieces and m.nmocap == 1 + free.pool.n_pieces
    body_depth = 0
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"seg{n_seg - 1}")
    while b != 0:
        b, body_depth = m.body_parentid[b], body_depth + 1
    assert body_depth == n_seg + 1 <= 40  # MJX compile time grows with depth (DESIGN.md)
    # The same compiled model runs two different cases: only mocap poses change.
    for tree in (shapes.straight_tube(length_mm=60.0), shapes.y_bifurcation()):
        sim = CpuSim(free, case=make_case(tree, MotionSpec(), free.config))
        for _ in range(3):
            sim.step([1.0, 0.5])
        assert sim.is_finite()
        tip_sd = sim.case.signed_distance(sim.tip()[None], sim.time)[0]
        assert tip_sd < 0.0
        # The ostium moved with the catheter: the wire base stays on the inlet axis.
        assert np.linalg.norm(sim.wire_points()[0] - sim.case.catheter_at(sim.time).origin) < 200


def test_joint_stiffness_in_model_is_ei_over_l(wire):
    built = build_scene(shapes.straight_tube(), wire)
    m = built.model()
    k = m.jnt_stiffness[
        [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"bend{i}")
            for i in range(1, built.chain.n_segments)
        ]
    ]
    np.testing.assert_allclose(k, built.chain.joint_k, rtol=1e-8)
    assert m.opt.timestep == pytest.approx(1.0 / (7.5 * built.config.substeps))
    ctrl = m.actuator_ctrlrange
    np.testing.assert_allclose(ctrl[0], [-25.0, 25.0])
    np.testing.assert_allclose(ctrl[1], [-np.pi, np.pi])


def _bend_damping(built) -> np.ndarray:
    m = built.model()
    ids = [
        mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"bend{i}")
        for i in range(1, built.chain.n_segments)
    ]
    return m.dof_damping[m.jnt_dofadr[ids]]


def test_shaft_damping_ratio_leaves_the_tip_joints(wire):
    base = _bend_damping(build_scene(None, wire))
    cfg = SimConfig(shaft_damping_ratio=0.1, damping_tip_mm=20.0)
    built = build_scene(None, wire, config=cfg)
    edges = np.concatenate([[0.0], np.cumsum(built.chain.length)])
    behind_tip = edges[-1] - edges[1:-1]  # joint i (bend{i}) sits at edges[i]
    tip = behind_tip <= 20.0
    assert tip.any() and (~tip).any()
    got = _bend_damping(built)
    np.testing.assert_allclose(got[tip], base[tip], rtol=1e-8)
    np.testing.assert_allclose(got[~tip], 0.1 * base[~tip], rtol=1e-6)
    with pytest.raises(InputError, match="damping ratios"):
        SimConfig(shaft_damping_ratio=-1.0)


def test_full_mode_export_loads(tmp_path, wire):
    tree = shapes.y_bifurcation(trunk_mm=20.0, branch_mm=30.0).resample(1.0)
    built = build_scene(tree, wire, MotionSpec(), SimConfig(wall_mode="full"))
    path = tmp_path / "scene.xml"
    path.write_text(built.xml)
    m = mujoco.MjModel.from_xml_path(str(path))
    assert m.ngeom == built.chain.n_segments + len(built.boxes.group)
    assert np.all(m.geom_priority[m.geom_type == mujoco.mjtGeom.mjGEOM_BOX] == 1)
    sim = CpuSim(built)
    for _ in range(5):
        sim.step([1.0, 0.0])
    assert sim.is_finite() and sim.penetration() < 0.2


def test_full_mode_needs_a_tree(wire):
    with pytest.raises(InputError):
        build_scene(None, wire, config=SimConfig(wall_mode="full"))
    with pytest.raises(InputError):
        SimConfig(wall_mode="nope")


def test_solver_settings_per_backend():
    """MJX solves with mjx_solver (CG by default), or with the CPU solver when it is ""."""
    assert SimConfig().mjx_solver_settings == ("CG", 1e-6)
    assert SimConfig(mjx_solver="").mjx_solver_settings == ("Newton", 1e-8)
    assert SimConfig(mjx_solver="Newton", mjx_tolerance=1e-7).mjx_solver_settings == (
        "Newton",
        1e-7,
    )
    for bad in ({"solver": "PGS"}, {"mjx_solver": "newton"}):
        with pytest.raises(InputError, match="solver must be one of"):
            SimConfig(**bad)


def test_mjx_iteration_caps_reach_the_mjx_model():
    """mjx_iterations / mjx_ls_iterations cap MJX's solver (0: the CPU caps); with
    mjx_solver "" MJX runs the CPU solver with its caps too (the parity configuration)."""
    import mujoco

    from coronarybench.sim.mjx_xla import mjx_model_options

    assert SimConfig().mjx_iteration_caps == (100, 50)
    capped = SimConfig(mjx_iterations=20, mjx_ls_iterations=6)
    assert capped.mjx_iteration_caps == (20, 6)
    assert SimConfig(mjx_solver="", mjx_iterations=20).mjx_iteration_caps == (100, 50)
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    mjx_model_options(model, capped, "dense")
    assert (model.opt.iterations, model.opt.ls_iterations) == (20, 6)
    assert model.opt.solver == mujoco.mjtSolver.mjSOL_CG
