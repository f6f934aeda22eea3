"""MjxSim on MJX's Warp implementation (MuJoCo Warp on CPU) against its JAX one, float32.

The Warp run needs warp-lang (skipped without it); the error without it is tested always. The
JAX work runs in a subprocess (this file run as a script) with XLA's CPU fusion emitters off
(mjx_xla.cpu_backend_env), as in test_mjx_sim.py. A 25 mm, 8-segment wire keeps it short.

Tolerance. Over these 5 control steps (the wire first touches a wall piece in the 4th) Warp and
JAX differ by at most 5e-5 mm in the wire points and 5e-5 of the largest contact load
(measured). Two float32 runs of the same physics differ by round-off that the stiff chain and
the solver's stopping test (tolerance 1e-6) amplify: MJX-JAX at tolerance 1e-7 differs from
itself at 1e-6 by 7e-5 mm over the same steps. Later, once the slide limit also engages, both
float32 runs drift apart by ~1e-2 mm and so does MJX-JAX float32 from MJX-JAX float64, while
Warp stays within 1.3e-4 mm of float64: the drift is round-off, not a Warp error. 1e-3 mm
(CPU-vs-MJX parity's exact-phase bound in test_mjx_sim.py, 0.6 % of the wire's radius) and
1e-3 of the peak load leave 20x margin over the measured values.
"""

from __future__ import annotations

import json
import sys

import pytest

from coronarybench.errors import InputError

SHORT = {"sim_wire_length_mm": 25.0, "sim_segment_max_mm": 12.0}
CASES = "shape:curved,ybif"
STEPS = 5
WIRE_TOL_MM = 1e-3
LOAD_RTOL = 1e-3


def test_warp_without_warp_lang_is_an_input_error(monkeypatch):
    from coronarybench.sim import MotionSpec, SimConfig, build_scene, load_guidewire
    from coronarybench.sim.mjx_sim import MjxSim

    cfg = SimConfig(wire_length_mm=25.0, segment_max_mm=12.0)
    scene = build_scene(None, load_guidewire("workhorse"), MotionSpec(), cfg)
    monkeypatch.setitem(sys.modules, "warp", None)  # `import warp` raises ImportError
    with pytest.raises(InputError, match=r"warp-lang.*pip install 'mujoco-mjx\[warp\]'"):
        MjxSim(scene, impl="warp")
    with pytest.raises(InputError, match="impl must be one of"):
        MjxSim(scene, impl="cpp")


def test_warp_matches_jax_float32(isolated):
    pytest.importorskip("warp", reason="MJX's Warp implementation needs warp-lang")
    import numpy as np

    out = isolated(__file__, "both_impls", timeout=1500)
    assert out["pool"] == [2 * out["npair"], out["jax_rows"]]  # per world: as MJX-JAX sizes
    assert out["check_env"] == "ok"
    assert out["cap_prints"] == 0  # iteration caps set their bit without a line per world
    for impl in ("jax", "warp"):
        assert all(out[impl]["finite"]) and not any(out[impl]["bad"]), impl
    wire = {k: np.asarray(out[k]["wire"]) for k in ("jax", "warp")}
    load = {k: np.asarray(out[k]["load"]) for k in ("jax", "warp")}
    peak = load["jax"].max()
    assert peak > 0.0  # the wire met a wall: the contact forces are compared too
    gap = np.linalg.norm(wire["warp"] - wire["jax"], axis=-1).max()
    assert gap < WIRE_TOL_MM, gap
    assert np.abs(load["warp"] - load["jax"]).max() <= LOAD_RTOL * peak


# ----------------------------------------------------------------------------- subprocess
def both_impls() -> dict:
    """2 envs (one per case) of CoronaryNavMjx on each impl: STEPS control steps from reset,
    wire points and per-segment loads after each."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from coronarybench.tasks.coronary_nav_mjx import CoronaryNavMjx
    from coronarybench.tasks.functional import check_env

    out: dict = {}
    actions = jnp.tile(jnp.asarray([[1.0, 0.5]], jnp.float32), (2, 1))  # in, rolling
    for impl in ("jax", "warp"):
        env = CoronaryNavMjx(
            dataset=CASES, sim_options={"impl": impl}, random_initial_rotation=False, **SHORT
        )
        sim = env.sim
        reset = jax.jit(jax.vmap(lambda k, c, env=env: env.reset(k, c, 0)))
        step = jax.jit(jax.vmap(env.step))
        state = reset(jax.random.split(jax.random.PRNGKey(0), 2), jnp.arange(2))
        wire, load = [], []
        for _ in range(STEPS):
            state = step(state, actions)
            wire.append(np.asarray(jax.vmap(sim.wire_points)(state.data.sim)).tolist())
            load.append(np.asarray(state.data.sim.seg_force).tolist())
        st = state.data.sim
        out[impl] = {
            "wire": wire,
            "load": load,
            "finite": np.asarray(jax.vmap(sim.is_finite)(st)).tolist(),
            "bad": np.asarray(st.bad_acc).tolist(),
        }
        if impl == "warp":
            out["pool"] = [sim._impl.ncon, sim._impl.njmax]
            out["npair"] = int(sim.model.npair)
            from mujoco.mjx.third_party.mujoco_warp._src.types import OverflowType as Over

            caps = int(Over.ITERATIONS | Over.LS_ITERATIONS)
            out["cap_prints"] = int(sim._impl.mx.opt._impl.warn_overflow) & caps
            check_env(env)
            out["check_env"] = "ok"
        else:
            out["jax_rows"] = int(sim._d0._impl.efc_J.shape[0])
    return out


if __name__ == "__main__":
    print(json.dumps(globals()[sys.argv[1]]()))
