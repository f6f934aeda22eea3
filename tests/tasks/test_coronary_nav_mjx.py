"""Functional CoronaryNav on MJX: the CPU env's observation and reward, jit/vmap shapes, no retrace.

The JAX work runs in a subprocess (this file run as a script) with XLA's CPU fusion emitters
off (mjx_sim.cpu_backend_env), which MJX's chain kinematics needs and which must not leak into
the rest of the pytest process. A 25 mm, 8-segment wire keeps the compiles short; the parity
of the default model is tests/sim/test_mjx_sim.py's.
"""

from __future__ import annotations

import json
import re
import sys

import numpy as np

SHORT = {"sim_wire_length_mm": 25.0, "sim_segment_max_mm": 12.0}
CASES = "shape:curved,ybif"


def test_resample_from_tip_matches_numpy():
    import jax.numpy as jnp

    from coronarybench.tasks.coronary_nav_mjx import resample_from_tip
    from coronarybench.tasks.nav_task import resample_from_tip as np_resample

    rng = np.random.default_rng(0)
    pts = np.cumsum(rng.normal(0.0, 1.0, (12, 3)), axis=0)
    want = np_resample(pts, 16, 2.0)
    np.testing.assert_allclose(resample_from_tip(np, pts, 16, 2.0), want, atol=1e-12)
    got = resample_from_tip(jnp, jnp.asarray(pts, jnp.float32), 16, 2.0)
    np.testing.assert_allclose(np.asarray(got), want, atol=1e-4)


# ----------------------------------------------------------------------------- subprocess
def against_cpu() -> dict:
    """Reset and 4 steps of both envs (same case, target, no roll, same actions); then the
    same jitted functions with a new bank of other cases (counting traces)."""
    import jax
    import jax.numpy as jnp

    from coronarybench.tasks.coronary_nav import CoronaryNavEnv
    from coronarybench.tasks.coronary_nav_mjx import CoronaryNavMjx
    from coronarybench.vessels import shapes

    kw = dict(SHORT, random_initial_rotation=False)
    mjx_env = CoronaryNavMjx(dataset=CASES, **kw)
    cpu_env = CoronaryNavEnv(dataset=CASES, **kw)
    traces = []

    def counted(bank, state, action):
        traces.append(1)
        return mjx_env.step_with(bank, state, action)

    reset_with, step_with = jax.jit(mjx_env.reset_with), jax.jit(counted)
    bank = mjx_env.bank

    def reset(key, case, target):
        return reset_with(bank, key, case, target)

    def step(state, action):
        return step_with(bank, state, action)

    out = {"obs": [], "reward": [], "terms": [], "rem": []}
    cfg = mjx_env.config
    lo, hi = 3 * cfg.n_wire, 3 * (cfg.n_wire + cfg.n_centerline)  # the centerline block

    def obs_gap(a: np.ndarray, b: np.ndarray) -> float:
        """Max difference, the nearest centerline points compared as sets: equidistant points
        (a symmetric shape) may come in either order in float32 and float64."""
        a, b = np.asarray(a), np.asarray(b)
        rest = np.abs(np.delete(a - b, np.s_[lo:hi])).max()
        pa, pb = a[lo:hi].reshape(-1, 3), b[lo:hi].reshape(-1, 3)
        near = np.linalg.norm(pa[:, None] - pb[None], axis=-1).min(axis=1).max()
        return float(max(rest, near))

    actions = [[1.0, 0.0], [1.0, 0.5], [0.6, -1.0], [-0.5, 0.2]]
    for case, target in ((0, 3), (1, 7)):
        obs_c, info_c = cpu_env.reset(seed=0, options={"case": case, "target": target})
        state = reset(jax.random.PRNGKey(0), jnp.int32(case), jnp.int32(target))
        out["obs"].append(obs_gap(state.obs, obs_c))
        out["rem"].append(abs(float(state.info["remaining_path_mm"]) - info_c["remaining_path_mm"]))
        for a in actions:
            obs_c, r_c, _, _, info_c = cpu_env.step(np.asarray(a))
            state = step(state, jnp.asarray(a, jnp.float32))
            out["obs"].append(obs_gap(state.obs, obs_c))
            out["reward"].append(abs(float(state.reward) - r_c))
            m = info_c["metrics"]
            out["terms"].append(
                max(
                    abs(float(state.metrics[f"reward/{k}"]) - m[f"reward/{k}"])
                    for k in ("tar", "path", "err", "stuck")
                )
            )
            out["rem"].append(
                abs(float(state.info["remaining_path_mm"]) - info_c["remaining_path_mm"])
            )
    out["obs_size"] = [int(state.obs.shape[0]), int(cpu_env.observation_space.shape[0])]
    # Random J-tip roll: a seeded CPU reset and an MJX reset with trial_roll(seed) start from
    # the same wire (the evaluation protocol's trials match across backends).
    mjx_r, cpu_r = CoronaryNavMjx(dataset=CASES, **SHORT), CoronaryNavEnv(dataset=CASES, **SHORT)
    reset_r = jax.jit(mjx_r.reset)
    out["roll_obs"], out["rolls"] = [], []
    for seed in (3, 11):
        obs_c, _ = cpu_r.reset(seed=seed, options={"case": 1, "target": 2})
        roll = mjx_r.trial_roll(seed)
        st = reset_r(jax.random.PRNGKey(seed), jnp.int32(1), jnp.int32(2), jnp.float32(roll))
        out["roll_obs"].append(obs_gap(st.obs, obs_c))
        out["rolls"].append(roll)
    st0 = reset_r(jax.random.PRNGKey(3), jnp.int32(1), jnp.int32(2), jnp.float32(0.0))
    out["roll_moves_tip"] = obs_gap(st0.obs, obs_c) - max(out["roll_obs"])
    # A new bank (other cases, same padded sizes) runs in the same compiled program.
    bank = mjx_env.make_bank(
        [shapes.straight_tube(length_mm=60.0), shapes.y_bifurcation(20.0, 30.0)]
    )
    other = step(reset(jax.random.PRNGKey(0), jnp.int32(0), jnp.int32(3)), jnp.ones(2))
    out["traces"] = len(traces)
    out["banks_differ"] = bool(jnp.any(other.info["target"] != state.info["target"]))
    out["other_finite"] = bool(jnp.all(jnp.isfinite(other.obs)))
    return out


