"""CEM-MPC: config checks, done-masking, determinism and warm start, PointReach, MJX smoke.

The MJX test runs in a subprocess (this file run as a script) with XLA's CPU fusion emitters
off (mjx_sim.cpu_backend_env), as tests/tasks/test_coronary_nav_mjx.py; a 25 mm wire on the
short straight vessel and a tiny planner keep its compile near a minute.
"""

from __future__ import annotations

import functools
import json
import sys

import numpy as np
import pytest


class _TrapEnv:
    """a[0] > 0 ends the episode (reward 1); else 0.4 per step. After the end: 10 per step, or
    NaN with ``nan_after`` — neither may count."""

    action_size = 2
    observation_size = 1

    def __init__(self, nan_after: bool = False, max_steps: int = 100) -> None:
        self.nan_after, self.max_steps = nan_after, max_steps

    def reset(self, rng):
        import jax.numpy as jnp

        from coronarybench.tasks.functional import State, initial_info

        f0 = jnp.float32(0.0)
        return State({"ended": f0}, jnp.zeros(1, jnp.float32), f0, f0, {}, initial_info())

    def step(self, state, action):
        import jax.numpy as jnp

        from coronarybench.tasks.functional import advance_steps

        ended = state.data["ended"]
        end_now = (action[0] > 0).astype(jnp.float32)
        after = jnp.float32(jnp.nan if self.nan_after else 10.0)
        reward = jnp.where(ended > 0, after, jnp.where(end_now > 0, 1.0, 0.4))
        done, info = advance_steps(state.info, jnp.maximum(ended, end_now), self.max_steps)
        data = {"ended": jnp.maximum(ended, end_now)}
        return state.replace(data=data, reward=reward.astype(jnp.float32), done=done, info=info)


def test_config_validation():
    from coronarybench.agents.cem import CEMConfig, default_config
    from coronarybench.errors import InputError

    assert default_config().steps_per_control == 8 * 64 * 3
    assert default_config(horizon=2).horizon == 2
    bad = [
        dict(horizon=0),
        dict(samples=0),
        dict(iterations=0),
        dict(elites=0),
        dict(elites=65, samples=64),
        dict(init_std=0.0),
        dict(min_std=-0.1),
        dict(min_std=0.9, init_std=0.5),
        dict(momentum=1.0),
        dict(discount=0.0),
        dict(discount=1.5),
    ]
    for kw in bad:
        with pytest.raises(InputError):
            CEMConfig(**kw)


