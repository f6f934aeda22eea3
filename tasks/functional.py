"""The functional env interface (MuJoCo Playground's MjxEnv shape) and the training wrappers.

A `FunctionalEnv` is a pair of pure functions, ``reset(rng) -> State`` and
``step(state, action) -> State``, so rollouts can be jitted, vmapped over envs and scanned.
``State.info`` always holds ``"truncation"`` (float32, 1.0 when the time limit ended the
episode without a terminal event) and ``"steps"`` (int32, steps taken in the episode);
``done`` is 1.0 when the episode ended for either reason. `advance_steps` does that
bookkeeping for an env. ``step`` must not read ``state.done`` (after an auto-reset it still
holds the finishing step's flag), and ``reset`` and ``step`` must return States of the same
structure, shapes and dtypes (they are a ``lax.scan`` carry): `check_env` verifies that.

Keys are raw ``uint32[2]`` keys (``jax.random.PRNGKey``) so that states serialise with
flax.serialization.

Wrappers, innermost first (`wrap_for_training` applies them in this order):

- `AutoResetWrapper`: when a step ends the episode, the returned state carries a fresh
  ``env.reset(key)`` (data, obs, info) drawn with a key kept in ``info["reset_rng"]``, so every
  episode draws a new (case, target); ``reward``, ``done``, ``metrics`` and
  ``info["truncation"]`` stay those of the finishing step, and ``info["final_obs"]`` is that
  step's observation (the s' to store in replay; equal to ``obs`` when not done).
- `EpisodeMetricsWrapper`: running return, length and metric sums per env; when an episode
  ends, ``info["episode"]`` holds its values (``return``, ``length``, ``metrics/<k>`` summed
  over the episode, ``final/<k>`` at its last step) and ``info["episode_done"]`` is 1.0.
- `VmapWrapper`: ``num_envs`` copies (reset splits the key; step is vmapped). Outermost: the
  two wrappers above are written for one env.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import jax
import jax.numpy as jnp
from flax import struct

from coronarybench.errors import InputError


@struct.dataclass
class State:
    """One env's (or a batch of envs') state; a frozen pytree."""

    data: Any  # backend state (mjx.Data, or a plain pytree for pure-JAX tasks)
    obs: jax.Array  # float32 (obs_size,)
    reward: jax.Array  # float32 ()
    done: jax.Array  # float32 (); 1.0 when the episode ended (terminal or truncated)
    metrics: dict[str, jax.Array] = struct.field(default_factory=dict)
    info: dict[str, Any] = struct.field(default_factory=dict)


@runtime_checkable
class FunctionalEnv(Protocol):
    """What training code needs from an env: sizes and two pure functions."""

    @property
    def observation_size(self) -> int: ...

    @property
    def action_size(self) -> int: ...

    def reset(self, rng: jax.Array) -> State: ...

    def step(self, state: State, action: jax.Array) -> State: ...


def advance_steps(
    info: dict[str, Any], terminal: jax.Array, max_steps: int
) -> tuple[jax.Array, dict[str, Any]]:
    """Count one step: (done, info with "steps" and "truncation" updated).

    Truncation is the time limit without a terminal event, so a learner bootstraps through it.
    """
    steps = info["steps"] + jnp.int32(1)
    terminal = jnp.asarray(terminal, jnp.float32)
    at_limit = (steps >= max_steps).astype(jnp.float32)
    truncation = at_limit * (1.0 - terminal)
    done = jnp.maximum(terminal, at_limit)
    return done, {**info, "steps": steps, "truncation": truncation}


def initial_info(**extra: Any) -> dict[str, Any]:
    """The info dict of a freshly reset episode (steps 0, truncation 0, plus `extra`)."""
    return {"steps": jnp.int32(0), "truncation": jnp.float32(0.0), **extra}


def select(flag: jax.Array, on_true: Any, on_false: Any) -> Any:
    """Leafwise ``where(flag, on_true, on_false)``; `flag` broadcasts over trailing axes."""

    def pick(a: jax.Array, b: jax.Array) -> jax.Array:
        f = jnp.reshape(flag, jnp.shape(flag) + (1,) * (jnp.ndim(a) - jnp.ndim(flag)))
        return jnp.where(f > 0, a, b)

    return jax.tree.map(pick, on_true, on_false)


class Wrapper:
    """Forwards sizes and unknown attributes to the wrapped env."""

    def __init__(self, env: FunctionalEnv) -> None:
        self.env = env

    @property
    def observation_size(self) -> int:
        return self.env.observation_size

    @property
    def action_size(self) -> int:
        return self.env.action_size

    @property
    def unwrapped(self) -> FunctionalEnv:
        return getattr(self.env, "unwrapped", self.env)

    def reset(self, rng: jax.Array) -> State:
        return self.env.reset(rng)

    def step(self, state: State, action: jax.Array) -> State:
        return self.env.step(state, action)

    def __getattr__(self, name: str) -> Any:
        if name == "env":  # not yet set (e.g. during unpickling)
            raise AttributeError(name)
        return getattr(self.env, name)


class VmapWrapper(Wrapper):
    """`num_envs` independent envs: leading axis num_envs on every State leaf."""

    def __init__(self, env: FunctionalEnv, num_envs: int) -> None:
        super().__init__(env)
        self.num_envs = int(num_envs)

    def reset(self, rng: jax.Array) -> State:
        return jax.vmap(self.env.reset)(jax.random.split(rng, self.num_envs))

    def step(self, state: State, action: jax.Array) -> State:
        return jax.vmap(self.env.step)(state, action)


class AutoResetWrapper(Wrapper):
    """Start a fresh episode (a new ``env.reset``) when one ends; one env (vmap it outside).

    The reset is computed on every step and selected with ``where`` (no branching under jit).
    """

    def reset(self, rng: jax.Array) -> State:
        rng, carry = jax.random.split(rng)
        state = self.env.reset(rng)
        info = {**state.info, "reset_rng": carry, "final_obs": state.obs}
        return state.replace(info=info)

    def step(self, state: State, action: jax.Array) -> State:
        carry, key = jax.random.split(state.info["reset_rng"])
        stepped = self.env.step(state, action)
        fresh = self.env.reset(key)
        done = stepped.done
        info = dict(stepped.info)
        # Keys of the inner env's info restart; keys that outer wrappers added pass through.
        for k, v in fresh.info.items():
            if k != "truncation":
                info[k] = select(done, v, stepped.info[k])
        info["reset_rng"] = carry
        info["final_obs"] = stepped.obs
        return stepped.replace(
            data=select(done, fresh.data, stepped.data),
            obs=select(done, fresh.obs, stepped.obs),
            info=info,
        )


class EpisodeMetricsWrapper(Wrapper):
    """Per-env episode return, length and metrics; finished episodes in ``info["episode"]``.

    Wrap it around `AutoResetWrapper` (it needs the finishing step's reward, done, metrics).
    """

    def _zeros(self, state: State) -> dict[str, jax.Array]:
        out = {"return": jnp.float32(0.0), "length": jnp.int32(0)}
        for k, v in state.metrics.items():
            out[f"metrics/{k}"] = jnp.zeros_like(v, jnp.float32)
            out[f"final/{k}"] = jnp.zeros_like(v, jnp.float32)
        return out

    def reset(self, rng: jax.Array) -> State:
        state = self.env.reset(rng)
        zeros = self._zeros(state)
        info = {
            **state.info,
            "episode_running": zeros,
            "episode": zeros,
            "episode_done": jnp.float32(0.0),
        }
        return state.replace(info=info)

    def step(self, state: State, action: jax.Array) -> State:
        stepped = self.env.step(state, action)
        run = dict(state.info["episode_running"])
        run["return"] = run["return"] + stepped.reward.astype(jnp.float32)
        run["length"] = run["length"] + jnp.int32(1)
        for k, v in stepped.metrics.items():
            run[f"metrics/{k}"] = run[f"metrics/{k}"] + v.astype(jnp.float32)
            run[f"final/{k}"] = v.astype(jnp.float32)
        done = stepped.done
        info = {
            **stepped.info,
            "episode": select(done, run, state.info["episode"]),
            "episode_running": select(done, self._zeros(stepped), run),
            "episode_done": done.astype(jnp.float32),
        }
        return stepped.replace(info=info)


def with_env_arrays(env: Any, fn: Callable[..., Any]) -> tuple[Callable[..., Any], Any]:
    """``(g, arrays)`` with ``g(arrays, *args) == fn(*args)``: the env's data as an argument.

    An env whose unwrapped object has ``bank`` and ``bound(bank)`` (CoronaryNavMjx: the padded
    arrays of every case) reads them from itself in reset/step. Jitted as a closure, they would
    be embedded in the program as constants: copied into the HLO (4 cases: 4.6 M chars) and
    folded by XLA, which made compile and run times grow with the case count. Jit `g` instead
    and pass `arrays`; within `g`'s trace the env reads the traced argument. Other envs:
    ``arrays`` is None and `g` ignores it.
    """
    base = getattr(env, "unwrapped", env)
    bound = getattr(base, "bound", None)
    if bound is None:
        return (lambda arrays, *args: fn(*args)), None

    def g(arrays: Any, *args: Any) -> Any:
        with bound(arrays):
            return fn(*args)

    return g, base.bank


def env_jit(env: Any, fn: Callable[..., Any], donate_argnums: int | tuple[int, ...] = ()):
    """``jax.jit(fn)`` for a function that runs `env`, its data passed as an argument
    (`with_env_arrays`); `donate_argnums` index `fn`'s arguments."""
    g, arrays = with_env_arrays(env, fn)
    donate = (donate_argnums,) if isinstance(donate_argnums, int) else tuple(donate_argnums)
    jitted = jax.jit(g, donate_argnums=tuple(i + 1 for i in donate))
    return lambda *args: jitted(arrays, *args)


def wrap_for_training(env: FunctionalEnv, num_envs: int) -> VmapWrapper:
    """``VmapWrapper(EpisodeMetricsWrapper(AutoResetWrapper(env)), num_envs)``."""
    return VmapWrapper(EpisodeMetricsWrapper(AutoResetWrapper(env)), num_envs)


def check_env(env: FunctionalEnv) -> None:
    """Raise InputError unless reset and step give States of one structure, shapes and dtypes.

    Uses ``jax.eval_shape`` (nothing is computed); also checks obs against observation_size
    and the required info keys.
    """
    name = type(getattr(env, "unwrapped", env)).__name__
    s0 = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
    action = jax.ShapeDtypeStruct((env.action_size,), jnp.float32)
    s1 = jax.eval_shape(env.step, s0, action)
    if s0.obs.shape != (env.observation_size,) or s0.obs.dtype != jnp.float32:
        raise InputError(
            name, f"obs is {s0.obs.dtype}{s0.obs.shape}, not float32 ({env.observation_size},)"
        )
    for key, dtype in (("truncation", jnp.float32), ("steps", jnp.int32)):
        if key not in s0.info or s0.info[key].dtype != dtype or s0.info[key].shape != ():
            raise InputError(name, f'info["{key}"] must be a {dtype.__name__} scalar')
    a = jax.tree_util.tree_flatten_with_path(s0)[0]
    b = jax.tree_util.tree_flatten_with_path(s1)[0]
    if [p for p, _ in a] != [p for p, _ in b]:
        only = {jax.tree_util.keystr(p) for p, _ in a} ^ {jax.tree_util.keystr(p) for p, _ in b}
        raise InputError(name, f"reset and step States differ in structure: {sorted(only)}")
    for (path, x), (_, y) in zip(a, b, strict=True):
        if x.shape != y.shape or x.dtype != y.dtype:
            where = jax.tree_util.keystr(path)
            raise InputError(
                name, f"{where}: reset gives {x.dtype}{x.shape}, step {y.dtype}{y.shape}"
            )


def observation_size_of(env: FunctionalEnv) -> int:
    """The observation length of an env, from ``jax.eval_shape`` of its reset (no compute)."""
    shape = jax.eval_shape(env.reset, jax.random.PRNGKey(0)).obs.shape
    return int(shape[-1])
