"""MJX physics: case arrays, wall placement, and parity with CPU MuJoCo in float64.

The MJX runs go to a subprocess (this file run as a script): float64 needs JAX_ENABLE_X64 at
start-up, and MJX's chain kinematics needs XLA's CPU fusion emitters off (mjx_sim.cpu_backend_env)
before the JAX backend starts; neither may leak into the other tests of the pytest process.
"""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from coronarybench.cli.bench import random_actions
from coronarybench.sim import CpuSim, MotionSpec, SimConfig, build_scene, load_guidewire, make_case
from coronarybench.sim.contact_load import MODEL_FORCE_PER_N, control_step_load
from coronarybench.sim.scene import wire_geom_segments
from coronarybench.vessels import shapes

PARITY_STEPS = 50
EXACT_STEPS = 23
# Tolerances (mm) of the parity test; see test_parity_with_cpu_mujoco_float64.
EXACT_TOL_MM = 1e-3
PARITY_TOL_MM = 1.0
LOAD_RTOL = 2e-3  # per-segment control-step loads over the exact phase (see the parity test)
PLACEMENT_TOL_MM = 1e-6  # one wire pose placed by both backends (see the parity test)


# ----------------------------------------------------------------------------- in-process
def test_cpu_only_lateral_drag_is_refused():
    from coronarybench.errors import InputError
    from coronarybench.sim import SimConfig, build_scene, load_guidewire
    from coronarybench.sim.mjx_sim import MjxSim

    scene = build_scene(None, load_guidewire("workhorse"), config=SimConfig(lateral_drag_s=0.05))
    with pytest.raises(InputError, match="lateral_drag_s is CPU MuJoCo only"):
        MjxSim(scene)


def test_case_bank_matches_case_arrays():
    """Padded bank == Case: motion (MotionBasis), catheter and signed distance (float32)."""
    import jax.numpy as jnp

    from coronarybench.sim import mjx_sim

    cfg = SimConfig()
    cases = [
        make_case(shapes.curved_tube(), MotionSpec(), cfg),
        make_case(shapes.y_bifurcation(), MotionSpec().scaled(0.5), cfg),
    ]
    bank = mjx_sim.case_bank(cases)
    n = max(c.tree.n_nodes for c in cases)
    assert bank.centers.shape == (2, n, 3) and bank.n_cases == 2
    rng = np.random.default_rng(0)
    for i, c in enumerate(cases):
        a = bank.case(i)
        k = c.tree.n_nodes
        assert int(a.n_nodes) == k and bool(a.node_valid[k - 1]) and not bool(a.seg_valid[0])
        if k < n:
            assert not bool(a.node_valid[k])
        for t in (0.0, 0.37, 2.9):
            idx = rng.integers(0, k, 50)
            got = np.asarray(mjx_sim.centers_at(a, jnp.float32(t), jnp.asarray(idx)))
            np.testing.assert_allclose(got, c.centers_at(t, idx), atol=2e-4)
            cath = mjx_sim.catheter_at(a, jnp.float32(t))
            np.testing.assert_allclose(np.asarray(cath.origin), c.catheter_at(t).origin, atol=1e-4)
            pts = c.centers[idx] + rng.normal(0.0, 1.5, (50, 3))
            sd = mjx_sim.signed_distance(a, jnp.asarray(pts, jnp.float32), jnp.float32(t))
            np.testing.assert_allclose(np.asarray(sd), c.signed_distance(pts, t), atol=2e-4)


