"""MJX's line search as a while loop (coronarybench.sim.mjx_line_search): same values as MJX's
scan, fewer steps under vmap, and the patch confined to its block."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from coronarybench.errors import InputError
from coronarybench.sim import SimConfig
from coronarybench.sim.mjx_line_search import while_line_search, while_loop_scan

# Two capsules pushed into the floor at different depths and speeds: elliptic contacts that
# need several CG iterations, each with a line search.
SCENE = """
<mujoco>
  <option solver="CG" cone="elliptic" iterations="100" ls_iterations="50" tolerance="1e-8"/>
  <worldbody>
    <geom type="plane" size="1 1 0.1" friction="0.5"/>
    <body pos="0 0 0.05"><freejoint/>
      <geom type="capsule" size="0.02 0.1" euler="0 90 0" mass="1" friction="0.5"/>
      <body pos="0.12 0 0"><joint type="ball" stiffness="2"/>
        <geom type="capsule" size="0.02 0.1" euler="0 90 0" mass="1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _scan_loop():
    from mujoco.mjx._src import solver

    return solver._while_loop_scan


def test_while_loop_matches_the_scan_under_vmap():
    """Envs stopping after 0, 3 and 7 steps and one at the cap: the same result either way."""

    def cond(c):
        return c[0] < c[1]

    def body(c):
        return (c[0] + 1, c[1], c[2] * 1.5 + c[0])

    init = (jnp.array([0, 0, 0, 0]), jnp.array([0, 3, 7, 99]), jnp.array([1.0, 2.0, 3.0, 4.0]))
    ref = jax.jit(jax.vmap(lambda *c: _scan_loop()(cond, body, c, 10)))(*init)
    out = jax.jit(jax.vmap(lambda *c: while_loop_scan(cond, body, c, 10)))(*init)
    for r, o in zip(ref, out, strict=True):
        np.testing.assert_array_equal(np.asarray(r), np.asarray(o))
    np.testing.assert_array_equal(np.asarray(out[0]), [0, 3, 7, 10])  # the cap holds


def test_mjx_step_is_unchanged_and_the_patch_is_confined():
    import mujoco
    from mujoco import mjx

    model = mujoco.MjModel.from_xml_string(SCENE)
    datas = []
    for depth, speed in ((0.018, 0.0), (0.015, -0.3)):
        d = mujoco.MjData(model)
        d.qpos[2] = depth
        d.qvel[2] = speed
        d.qvel[0] = 0.2
        mujoco.mj_forward(model, d)
        assert d.ncon >= 2
        datas.append(mjx.put_data(model, d))
    mx = mjx.put_model(model)
    batch = jax.tree.map(lambda *x: jnp.stack(x), *datas)
    scan = _scan_loop()

    def step(d):
        return mjx.step(mx, d)

    ref = jax.jit(jax.vmap(step))(batch)
    with while_line_search():
        assert _scan_loop() is while_loop_scan
        out = jax.jit(jax.vmap(step))(batch)
    assert _scan_loop() is scan  # restored
    with while_line_search(enabled=False):
        assert _scan_loop() is scan
    assert np.all(np.abs(np.asarray(ref.qfrc_constraint)).max(axis=1) > 1.0)  # in contact
    np.testing.assert_allclose(np.asarray(out.qacc), np.asarray(ref.qacc), rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(np.asarray(out.qpos), np.asarray(ref.qpos), rtol=0, atol=1e-9)


def test_config_rejects_an_unknown_line_search():
    assert SimConfig(mjx_line_search="while").mjx_line_search == "while"
    with pytest.raises(InputError, match="mjx_line_search"):
        SimConfig(mjx_line_search="bisect")
