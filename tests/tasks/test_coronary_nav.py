"""CoronaryNav env: gymnasium API, determinism, reward terms, metrics, error detection."""

from __future__ import annotations

import os
import warnings

import gymnasium as gym
import numpy as np
import pytest

import coronarybench  # noqa: F401  (registers the gymnasium id)
from coronarybench import tasks
from coronarybench.errors import InputError
from coronarybench.tasks.cases import SHORT_SHAPES, case_seed
from coronarybench.tasks.config import default_config
from coronarybench.tasks.coronary_nav import ENV_ID, CoronaryNavEnv
from coronarybench.tasks.nav_task import resample_from_tip
from coronarybench.vessels.shapes import straight_tube

STATIC = {"motion": "static", "random_initial_rotation": False}


@pytest.fixture(scope="module")
def env():
    e = CoronaryNavEnv(cases=[straight_tube(length_mm=60.0)], max_steps=12, **STATIC)
    yield e
    e.close()


def test_default_config_is_frozen_and_has_paper_weights():
    cfg = default_config()
    assert cfg.weights == {"tar": 5.0, "path": 0.1, "err": 1.0, "stuck": 0.1}
    assert (cfg.success_mm, cfg.max_steps, cfg.control_hz) == (2.0, 400, 7.5)
    assert cfg.sim.max_insertion_mm_s == 25.0 and np.isclose(cfg.sim.max_rotation_rad_s, np.pi)
    with pytest.raises(AttributeError):
        cfg.w_tar = 1.0  # type: ignore[misc]
    assert cfg.override(max_steps=5, sim_substeps=40).sim.substeps == 40
    with pytest.raises(InputError):
        cfg.override(no_such_field=1)


def test_registry_and_gym_make():
    assert "CoronaryNav" in tasks.names()
    assert tasks.get_default_config("CoronaryNav").n_targets == 15
    e = gym.make(ENV_ID, dataset="shape:straight", **STATIC)
    assert e.observation_space.shape == (default_config().obs_size,)
    assert e.unwrapped.cases.names == ["shape:straight"]
    with pytest.raises(InputError):
        tasks.load("NoSuchTask")
    with pytest.raises(InputError):
        CoronaryNavEnv(dataset="shape:nope")


def test_check_env_passes(env):
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error", category=UserWarning)  # checker warnings fail the test
        check_env(env, skip_render_check=True)


def test_straight_push_reward_terms_and_metrics(env):
    obs, info = env.reset(seed=0, options={"case": 0, "target": 0})
    m0 = info["metrics"]
    rem0 = info["remaining_path_mm"]
    # Tip starts 3 mm past the ostium: remaining = target arclength - ~3 mm (J-tip shortens it).
    target_s = env.cases.tree(0).arclength[info["target_node"]]
    assert target_s - 3.5 < rem0 < target_s - 1.5
    assert m0["n_waypoints"] == np.floor(rem0 / 10.0)
    assert obs.dtype == np.float32 and np.all(np.isfinite(obs))
    np.testing.assert_allclose(obs[:3], 0.0, atol=1e-5)  # first wire point is the tip itself
    np.testing.assert_allclose(info["obs_parts"]["target"], info["target"] - info["tip"], atol=1e-4)
    total = 0.0
    for _ in range(3):
        obs, r, term, trunc, info = env.step(np.array([1.0, 0.0]))
        m = info["metrics"]
        parts = sum(m[f"reward/{k}"] for k in ("tar", "path", "err", "stuck"))
        assert np.isclose(r, parts) and np.isclose(r, m["reward/total"])
        total += m["reward/path"]
    # Full insertion speed: 25 mm/s / 7.5 Hz = 3.33 mm per step, reward 0.1 per mm.
    assert 0.8 < total / (0.1 * 3 * 25 / 7.5) <= 1.05
    assert m["steps"] == 3 and np.isclose(m["procedure_time_s"], 3 / 7.5)
    assert np.isclose(m["relative_distance"], m["remaining_path_mm"] / rem0)
    assert m["sim_error"] == 0.0 and m["success"] == 0.0


def test_wire_geoms_cover_every_wire_capsule():
    """Wall force, tip force and contact fraction see all wire capsules (local mode: `wirep{p}`)."""
    env = CoronaryNavEnv(dataset="shape:curved", max_steps=12, **STATIC)
    env.reset(seed=0, options={"case": 0, "target": 0})
    nav = env._nav
    scene = nav.sim.scene
    seg = nav._geom_seg
    assert scene.pool is not None and (seg >= 0).sum() == scene.pool.n_pieces
    assert sorted(seg[seg >= 0]) == sorted(scene.pool.segment)
    assert 0 < nav._tip_seg.sum() < scene.chain.n_segments  # the distal 5 mm, not the wire
    forces = []
    for _ in range(8):  # pushed into the 90° bend, the wire leans on the outer wall
        _, _, _, _, info = env.step(np.array([1.0, 0.0]))
        forces.append(nav.contact_forces())
    wall, tip = np.asarray(forces).T
    assert wall.max() > 0.0 and np.all(tip <= wall)
    assert info["metrics"]["wall_contact_fraction"] > 0.0
    env.close()


