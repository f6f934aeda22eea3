"""Functional env wrappers: vmap shapes, fresh auto-reset, episode metrics, step bookkeeping."""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from coronarybench.errors import InputError
from coronarybench.tasks.functional import (
    AutoResetWrapper,
    FunctionalEnv,
    State,
    VmapWrapper,
    advance_steps,
    check_env,
    env_jit,
    initial_info,
    observation_size_of,
    with_env_arrays,
    wrap_for_training,
)


class Counter:
    """obs = [t, goal]; reward = t + 1 after the step; terminal at t == term, truncated at limit."""

    observation_size = 2
    action_size = 2

    def __init__(self, term: int = 3, max_steps: int = 10) -> None:
        self.term, self.max_steps = term, max_steps

    def reset(self, rng: jax.Array) -> State:
        goal = jax.random.uniform(rng, (), jnp.float32)
        t = jnp.float32(0.0)
        return State(
            data={"t": t, "goal": goal},
            obs=jnp.stack([t, goal]),
            reward=jnp.float32(0.0),
            done=jnp.float32(0.0),
            metrics={"t": t},
            info=initial_info(),
        )

    def step(self, state: State, action: jax.Array) -> State:
        t = state.data["t"] + 1.0
        done, info = advance_steps(state.info, t >= self.term, self.max_steps)
        return state.replace(
            data={**state.data, "t": t},
            obs=jnp.stack([t, state.data["goal"]]),
            reward=t,
            done=done,
            metrics={"t": t},
            info=info,
        )


def test_protocol_and_sizes():
    env = Counter()
    assert isinstance(env, FunctionalEnv)
    wrapped = wrap_for_training(env, 3)
    assert isinstance(wrapped, FunctionalEnv)
    assert wrapped.observation_size == 2 and wrapped.action_size == 2
    assert observation_size_of(env) == 2 and wrapped.unwrapped is env


def test_check_env_catches_reset_step_mismatch():
    check_env(Counter())
    check_env(wrap_for_training(Counter(), 1).env)  # the wrapped single env

    class Drifting(Counter):
        def step(self, state, action):
            out = super().step(state, action)
            return out.replace(metrics={"t": out.metrics["t"], "extra": jnp.float32(0)})

    class Weak(Counter):
        def step(self, state, action):
            out = super().step(state, action)
            return out.replace(reward=out.reward.astype(jnp.float16))

    with pytest.raises(InputError, match="structure"):
        check_env(Drifting())
    with pytest.raises(InputError, match="reward"):
        check_env(Weak())


def test_advance_steps_terminal_vs_truncation():
    info = initial_info()
    info = {**info, "steps": jnp.int32(9)}
    done, out = advance_steps(info, jnp.bool_(False), 10)
    assert float(done) == 1.0 and float(out["truncation"]) == 1.0 and int(out["steps"]) == 10
    done, out = advance_steps(info, jnp.bool_(True), 10)
    assert float(done) == 1.0 and float(out["truncation"]) == 0.0
    done, out = advance_steps(initial_info(), jnp.bool_(False), 10)
    assert float(done) == 0.0 and out["steps"].dtype == jnp.int32


def test_vmap_jit_shapes():
    env = VmapWrapper(Counter(), 4)
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    assert state.obs.shape == (4, 2) and state.reward.shape == (4,)
    assert len(np.unique(np.asarray(state.data["goal"]))) == 4  # independent keys
    state = jax.jit(env.step)(state, jnp.zeros((4, 2)))
    assert state.obs.shape == (4, 2) and state.done.dtype == jnp.float32
    assert state.info["steps"].shape == (4,)


def test_auto_reset_draws_fresh_and_keeps_final_reward_done():
    env = AutoResetWrapper(Counter(term=3))
    step = jax.jit(env.step)
    s = env.reset(jax.random.PRNGKey(1))
    goals, dones, rewards = [float(s.data["goal"])], [], []
    for _ in range(9):
        prev_obs = s.obs
        s = step(s, jnp.zeros(2))
        dones.append(float(s.done))
        rewards.append(float(s.reward))
        if s.done:
            # The finishing step's reward and done stay; obs is the new episode's first obs.
            assert float(s.reward) == 3.0
            assert float(s.obs[0]) == 0.0 and int(s.info["steps"]) == 0
            assert float(s.info["final_obs"][0]) == 3.0
            assert float(s.info["final_obs"][1]) == float(prev_obs[1])
            goals.append(float(s.data["goal"]))
        else:
            np.testing.assert_array_equal(s.info["final_obs"], s.obs)
    assert dones == [0, 0, 1] * 3 and rewards == [1, 2, 3] * 3
    assert len(set(goals)) == 4  # every episode drew a fresh reset, not a cached first state