@pytest.mark.parametrize(
    ("geodesic", "wall_velocity"),
    [("greedy", "approach"), ("path", "approach"), ("", "approach"), ("path", "both")],
)
def test_place_walls_matches_cpu_sim(geodesic, wall_velocity):
    """The JAX wire kinematics and placement of the default 39-segment model give CpuSim's,
    with the geodesic candidates (the greedy walk, and the default walk chosen over all
    pieces) and with the nearest balls in space, and with the planes shifted for their
    walls' velocity."""
    import jax.numpy as jnp

    from coronarybench.sim.mjx_sim import MjxSim, case_bank
    from coronarybench.sim.neighbours import candidate_count

    if geodesic:
        config = SimConfig(geodesic_walk=geodesic, wall_velocity=wall_velocity)
    else:
        config = SimConfig(geodesic_reach_mm=0.0, wall_velocity=wall_velocity)
    scene = build_scene(None, load_guidewire("workhorse"), None, config)
    case = make_case(shapes.curved_tube(), MotionSpec(), scene.config)
    cpu = CpuSim(scene, case=case)
    for _ in range(12):  # 40 mm in, through the 15 mm-radius bend
        cpu.step([0.8, 0.3])
    sim = MjxSim(scene)
    arrays = case_bank([case]).case(0)
    t = cpu.time + scene.config.timestep
    cpu._place_walls(t)  # CpuSim's own placement at t (kinematics done there)
    c = sim._s.cath_mocap
    f32 = jnp.float32
    frames = sim.chain_frames(
        jnp.asarray(cpu.data.qpos, f32),
        jnp.asarray(cpu.data.mocap_pos[c], f32),
        jnp.asarray(cpu.data.mocap_quat[c], f32),
    )
    for got, want in zip(frames, cpu.segment_frames(), strict=True):
        np.testing.assert_allclose(np.asarray(got), want, atol=2e-4)
    k = candidate_count(config, arrays.neighbours, sim.n_candidates, arrays.max_nodes)
    cand = jnp.zeros((sim.n_pieces, k), jnp.int32)
    pos, quat, src, _ = sim.place_walls(arrays, frames, jnp.float32(t), cand, jnp.bool_(True))
    want_pos = cpu.data.mocap_pos[sim._s.wall_mocap]
    want_quat = cpu.data.mocap_quat[sim._s.wall_mocap]
    # Parked pieces (50 mm out) may take another of their equally deep samples in float32.
    start, _ = cpu.segment_frames()
    parked = np.linalg.norm(want_pos - start[sim._s.segment], axis=1) > 20.0
    got_parked = np.linalg.norm(np.asarray(pos) - start[sim._s.segment], axis=1) > 20.0
    np.testing.assert_array_equal(got_parked, parked)
    assert 0 < parked.sum() < len(parked)
    np.testing.assert_allclose(np.asarray(pos)[~parked], want_pos[~parked], atol=2e-3)
    dot = np.abs(np.sum(np.asarray(quat) * want_quat, -1))[~parked]
    np.testing.assert_allclose(dot, 1.0, atol=1e-4)
    assert np.all((np.asarray(src) >= 0) & (np.asarray(src) < case.tree.n_nodes))


