"""TD3 (Fujimoto et al. 2018): twin critics, target policy smoothing, delayed actor updates.

`TD3(obs_size, action_size, config)` holds the networks and optimisers (static); everything
that changes lives in the `TD3State` pytree, so ``update(state, batch)`` and
``act(params, obs, key, deterministic)`` are pure and jitted.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from coronarybench.agents.common import ActorCritic, LearnerConfig, apply_grads, td_target
from coronarybench.agents.networks import DeterministicPolicy, polyak
from coronarybench.agents.replay import Transition


@dataclass(frozen=True)
class TD3Config(LearnerConfig):
    """TD3 hyper-parameters (actions in [-1, 1])."""

    hidden: tuple[int, ...] = (256, 256)  # actor and critic MLP widths
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    gamma: float = 0.99  # discount
    tau: float = 0.005  # Polyak rate of both target networks
    policy_noise: float = 0.2  # std of the target-policy smoothing noise
    noise_clip: float = 0.5  # that noise is clipped to +-noise_clip
    policy_delay: int = 2  # actor and target updates every policy_delay critic updates
    exploration_noise: float = 0.1  # std of the Gaussian noise of stochastic `act`
    reward_scale: float = 1.0
    batch_size: int = 256


def default_config(**overrides: Any) -> TD3Config:
    """The TD3 paper's defaults (3e-4 learning rates as in CleanRL)."""
    return replace(TD3Config(), **overrides)


@struct.dataclass
class TD3State:
    """Everything a TD3 update reads and writes."""

    actor_params: Any
    critic_params: Any
    target_actor_params: Any
    target_critic_params: Any
    actor_opt: Any
    critic_opt: Any
    rng: jax.Array  # uint32 (2,)
    step: jax.Array  # int32 (); critic updates done


class TD3(ActorCritic):
    """TD3 learner: `init(key)`, jitted `update(state, batch)` and `act(params, obs, key, det)`."""

    name = "td3"

    def __init__(self, obs_size: int, action_size: int, config: TD3Config | None = None) -> None:
        cfg = config or default_config()
        actor = DeterministicPolicy(cfg.hidden, int(action_size))
        super().__init__(obs_size, action_size, cfg, actor)

    def _init(self, key: jax.Array) -> TD3State:
        actor_params, critic_params, k_rng = self.init_params(key)
        return TD3State(
            actor_params=actor_params,
            critic_params=critic_params,
            target_actor_params=actor_params,
            target_critic_params=critic_params,
            actor_opt=self.actor_tx.init(actor_params),
            critic_opt=self.critic_tx.init(critic_params),
            rng=k_rng,
            step=jnp.int32(0),
        )

    def _act(self, params: Any, obs: jax.Array, key: jax.Array, deterministic: bool) -> jax.Array:
        a = self.actor.apply(params, obs)
        if deterministic:
            return a
        noise = self.config.exploration_noise * jax.random.normal(key, a.shape, a.dtype)
        return jnp.clip(a + noise, -1.0, 1.0)

    def _update(self, s: TD3State, batch: Transition) -> tuple[TD3State, dict[str, jax.Array]]:
        cfg = self.config
        rng, k_noise = jax.random.split(s.rng)

        # Critic: target policy smoothing (clipped noise on the target action), min of twin Qs.
        noise = cfg.policy_noise * jax.random.normal(k_noise, batch.action.shape)
        noise = jnp.clip(noise, -cfg.noise_clip, cfg.noise_clip)
        next_a = self.actor.apply(s.target_actor_params, batch.next_obs)
        next_a = jnp.clip(next_a + noise, -1.0, 1.0)
        next_q = self.min_q(s.target_critic_params, batch.next_obs, next_a)
        target = td_target(batch, next_q, cfg.gamma, cfg.reward_scale)
        critic_params, critic_opt, c_loss, q = self.critic_step(s, batch, target)

        # Delayed actor step (maximise Q1 of the deterministic action) and target updates.
        def actor_loss(ap):
            a = self.actor.apply(ap, batch.obs)
            return -jnp.mean(self.critic.apply(critic_params, batch.obs, a)[0])

        def actor_step(_):
            a_loss, a_grad = jax.value_and_grad(actor_loss)(s.actor_params)
            actor_params, actor_opt = apply_grads(
                self.actor_tx, a_grad, s.actor_opt, s.actor_params
            )
            targets = (
                polyak(s.target_actor_params, actor_params, cfg.tau),
                polyak(s.target_critic_params, critic_params, cfg.tau),
            )
            return actor_params, actor_opt, targets, a_loss

        def skip(_):
            targets = (s.target_actor_params, s.target_critic_params)
            return s.actor_params, s.actor_opt, targets, jnp.float32(jnp.nan)

        delayed = (s.step + 1) % cfg.policy_delay == 0
        actor_params, actor_opt, targets, a_loss = jax.lax.cond(delayed, actor_step, skip, None)

        new = TD3State(
            actor_params=actor_params,
            critic_params=critic_params,
            target_actor_params=targets[0],
            target_critic_params=targets[1],
            actor_opt=actor_opt,
            critic_opt=critic_opt,
            rng=rng,
            step=s.step + 1,
        )
        return new, {"critic_loss": c_loss, "actor_loss": a_loss, "q": jnp.mean(q)}
