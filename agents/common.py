"""What SAC and TD3 share: an actor and a twin-Q critic with Adam, the TD target, the steps.

`ActorCritic` is the static shell of both learners (sizes, networks, optimisers, the jitted
``init`` / ``update`` / ``act`` and the critic update); each algorithm adds its own state
pytree, actor update and exploration.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax

from coronarybench.agents.networks import TwinQ
from coronarybench.agents.replay import Transition


class LearnerConfig:
    """Base of the learner configs (frozen dataclasses): `to_dict` for checkpoints and files."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def td_target(batch: Transition, next_value: jax.Array, gamma: float, scale: float) -> jax.Array:
    """Bellman target scale·r + gamma (1 - done) V(s').

    No bootstrap on terminal steps; truncated ones bootstrap (batch.done is the terminal flag
    only).
    """
    return scale * batch.reward + gamma * (1.0 - batch.done) * next_value


def apply_grads(
    tx: optax.GradientTransformation, grads: Any, opt_state: Any, params: Any
) -> tuple[Any, Any]:
    """One optimiser step: (new params, new optimiser state)."""
    updates, opt_state = tx.update(grads, opt_state)
    return optax.apply_updates(params, updates), opt_state


class ActorCritic:
    """An actor and a `TwinQ` critic of widths ``config.hidden``, each with its Adam.

    Subclasses define the pure ``_init(key)``, ``_update(state, batch)`` and
    ``_act(params, obs, key, deterministic)``; their states hold ``actor_params``,
    ``critic_params`` and ``critic_opt``.
    """

    name: str

    def __init__(self, obs_size: int, action_size: int, config: Any, actor: nn.Module) -> None:
        self.config = config
        self.obs_size, self.action_size = int(obs_size), int(action_size)
        self.actor = actor
        self.critic = TwinQ(config.hidden)
        self.actor_tx = optax.adam(config.actor_lr)
        self.critic_tx = optax.adam(config.critic_lr)
        self.init = jax.jit(self._init)
        self.update = jax.jit(self._update)
        self.act = jax.jit(self._act, static_argnames="deterministic")

    def _init(self, key: jax.Array) -> Any:
        raise NotImplementedError

    def _update(self, state: Any, batch: Transition) -> tuple[Any, dict[str, jax.Array]]:
        raise NotImplementedError

    def _act(self, params: Any, obs: jax.Array, key: jax.Array, deterministic: bool) -> jax.Array:
        raise NotImplementedError

    def init_params(self, key: jax.Array) -> tuple[Any, Any, jax.Array]:
        """Fresh (actor params, critic params, rng key of the learner state)."""
        k_actor, k_critic, k_rng = jax.random.split(key, 3)
        obs = jnp.zeros((1, self.obs_size), jnp.float32)
        act = jnp.zeros((1, self.action_size), jnp.float32)
        return self.actor.init(k_actor, obs), self.critic.init(k_critic, obs, act), k_rng

    def policy_params(self, state: Any) -> Any:
        """The parameters `act` needs."""
        return state.actor_params

    def min_q(self, critic_params: Any, obs: jax.Array, action: jax.Array) -> jax.Array:
        """The smaller of the twin Qs (clipped double Q), shape (*batch,)."""
        return self.critic.apply(critic_params, obs, action).min(0)

    def critic_step(
        self, state: Any, batch: Transition, target: jax.Array
    ) -> tuple[Any, Any, jax.Array, jax.Array]:
        """One critic step on the mean squared error to `target` (held fixed) of both heads.

        Returns (critic params, critic optimiser state, loss, Q of the batch (2, *batch)).
        """

        def loss(cp):
            q = self.critic.apply(cp, batch.obs, batch.action)
            return jnp.mean((q - jax.lax.stop_gradient(target)) ** 2), q

        (c_loss, q), grads = jax.value_and_grad(loss, has_aux=True)(state.critic_params)
        params, opt = apply_grads(self.critic_tx, grads, state.critic_opt, state.critic_params)
        return params, opt, c_loss, q