def vmapped() -> dict:
    """Training wrappers over 2 envs: shapes, dtypes, finiteness."""
    import jax
    import jax.numpy as jnp

    from coronarybench.tasks.coronary_nav_mjx import CoronaryNavMjx
    from coronarybench.tasks.functional import (
        env_jit,
        observation_size_of,
        with_env_arrays,
        wrap_for_training,
    )

    env = CoronaryNavMjx(dataset=CASES, **SHORT)
    train = wrap_for_training(env, 2)
    reset, step = env_jit(env, train.reset), env_jit(env, train.step)
    state = reset(jax.random.PRNGKey(1))
    shapes_ok, finite = [], []
    for k in range(3):
        a = jnp.asarray([[1.0, 0.3], [0.5, -1.0]], jnp.float32) * (1 - 2 * (k == 2))
        closure = jax.jit(train.step)(state, a)  # the bank embedded: same numbers
        state = step(state, a)
        finite.append(bool(jnp.all(jnp.isfinite(state.obs))))
    # The bank's (cases, targets, nodes) distance table: a constant only in the closure's HLO.
    dims = "x".join(map(str, env.bank.target_dist.shape))
    const = re.compile(rf"stablehlo.constant dense<[^>]*> : tensor<{dims}x")
    g, arrays = with_env_arrays(env, train.step)
    bank_in_hlo = [
        bool(const.search(jax.jit(g).lower(arrays, state, a).as_text())),
        bool(const.search(jax.jit(train.step).lower(state, a).as_text())),
    ]
    shapes_ok = {
        "obs": list(state.obs.shape),
        "obs_dtype": str(state.obs.dtype),
        "reward": [list(state.reward.shape), str(state.reward.dtype)],
        "done": [list(state.done.shape), str(state.done.dtype)],
        "steps": [list(state.info["steps"].shape), str(state.info["steps"].dtype)],
        "metric_keys": sorted(state.metrics),
        "metric_dtypes": sorted({str(v.dtype) for v in state.metrics.values()}),
        "metrics_finite": bool(
            all(
                jnp.all(jnp.isfinite(v))
                for k, v in state.metrics.items()
                if k not in ("penetration_mm", "wall_force_n")
            )
        ),
        "sim_error": np.asarray(state.metrics["sim_error"]).tolist(),
        "penetration": np.asarray(state.metrics["penetration_mm"]).tolist(),
        "insertion": np.asarray(state.info["insertion_mm"]).tolist(),
    }
    return {
        **shapes_ok,
        "bank_in_hlo": bank_in_hlo,
        "closure_obs": float(jnp.max(jnp.abs(closure.obs - state.obs))),
        "finite": finite,
        "observation_size": [observation_size_of(train), env.observation_size],
    }


def test_matches_cpu_env(isolated):
    """Observation layout, remaining path and Eq. 3 terms as CoronaryNavEnv (float32 vs 64).

    4 steps in free motion / light contact: obs within 0.01 mm (measured 1e-5), reward terms
    within 1e-3 (measured 4e-7). A new bank of other cases reuses the compiled step. With the
    random J-tip roll, a seeded reset starts both backends from the same wire.
    """
    out = isolated(__file__, "against_cpu", timeout=900)
    assert out["obs_size"][0] == out["obs_size"][1]
    assert max(out["obs"]) < 1e-2, out["obs"]
    assert max(out["rem"]) < 1e-2, out["rem"]
    assert max(out["terms"]) < 1e-3 and max(out["reward"]) < 1e-3, out
    assert out["traces"] == 1 and out["banks_differ"] and out["other_finite"]
    assert max(out["roll_obs"]) < 1e-2 and len(set(out["rolls"])) == 2, out["roll_obs"]
    assert out["roll_moves_tip"] > 0.05  # the comparison sees the roll


def test_jit_vmap_shapes_and_finiteness(isolated):
    out = isolated(__file__, "vmapped", timeout=900)
    from coronarybench.tasks.config import default_config

    n = default_config().obs_size
    assert out["obs"] == [2, n] and out["obs_dtype"] == "float32"
    assert out["observation_size"] == [n, n]
    assert out["reward"] == [[2], "float32"] and out["done"] == [[2], "float32"]
    assert out["steps"] == [[2], "int32"]
    for k in ("reward/tar", "reward/path", "reward/err", "reward/stuck", "reward/total"):
        assert k in out["metric_keys"]
    assert out["metric_dtypes"] == ["float32"]
    assert all(out["finite"]) and out["metrics_finite"]
    assert out["sim_error"] == [0.0, 0.0] and max(out["penetration"]) < 0.2
    assert min(out["insertion"]) > 0.0
    # env_jit passes the bank as an argument (a closure embeds it), with the same results.
    assert out["bank_in_hlo"] == [False, True] and out["closure_obs"] < 1e-5


if __name__ == "__main__":
    print(json.dumps(globals()[sys.argv[1]]()))
