"""benchmarks/roll_response.py: the roll transfer it measures, and its twist-damping what-if."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from coronarybench.sim.guidewire import load_guidewire
from coronarybench.sim.scene import Scene, build_scene
from coronarybench.tasks.coronary_nav import CoronaryNavEnv

from .conftest import load_script


@pytest.fixture
def mod(monkeypatch):
    module = load_script("roll_response")
    monkeypatch.setattr(Scene, "model", Scene.model)  # undone after the test
    return module


def _env(**config) -> CoronaryNavEnv:
    return CoronaryNavEnv(
        dataset="shape:curved", motion="static", random_initial_rotation=False, **config
    )


def test_less_bend_damping_passes_more_roll_to_the_tip(mod):
    # Rolling a bent wire in place bends each joint at roll rate x bend angle: the joints'
    # bending damping resists it (benchmarks.md, session 25), so the tip lags the hub.
    damped = mod.roll_response(_env(), 0, insert=12, steps=6)
    light = mod.roll_response(_env(sim_damping_ratio=0.02), 0, insert=12, steps=6)
    assert 0.0 < damped["ratio"] < light["ratio"]
    assert light["torque"] < damped["torque"]
    assert np.isfinite([damped["proximal"], damped["tip"], light["proximal"]]).all()


def test_twist_damping_patch_scales_only_the_twist_dofs(mod):
    scene = build_scene(None, load_guidewire("workhorse"))
    before = scene.model()
    mod.scale_twist_damping(0.1)
    after = scene.model()
    ball = np.flatnonzero(before.jnt_type == mujoco.mjtJoint.mjJNT_BALL)
    adr = before.jnt_dofadr[ball]
    np.testing.assert_allclose(after.dof_damping[adr + 2], 0.1 * before.dof_damping[adr + 2])
    np.testing.assert_array_equal(after.dof_damping[adr], before.dof_damping[adr])
    np.testing.assert_array_equal(after.dof_damping[adr + 1], before.dof_damping[adr + 1])


def test_roll_damping_acts_on_the_roll_alone_and_is_undone(mod):
    env = _env()
    damped = mod.roll_response(env, 0, insert=12, steps=6)
    assert damped["settled"] == damped["tip"]  # no still steps: nothing more counted
    before = env._nav.sim.model.dof_damping.copy()  # noqa: SLF001
    light = mod.roll_response(env, 0, insert=12, steps=6, settle=2, roll_damping=0.02)
    # the same inserted shape, rolled with less damping: more of the hub's roll reaches the tip
    assert damped["ratio"] < light["ratio"]
    assert np.isfinite(light["settled"])
    np.testing.assert_array_equal(env._nav.sim.model.dof_damping, before)  # noqa: SLF001