def test_rewards_after_done_do_not_count():
    import jax
    import jax.numpy as jnp

    from coronarybench.agents.cem import default_config, plan, rollout_returns

    env = _TrapEnv(nan_after=True)
    s0 = env.reset(jax.random.PRNGKey(0))
    seqs = jnp.array(
        [
            [[1.0, 0.0]] * 4,  # ends at step 1: 1
            [[-1.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [-1.0, 0.0]],  # ends at step 2: 0.4 + 0.5
            [[-1.0, 0.0]] * 4,  # never ends: 0.4 (1 + 0.5 + 0.25 + 0.125)
        ],
        jnp.float32,
    )
    ret = rollout_returns(env, s0, seqs, discount=0.5)
    np.testing.assert_allclose(np.asarray(ret), [1.0, 0.9, 0.75], rtol=1e-6)
    # The time limit ends an episode too: with max_steps 2 only two steps count.
    ret = rollout_returns(_TrapEnv(max_steps=2), s0, seqs[2:], discount=1.0)
    np.testing.assert_allclose(np.asarray(ret), [0.8], rtol=1e-6)
    # The planner sees through the post-done bonus (10 per step) and does not end at once:
    # 0.4 * 3 + 1 = 2.2 (end at the last step) beats 1 (end now); unmasked, ending now would
    # score 31.
    cfg = default_config(horizon=4, samples=64, elites=8, iterations=3)
    action, _, info = jax.jit(lambda s, k: plan(_TrapEnv(), cfg, s, jnp.zeros((4, 2)), k))(
        s0, jax.random.PRNGKey(1)
    )
    assert float(action[0]) <= 0.0, action
    assert 1.6 <= float(info["best_return"]) <= 2.2 + 1e-5, info


def test_determinism_and_warm_start():
    import jax
    import jax.numpy as jnp

    from coronarybench.agents.cem import default_config, make_policy, plan
    from coronarybench.tasks.point_reach import PointReach

    env = PointReach(easy=True)
    cfg = default_config(horizon=4, samples=16, elites=4, iterations=2)
    f = jax.jit(lambda s, m, k: plan(env, cfg, s, m, k))
    s0 = env.reset(jax.random.PRNGKey(3))
    zeros = jnp.zeros((4, 2), jnp.float32)
    a1, m1, i1 = f(s0, zeros, jax.random.PRNGKey(7))
    a2, m2, _ = f(s0, zeros, jax.random.PRNGKey(7))
    a3, _, _ = f(s0, zeros, jax.random.PRNGKey(8))
    np.testing.assert_array_equal(np.asarray(a1), np.asarray(a2))
    np.testing.assert_array_equal(np.asarray(m1), np.asarray(m2))
    assert not np.allclose(np.asarray(a1), np.asarray(a3))
    assert a1.shape == (2,) and np.all(np.abs(np.asarray(a1)) <= 1.0)
    # Warm start: the final mean shifted by one step, zero-filled; the action is its head.
    plan_ = np.asarray(i1["plan"])
    np.testing.assert_array_equal(np.asarray(m1)[:-1], plan_[1:])
    np.testing.assert_array_equal(np.asarray(m1)[-1], [0.0, 0.0])
    np.testing.assert_array_equal(np.asarray(a1), plan_[0])
    # The policy ignores the carry at an episode's first step and uses it afterwards.
    policy, init_carry = make_policy(env, cfg)
    pol = jax.jit(policy)
    assert init_carry().shape == (4, 2) and init_carry().dtype == jnp.float32
    key = jax.random.PRNGKey(7)
    b0, _ = pol(s0, init_carry(), key)
    b1, _ = pol(s0, jnp.ones((4, 2), jnp.float32), key)
    np.testing.assert_array_equal(np.asarray(b0), np.asarray(b1))
    s1 = env.step(s0, b0)
    c0, _ = pol(s1, init_carry(), key)
    c1, _ = pol(s1, -jnp.ones((4, 2), jnp.float32), key)
    assert not np.allclose(np.asarray(c0), np.asarray(c1))


def _success_rate(env, policy, init_carry, n: int, key) -> float:
    """First-episode success over `n` envs, the policy vmapped over envs (carry per env)."""
    import jax
    import jax.numpy as jnp

    k_reset, k_act = jax.random.split(key)
    states = jax.vmap(env.reset)(jax.random.split(k_reset, n))
    carry = jnp.stack([init_carry()] * n)

    def body(c, k):
        s, carry, succ = c
        a, carry = jax.vmap(policy)(s, carry, jax.random.split(k, n))
        s = jax.vmap(env.step)(s, a)
        return (s, carry, jnp.maximum(succ, s.metrics["success"])), None

    init = (states, carry, jnp.zeros(n, jnp.float32))
    steps = jax.random.split(k_act, env.config.max_steps)  # no step past the time limit
    (_, _, succ), _ = jax.jit(lambda i, ks: jax.lax.scan(body, i, ks))(init, steps)
    return float(succ.mean())


def test_cem_solves_point_reach_easy():
    import jax
    import jax.numpy as jnp

    from coronarybench.agents.cem import default_config, make_policy
    from coronarybench.tasks.point_reach import PointReach

    env = PointReach(easy=True)
    policy, init_carry = make_policy(
        env, default_config(horizon=6, samples=32, elites=4, iterations=2)
    )

    def rnd(s, c, k):
        return jax.random.uniform(k, (2,), jnp.float32, -1.0, 1.0), c

    key = jax.random.PRNGKey(11)
    cem = _success_rate(env, policy, init_carry, 16, key)
    random = _success_rate(env, rnd, init_carry, 16, key)
    assert cem >= 0.8 and cem >= random + 0.4, (cem, random)


def test_best_execution_keeps_the_simulated_state():
    import jax
    import jax.numpy as jnp

    from coronarybench.agents.cem import default_config, make_policy, plan
    from coronarybench.errors import InputError
    from coronarybench.tasks.point_reach import PointReach

    env = PointReach(easy=True)
    s0 = env.reset(jax.random.PRNGKey(3))
    for k in (1, 3):
        cfg = default_config(
            horizon=4, samples=16, elites=4, iterations=2, execute="best", replan_every=k
        )
        assert cfg.steps_per_control == 4 * 16 * 2 / k
        a, shifted, info = jax.jit(functools.partial(plan, env, cfg))(
            s0, jnp.zeros((4, 2), jnp.float32), jax.random.PRNGKey(7)
        )
        seq = np.asarray(info["plan"])
        np.testing.assert_array_equal(np.asarray(a), seq[0])
        np.testing.assert_array_equal(
            np.asarray(shifted), np.concatenate([seq[k:], np.zeros((k, 2))])
        )
        s = s0
        for i in range(k):
            s = env.step(s, jnp.asarray(seq[i]))
        nxt = info["next_state"]
        assert int(nxt.info["steps"]) == k
        np.testing.assert_allclose(np.asarray(nxt.obs), np.asarray(s.obs), atol=1e-6)
        policy, init_carry = make_policy(env, cfg)
        assert policy.steps_env and len(policy(s0, init_carry(), jax.random.PRNGKey(7))) == 3
    # The kept state stops at the episode's end (the trap ends at the first a[0] > 0).
    cfg = default_config(horizon=3, samples=8, elites=2, execute="best", replan_every=3)
    _, _, info = plan(
        _TrapEnv(), cfg, _TrapEnv().reset(None), jnp.ones((3, 2)), jax.random.PRNGKey(0)
    )
    assert float(info["next_state"].done) == 1.0 and int(info["next_state"].info["steps"]) == 1
    assert not make_policy(env, default_config())[0].steps_env
    for kw in (dict(execute="worst"), dict(replan_every=2), dict(execute="best", replan_every=9)):
        with pytest.raises(InputError):
            default_config(**kw)


def test_cem_best_with_replanning_solves_point_reach_easy():
    import jax
    import jax.numpy as jnp

    from coronarybench.agents.cem import default_config, make_policy
    from coronarybench.tasks.point_reach import PointReach

    env = PointReach(easy=True)
    cfg = default_config(
        horizon=6, samples=32, elites=4, iterations=2, execute="best", replan_every=2
    )
    policy, init_carry = make_policy(env, cfg)
    n = 16
    k_reset, k_act = jax.random.split(jax.random.PRNGKey(11))
    states = jax.vmap(env.reset)(jax.random.split(k_reset, n))

    def body(c, k):
        s, carry, succ = c
        _, carry, s = jax.vmap(policy)(s, carry, jax.random.split(k, n))
        return (s, carry, jnp.maximum(succ, s.metrics["success"])), None

    init = (states, jnp.stack([init_carry()] * n), jnp.zeros(n, jnp.float32))
    keys = jax.random.split(k_act, env.config.max_steps // 2)  # 2 env steps per plan
    (_, _, succ), _ = jax.jit(lambda i, ks: jax.lax.scan(body, i, ks))(init, keys)
    assert float(succ.mean()) >= 0.8, float(succ.mean())


def test_agent_protocol():
    from coronarybench.agents.base import Agent
    from coronarybench.agents.cem import CEMMPCAgent, default_config
    from coronarybench.errors import InputError
    from coronarybench.tasks.point_reach import PointReach

    agent = CEMMPCAgent(horizon=3)
    assert isinstance(agent, Agent) and agent.name == "cem-mpc"
    assert agent.config == default_config(horizon=3)
    agent.reset(seed=1)
    with pytest.raises(InputError, match="--backend mjx"):
        agent.act(np.zeros(4, np.float32), {})
    policy, init_carry = agent.functional_policy(PointReach())
    assert callable(policy) and init_carry().shape == (3, 2)
    with pytest.raises(InputError):
        CEMMPCAgent(elites=100)


# ----------------------------------------------------------------------------- subprocess


def mjx_straight() -> dict:
    """4 control steps of a tiny CEM-MPC on the short straight vessel toward its nearest target."""
    import jax
    import jax.numpy as jnp

    from coronarybench.agents.cem import default_config, make_policy
    from coronarybench.tasks.coronary_nav_mjx import CoronaryNavMjx

    env = CoronaryNavMjx(
        dataset="shape:straight",
        sim_wire_length_mm=25.0,
        sim_segment_max_mm=12.0,
        random_initial_rotation=False,
        motion="static",
    )
    target = int(jnp.argmin(env.bank.target_dist[0, :, 0]))
    cfg = default_config(horizon=2, samples=8, elites=2, iterations=2, execute="best")
    policy, init_carry = make_policy(env, cfg)

    @jax.jit
    def control(s, c, k):
        a, c, nxt = policy(s, c, k)
        return nxt, env.step(s, a), c, a

    s = jax.jit(env.reset)(jax.random.PRNGKey(0), jnp.int32(0), jnp.int32(target))
    rem = [float(s.info["remaining_path_mm"])]
    carry, actions, gap = init_carry(), [], 0.0
    for i in range(4):
        s, ref, carry, a = control(s, carry, jax.random.PRNGKey(i))
        gap = max(gap, float(jnp.max(jnp.abs(s.obs - ref.obs))))
        actions.append(np.asarray(a).tolist())
        rem.append(float(s.info["remaining_path_mm"]))
    out = {"actions": actions, "rem": rem, "sim_error": float(s.metrics["sim_error"])}
    return out | {"gap": gap, "obs_scale": float(jnp.max(jnp.abs(s.obs)))}


@pytest.mark.slow
def test_cem_mpc_on_mjx_straight_vessel(isolated):
    """Executing the best candidate: finite actions in [-1, 1]; the kept state is the env's own
    step of that action (the candidate ran under vmap: float32 rounding apart); the tip
    advances toward the target (measured 17.2 -> 7.4 mm remaining in 4 steps with the refit
    mean; at most 3.3 mm of insertion per step)."""
    out = isolated(__file__, "mjx_straight", timeout=600)
    assert out["gap"] <= 1e-4 * max(out["obs_scale"], 1.0), out
    a = np.asarray(out["actions"])
    assert a.shape == (4, 2) and np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
    assert out["sim_error"] == 0.0
    assert out["rem"][-1] < out["rem"][0] - 5.0, out["rem"]


if __name__ == "__main__":
    print(json.dumps(globals()[sys.argv[1]]()))