def test_auto_reset_keeps_truncation_flag():
    env = AutoResetWrapper(Counter(term=100, max_steps=2))
    s = env.reset(jax.random.PRNGKey(0))
    s = env.step(s, jnp.zeros(2))
    assert float(s.info["truncation"]) == 0.0
    s = env.step(s, jnp.zeros(2))
    assert float(s.done) == 1.0 and float(s.info["truncation"]) == 1.0
    assert int(s.info["steps"]) == 0


def test_episode_metrics_batched_under_scan():
    env = wrap_for_training(Counter(term=3), 2)
    s = env.reset(jax.random.PRNGKey(0))

    def body(s, _):
        s = env.step(s, jnp.zeros((2, 2)))
        return s, (s.info["episode_done"], s.info["episode"])

    s, (done, ep) = jax.jit(lambda s: jax.lax.scan(body, s, None, length=7))(s)
    assert done.shape == (7, 2)
    np.testing.assert_array_equal(done[:, 0], [0, 0, 1, 0, 0, 1, 0])
    # Episode values appear once the episode ends and hold until the next one ends.
    np.testing.assert_allclose(ep["return"][:, 0], [0, 0, 6, 6, 6, 6, 6])
    np.testing.assert_array_equal(ep["length"][:, 0], [0, 0, 3, 3, 3, 3, 3])
    np.testing.assert_allclose(ep["metrics/t"][2], [6, 6])
    np.testing.assert_allclose(ep["final/t"][2], [3, 3])
    np.testing.assert_allclose(s.info["episode_running"]["return"], [1, 1])


class Banked:
    """An env-like object with a data bank read in its functions (as CoronaryNavMjx)."""

    def __init__(self) -> None:
        self.bank = {"table": jnp.arange(1000, dtype=jnp.float32)}

    @property
    def unwrapped(self):
        return self

    def bound(self, bank):
        import contextlib

        @contextlib.contextmanager
        def swap():
            saved, self.bank = self.bank, bank
            try:
                yield
            finally:
                self.bank = saved

        return swap()

    def lookup(self, x: jax.Array, i: jax.Array) -> jax.Array:
        return x + self.bank["table"][i]


def test_env_jit_passes_the_bank_as_an_argument():
    env = Banked()
    g, arrays = with_env_arrays(env, env.lookup)
    x, i = jnp.ones(3, jnp.float32), jnp.int32(7)
    const = re.compile(r"stablehlo.constant dense<[^>]*> : tensor<1000xf32>")

    def main_args(text: str) -> str:
        return next(line for line in text.splitlines() if "func.func public @main" in line)

    text = jax.jit(g).lower(arrays, x, i).as_text()
    assert "tensor<1000xf32>" in main_args(text) and not const.search(text)
    closure = jax.jit(env.lookup).lower(x, i).as_text()  # the closure embeds the bank
    assert "tensor<1000xf32>" not in main_args(closure) and const.search(closure)
    np.testing.assert_array_equal(env_jit(env, env.lookup)(x, i), x + 7.0)
    assert env.bank is arrays  # restored after the trace


def test_env_jit_donates_the_named_argument():
    env = Banked()
    x = jnp.ones(3, jnp.float32)
    out = env_jit(env, env.lookup, donate_argnums=0)(x, jnp.int32(2))
    np.testing.assert_array_equal(out, np.full(3, 3.0))
    assert x.is_deleted()  # fn's argument 0, not the bank in front of it
    assert not env.bank["table"].is_deleted()
    y = jnp.ones(3, jnp.float32)
    env_jit(env, env.lookup)(y, jnp.int32(2))
    assert not y.is_deleted()


def test_env_jit_plain_for_envs_without_a_bank():
    g, arrays = with_env_arrays(Counter(), lambda a: a * 2)
    assert arrays is None and float(g(None, jnp.float32(3.0))) == 6.0