# ----------------------------------------------------------------------------- subprocess
def parity(margin_mm: str = "0", tolerance: str = "1e-8", blend_mm: str = "") -> dict:
    """CPU MuJoCo and MJX (float64), same case, roll and actions: per-step divergence."""
    import time

    import jax
    import jax.numpy as jnp
    import mujoco

    from coronarybench.sim.mjx_sim import MjxSim, case_bank
    from coronarybench.sim.neighbours import candidate_count

    assert jnp.zeros(1).dtype == jnp.float64
    # mjx_solver "": MJX runs CPU MuJoCo's Newton at 1e-8 (implementation parity). The
    # arguments (from the command line) measure variants: contact skin, solver tolerance,
    # wall-normal blend ("" = the default).
    blend = {"wall_blend_mm": float(blend_mm)} if blend_mm else {}
    config = SimConfig(
        mjx_solver="", contact_margin_mm=float(margin_mm), tolerance=float(tolerance), **blend
    )
    scene = build_scene(None, load_guidewire("workhorse"), None, config)
    case = make_case(shapes.y_bifurcation(), MotionSpec(), scene.config)
    cpu = CpuSim(scene, case=case)
    sim = MjxSim(scene)
    bank = case_bank([case])
    roll = 0.7
    cpu.reset()
    cpu.data.qpos[sim._s.rot_qpos] = roll
    mujoco.mj_forward(cpu.model, cpu.data)
    t0 = time.perf_counter()
    reset = jax.jit(sim.reset).lower(bank, 0, roll).compile()
    t1 = time.perf_counter()
    state = reset(bank, 0, roll)
    step = jax.jit(sim.step).lower(bank, state, jnp.zeros(2)).compile()
    t2 = time.perf_counter()
    points, pen, finite_of = (
        jax.jit(sim.wire_points),
        jax.jit(sim.penetration),
        jax.jit(sim.is_finite),
    )
    div = [float(np.abs(np.asarray(points(state)) - cpu.wire_points()).max())]
    force_of = jax.jit(lambda st: jnp.max(sim.contact_forces(st)[0], initial=0.0))
    pen_cpu, pen_mjx, finite, force_cpu, force_mjx = [], [], [], [], []
    peak_cpu, peak_mjx = [], []
    f6 = np.zeros(6)
    t_mjx = t_cpu = 0.0
    geom_seg = wire_geom_segments(scene, cpu.model)

    def segment_forces(acc: list) -> None:  # NavSim._sample_forces, in model units
        now = np.zeros(scene.chain.n_segments)
        for i in range(cpu.data.ncon):
            c = cpu.data.contact[i]
            mujoco.mj_contactForce(cpu.model, cpu.data, i, f6)
            seg = max(geom_seg[c.geom1], geom_seg[c.geom2])
            now[seg] = max(now[seg], float(np.linalg.norm(f6[:3])))
        acc.append(now)

    def contact_max() -> float:
        forces = [0.0]
        for i in range(cpu.data.ncon):  # every contact is wire-wall
            mujoco.mj_contactForce(cpu.model, cpu.data, i, f6)
            forces.append(float(np.linalg.norm(f6[:3])))
        return max(forces)

    for a in random_actions(np.random.default_rng(0), PARITY_STEPS):
        t3 = time.perf_counter()
        acc = []
        cpu.step(a, lambda acc=acc: segment_forces(acc))
        t4 = time.perf_counter()
        state = jax.block_until_ready(step(bank, state, jnp.asarray(a)))
        t_mjx += time.perf_counter() - t4
        t_cpu += t4 - t3
        div.append(float(np.abs(np.asarray(points(state)) - cpu.wire_points()).max()))
        pen_cpu.append(cpu.penetration())
        pen_mjx.append(float(pen(bank, state)))
        finite.append(bool(cpu.is_finite()) and bool(finite_of(state)))
        force_cpu.append(contact_max())
        force_mjx.append(float(force_of(state)))
        load = control_step_load(np, np.asarray(acc), scene.config.force_cap_n * MODEL_FORCE_PER_N)
        peak_cpu.append(load.tolist())
        peak_mjx.append(np.asarray(state.seg_force).tolist())
    # Both placements of the last CPU wire pose, candidates refreshed by both at that pose.
    t = cpu.time + scene.config.timestep
    cpu._since_refresh = cpu._refresh
    cpu._place_walls(t)
    c = sim._s.cath_mocap
    frames = sim.chain_frames(
        *(jnp.asarray(x) for x in (cpu.data.qpos, cpu.data.mocap_pos[c], cpu.data.mocap_quat[c]))
    )
    k = candidate_count(config, bank.neighbours, sim.n_candidates, bank.max_nodes)
    cand = jnp.zeros((sim.n_pieces, k), jnp.int32)
    place = jax.jit(sim.place_walls)
    pos = np.asarray(place(bank.case(0), frames, jnp.asarray(t), cand, jnp.bool_(True))[0])
    want = cpu.data.mocap_pos[sim._s.wall_mocap]
    return {
        "placement_mm": float(np.abs(pos - want).max()),
        "divergence_mm": div,
        "pen_cpu": pen_cpu,
        "pen_mjx": pen_mjx,
        "finite": finite,
        "force_cpu": force_cpu,
        "force_mjx": force_mjx,
        "peak_cpu": peak_cpu,
        "peak_mjx": peak_mjx,
        "insertion_mm": cpu.insertion,
        "reset_compile_s": t1 - t0,
        "step_compile_s": t2 - t1,
        "step_s": t_mjx / PARITY_STEPS,
        "cpu_step_s": t_cpu / PARITY_STEPS,
    }


