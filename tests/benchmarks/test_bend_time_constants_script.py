"""benchmarks/bend_time_constants.py: the bend joints' sqrt(armature / stiffness) of a model."""

from __future__ import annotations

import dataclasses

import numpy as np

from coronarybench.sim.config import SimConfig
from coronarybench.sim.guidewire import discretize, load_guidewire
from coronarybench.sim.scene import cantilever_xml

from .conftest import load_script


def _module():
    return load_script("bend_time_constants")


class _Model:
    """The few MjModel fields the script reads: two ball joints (3 dofs each) and a slide."""

    njnt = 3
    jnt_stiffness = np.array([0.0, 4.0, 1.0])
    jnt_dofadr = np.array([0, 1, 4])
    dof_armature = np.array([0.5, 1.0, 1.0, 1.0, 9.0, 9.0, 9.0])


def test_time_constants_read_from_the_model(monkeypatch):
    import mujoco

    mod = _module()
    monkeypatch.setattr(
        mujoco, "mj_id2name", lambda m, kind, j: ["insert", "bend1", "bend2"][j], raising=True
    )
    names, tau = mod.bend_time_constants(_Model())
    assert names == ["bend1", "bend2"]
    np.testing.assert_allclose(tau, [0.5, 3.0])


def test_floor_sets_the_tip_joints_armature():
    """On a compiled wire (scene.cantilever_xml): with floor 1 every bend joint carries the
    stiffest joint's armature, so the soft tip's joints are slower than the shaft's; a floor
    of 0.3 makes the tip faster and no joint slower."""
    import mujoco

    mod = _module()
    chain = discretize(load_guidewire("workhorse"), 180.0, fine_mm=4.0, fine_length_mm=70.0)
    tau = {}
    for floor in (1.0, 0.3):
        xml = cantilever_xml(chain, dataclasses.replace(SimConfig(), armature_floor=floor))
        names, tau[floor] = mod.bend_time_constants(mujoco.MjModel.from_xml_string(xml))
        assert len(names) == chain.n_segments - 1
    assert tau[1.0][-1] > 3 * tau[1.0].min()
    assert tau[0.3][-1] < 0.7 * tau[1.0][-1]
    assert np.all(tau[0.3] <= tau[1.0] * (1 + 1e-9))