def test_stuck_and_truncation(env):
    env.reset(seed=0, options={"case": 0, "target": 0})
    stuck = []
    for _ in range(12):
        _, _, term, trunc, info = env.step(np.zeros(2))
        stuck.append(info["metrics"]["reward/stuck"])
    assert stuck[:4] == [0.0] * 4 and stuck[5:] == [-0.1] * 7  # stuck from the 5th idle step
    assert trunc and not term


def test_same_seed_same_episode():
    kw = {"dataset": "shape:ybif", "motion": "cardiac", "max_steps": 5}
    a, b = CoronaryNavEnv(**kw), CoronaryNavEnv(**kw)
    oa, ia = a.reset(seed=7)
    ob, ib = b.reset(seed=7)
    assert ia["target_index"] == ib["target_index"]
    np.testing.assert_array_equal(oa, ob)
    rng = np.random.default_rng(0)
    for _ in range(3):
        act = rng.uniform(-1, 1, 2)
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb
    oc, _ = a.reset(seed=8)
    assert not np.array_equal(oc, a.reset(seed=7)[0])  # the initial roll differs by seed


def test_reset_options_select_case_and_target():
    e = CoronaryNavEnv(dataset="shape:straight,ybif", **STATIC)
    _, info = e.reset(seed=1, options={"case": 1, "target": 3})
    assert info["case"] == "shape:ybif" and info["target_index"] == 3
    assert info["target_node"] == e.targets(1)[3]
    tree = e.cases.tree(1)
    assert list(e.targets(1)) == list(tree.sample_targets(15, case_seed("shape:ybif")))
    np.testing.assert_allclose(
        info["planned_path"], tree.points[tree.path_to_inlet(e.targets(1)[3])]
    )
    with pytest.raises(InputError):
        e.reset(options={"case": 5})
    with pytest.raises(InputError):
        e.reset(options={"case": 0, "target": 15})


def test_motion_moves_target_with_the_vessel():
    e = CoronaryNavEnv(dataset="shape:curved", motion="cardiac", random_initial_rotation=False)
    _, info0 = e.reset(seed=0, options={"case": 0, "target": 0})
    for _ in range(3):
        _, _, _, _, info = e.step(np.zeros(2))
    moved = np.linalg.norm(info["target"] - info0["target"])
    assert 0.05 < moved < 10.0


def test_sim_error_is_reported_not_hidden(env, monkeypatch):
    env.reset(seed=0, options={"case": 0, "target": 0})
    monkeypatch.setattr(env._nav.sim, "penetration", lambda: 5.0)
    obs, r, term, trunc, info = env.step(np.array([1.0, 0.0]))
    assert term and info["metrics"]["sim_error"] == 1.0
    assert info["metrics"]["reward/err"] == -1.0 and "outside the lumen" in info["sim_error_reason"]
    assert np.all(np.isfinite(obs))
    monkeypatch.setattr(env._nav.sim, "is_finite", lambda: False)
    env.reset(seed=0, options={"case": 0, "target": 0})
    _, _, term, _, info = env.step(np.zeros(2))
    assert term and info["sim_error_reason"] == "non-finite state"


def test_resample_from_tip():
    wire = np.array([[0.0, 0, 0], [10.0, 0, 0], [10.0, 4.0, 0]])
    out = resample_from_tip(wire, 4, 3.0)
    np.testing.assert_allclose(out, [[10, 4, 0], [10, 1, 0], [8, 0, 0], [5, 0, 0]])


def test_short_shapes_have_15_targets():
    for name, make in SHORT_SHAPES.items():
        tree = make()
        assert len(tree.sample_targets(15, case_seed(name))) == 15


def _can_render() -> str | None:
    if os.environ.get("MUJOCO_GL") not in ("egl", "osmesa"):
        return "set MUJOCO_GL=egl or osmesa to test headless rendering"
    try:
        import mujoco

        m = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
        mujoco.Renderer(m, 8, 8).close()
    except Exception as err:  # noqa: BLE001  (any GL failure means: cannot render here)
        return f"MuJoCo cannot render headless here ({type(err).__name__})"
    return None


@pytest.mark.skipif(_can_render() is not None, reason=str(_can_render()))
def test_render_rgb_array():
    e = CoronaryNavEnv(dataset="shape:straight", render_mode="rgb_array", **STATIC)
    e.reset(seed=0)
    frame = e.render()
    assert frame.shape == (480, 640, 3) and frame.std() > 0


def test_every_initial_roll_steps_finitely():
    """Regression: some J-tip rolls put a wall normal along a segment (0/0 -> NaN at step 1)."""
    from coronarybench.tasks.nav_task import NavSim
    from coronarybench.vessels.shapes import straight_tube

    sim = NavSim(straight_tube(length_mm=60), default_config().override(motion="static"))
    bad = []
    for roll in np.linspace(-np.pi, np.pi, 13):
        sim.reset(float(roll))
        sim.sim.step(np.zeros(2))
        sim.sim.step(np.array([1.0, 0.3]))
        if not sim.sim.is_finite():
            bad.append(round(float(roll), 2))
    assert bad == []
