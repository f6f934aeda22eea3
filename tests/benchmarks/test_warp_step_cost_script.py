"""benchmarks/warp_step_cost.py: the batch's states, the wire-position error, a clear error
without warp-lang (CI has none; the timings themselves need a GPU)."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from .conftest import load_script

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "warp_step_cost.py"

# a slide (the insertion), a body hinged 10 mm behind its origin, a mocap body that must not count
XML = """
<mujoco><worldbody>
  <body name="wire0"><joint type="slide" axis="0 0 1"/><geom size="1"/>
    <body name="wire1" pos="0 0 10">
      <joint type="hinge" axis="1 0 0" pos="0 0 -10"/><geom size="1"/>
    </body>
  </body>
  <body name="piece" mocap="true"><geom type="plane" size="1 1 1" contype="0"/></body>
</worldbody></mujoco>
"""


@pytest.fixture
def mod(monkeypatch):
    monkeypatch.syspath_prepend(str(SCRIPT.parent))  # its sibling mjx_stability.py
    return load_script("warp_step_cost")


def test_world_i_holds_state_i_mod_s(mod):
    datas = [SimpleNamespace(**{f: np.full(2, float(k)) for f in mod.STATE}) for k in range(3)]
    out = mod.tiled(datas, 7)
    assert set(out) == set(mod.STATE)
    assert out["qpos"].shape == (7, 2)
    np.testing.assert_array_equal(out["qvel"][:, 0], [0, 1, 2, 0, 1, 2, 0])


def test_wire_error_is_the_largest_body_offset_in_mm(mod):
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    assert list(mod.wire_bodies(model)) == [1, 2]  # not the world, not the mocap piece
    q = data.qpos.copy()
    assert mod.wire_error_mm(model, data, q, q) == 0.0
    slid = q.copy()
    slid[0] += 0.25  # both bodies move 0.25 along the slide
    assert mod.wire_error_mm(model, data, slid, q) == pytest.approx(0.25)
    bent = q.copy()
    bent[1] = 0.1  # the child swings on a 10 mm lever: chord 2 * 10 * sin(0.05)
    assert mod.wire_error_mm(model, data, bent, q) == pytest.approx(20 * np.sin(0.05))


def test_warp_impl_without_warp_lang_is_a_clear_error(mod, monkeypatch):
    monkeypatch.setitem(sys.modules, "warp", None)  # `import warp` raises ImportError
    with pytest.raises(SystemExit) as e:
        mod.main(["--impl", "warp:CG", "--batch", "2"])
    assert "warp-lang" in str(e.value.code)