@pytest.mark.slow
def test_parity_with_cpu_mujoco_float64(isolated):
    """MJX in float64 follows CPU MuJoCo on the same episode (default 39-segment model).

    Y bifurcation with cardiac + respiratory motion, J-tip roll 0.7 rad, 50 control steps of
    the random policy (the wire goes ~80 mm in, into the bifurcation). Measured divergence of
    the wire points (max over the 39 joints and the tip), elliptic cones: 5e-15 .. 9e-12 mm for
    the 15 contact-free steps (round-off of two implementations of the same algorithm), 1e-5 ..
    1e-4 mm from the first wall contact (step 15) to step 23, then 1e-3 mm from step 26 and
    up to 0.5 mm afterwards. MuJoCo's and MJX's Newton solvers (different line searches) both
    stop at tolerance 1e-8 on the cost, not on qacc (6 mm segments: at 1e-10 the first 25
    steps stayed within 3e-5 mm, at 1e-8 within 3e-4; with pyramidal cones the same solvers
    agreed to 1e-9 mm for 31 steps). Traced substep by substep, the placement then amplifies
    it: a piece's plane goes through its deepest wire sample, and where samples are nearly
    tied a 1e-6 change picks another sample (another wall normal on a curved wall), so the two
    runs then differ like any chaotic contact-rich simulation, without bias (penetrations
    within a few 0.01 mm).
    Tolerances: EXACT_TOL_MM = 1e-3 mm for the first EXACT_STEPS = 23 steps (free motion, then
    wall contacts in 5 steps; measured 1e-4 mm, while a wrong frame, sign or placement gives
    > 0.1 mm within a step); there the last substep's contact force and the per-segment
    control-step loads (means of every substep's force) agree to 1e-3 (measured 2.9e-4 and,
    with the planes at the clearance and the pinch guard, 4.3e-4 at steps 21-22: one
    substep's force is where the solvers stop; CPU MuJoCo's own moved 3e-4 between
    tolerances 1e-8 and 1e-10). PARITY_TOL_MM = 1 mm over all 50 steps: below the smallest
    lumen radius of the case (1.2 mm), so both wires stay in the same vessel at the same depth
    (measured 0.48 mm; 0.14 mm with the planes at the clearance).
    With the blended wall normals (SimConfig.wall_blend_mm 0.1) the divergence starts at step
    16 (1e-5 mm) and reaches 6.2e-4 mm by step 23 (0.35 mm over all 50), at solver tolerance
    1e-8 and 1e-10 alike, while the two placements of one wire pose agree to 5e-10 mm; the
    loads then differ by up to 1.16e-3, so they are held to LOAD_RTOL = 2e-3.
    """
    out = isolated(__file__, "parity", x64=True, timeout=1200)
    div = np.asarray(out["divergence_mm"])
    print(
        f"parity: compile reset {out['reset_compile_s']:.0f} s, step {out['step_compile_s']:.0f}"
        f" s; {out['step_s'] * 1e3:.0f} ms per control step; divergence first {EXACT_STEPS} "
        f"steps {div[: EXACT_STEPS + 1].max():.2e} mm, all {div.max():.3f} mm; load steps "
        f"{np.flatnonzero(np.asarray(out['peak_cpu']).max(axis=1) > 0).tolist()}"
    )
    assert all(out["finite"])
    assert out["insertion_mm"] > 30.0  # the wire moved in, through contacts
    assert div[: EXACT_STEPS + 1].max() < EXACT_TOL_MM
    # Contact forces (model units) of the last substep agree while the states do, and so do
    # the per-segment control-step loads (capped means of every substep, SimState.seg_force).
    f_cpu, f_mjx = np.asarray(out["force_cpu"]), np.asarray(out["force_mjx"])
    np.testing.assert_allclose(f_mjx[:EXACT_STEPS], f_cpu[:EXACT_STEPS], rtol=1e-3, atol=1e-3)
    p_cpu, p_mjx = np.asarray(out["peak_cpu"]), np.asarray(out["peak_mjx"])
    assert p_cpu.shape == p_mjx.shape == (len(div) - 1, p_cpu.shape[1])
    assert p_cpu[:EXACT_STEPS].max() > 0.0  # the exact phase has wall contacts
    np.testing.assert_allclose(p_mjx[:EXACT_STEPS], p_cpu[:EXACT_STEPS], rtol=LOAD_RTOL, atol=1e-3)
    assert div.max() < PARITY_TOL_MM
    assert max(out["pen_mjx"]) < 0.2  # MJX keeps the wire inside as CPU does
    # One wire pose (the CPU's last, in contact), placed by both: the same planes up to
    # round-off (measured 2.7e-10 mm; 5e-10 at step 16); the episodes part by the solvers.
    assert out["placement_mm"] < PLACEMENT_TOL_MM


if __name__ == "__main__":
    print(json.dumps(globals()[sys.argv[1]](*sys.argv[2:])))
