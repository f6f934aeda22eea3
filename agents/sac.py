"""Soft Actor-Critic (Haarnoja et al. 2018) with a learned temperature, in flax.linen + optax.

`SAC(obs_size, action_size, config)` holds the networks and optimisers (static); all that
changes lives in the `SACState` pytree, so ``update(state, batch)`` and
``act(params, obs, key, deterministic)`` are pure and jitted. Target entropy: -action_size.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from coronarybench.agents.common import ActorCritic, LearnerConfig, apply_grads, td_target
from coronarybench.agents.networks import GaussianPolicy, polyak, tanh_gaussian_sample
from coronarybench.agents.replay import Transition


@dataclass(frozen=True)
class SACConfig(LearnerConfig):
    """SAC hyper-parameters."""

    hidden: tuple[int, ...] = (256, 256)  # actor and critic MLP widths
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    alpha_lr: float = 3e-4
    gamma: float = 0.99  # discount
    tau: float = 0.005  # Polyak rate of the target critic
    # Initial temperature. 1.0 (the paper) lets the entropy bonus swamp rewards of ~0.1-1 per
    # step and rewards avoiding termination; 0.1 suits CoronaryNav's and PointReach's scales.
    init_alpha: float = 0.1
    target_entropy: float | None = None  # None: -action_size
    reward_scale: float = 1.0
    batch_size: int = 256


def default_config(**overrides: Any) -> SACConfig:
    """The SAC defaults (Haarnoja et al. 2018; 3e-4 learning rates, initial temperature 0.1)."""
    return replace(SACConfig(), **overrides)


@struct.dataclass
class SACState:
    """Everything an SAC update reads and writes."""

    actor_params: Any
    critic_params: Any
    target_critic_params: Any
    log_alpha: jax.Array  # float32 ()
    actor_opt: Any
    critic_opt: Any
    alpha_opt: Any
    rng: jax.Array  # uint32 (2,)
    step: jax.Array  # int32 (); updates done


class SAC(ActorCritic):
    """SAC learner: `init(key)`, jitted `update(state, batch)` and `act(params, obs, key, det)`."""

    name = "sac"

    def __init__(self, obs_size: int, action_size: int, config: SACConfig | None = None) -> None:
        cfg = config or default_config()
        super().__init__(obs_size, action_size, cfg, GaussianPolicy(cfg.hidden, int(action_size)))
        self.alpha_tx = optax.adam(cfg.alpha_lr)
        te = cfg.target_entropy
        self.target_entropy = float(-self.action_size if te is None else te)

    def _init(self, key: jax.Array) -> SACState:
        actor_params, critic_params, k_rng = self.init_params(key)
        log_alpha = jnp.log(jnp.float32(self.config.init_alpha))
        return SACState(
            actor_params=actor_params,
            critic_params=critic_params,
            target_critic_params=critic_params,
            log_alpha=log_alpha,
            actor_opt=self.actor_tx.init(actor_params),
            critic_opt=self.critic_tx.init(critic_params),
            alpha_opt=self.alpha_tx.init(log_alpha),
            rng=k_rng,
            step=jnp.int32(0),
        )

    def _act(self, params: Any, obs: jax.Array, key: jax.Array, deterministic: bool) -> jax.Array:
        mean, log_std = self.actor.apply(params, obs)
        if deterministic:
            return jnp.tanh(mean)
        return tanh_gaussian_sample(mean, log_std, key)[0]

    def _pi(self, params: Any, obs: jax.Array, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        return tanh_gaussian_sample(*self.actor.apply(params, obs), key)

    def _update(self, s: SACState, batch: Transition) -> tuple[SACState, dict[str, jax.Array]]:
        cfg = self.config
        rng, k_next, k_pi = jax.random.split(s.rng, 3)
        alpha = jnp.exp(s.log_alpha)

        # Critic: soft Bellman target with the min of the twin target Qs.
        next_a, next_logp = self._pi(s.actor_params, batch.next_obs, k_next)
        next_q = self.min_q(s.target_critic_params, batch.next_obs, next_a)
        target = td_target(batch, next_q - alpha * next_logp, cfg.gamma, cfg.reward_scale)
        critic_params, critic_opt, c_loss, q = self.critic_step(s, batch, target)

        # Actor: maximise min Q - alpha log pi through the reparameterised sample.
        def actor_loss(ap):
            a, logp = self._pi(ap, batch.obs, k_pi)
            return jnp.mean(alpha * logp - self.min_q(critic_params, batch.obs, a)), logp

        (a_loss, logp), a_grad = jax.value_and_grad(actor_loss, has_aux=True)(s.actor_params)
        actor_params, actor_opt = apply_grads(self.actor_tx, a_grad, s.actor_opt, s.actor_params)

        # Temperature: drive the policy entropy toward the target entropy.
        def alpha_loss(la):
            return -jnp.mean(jnp.exp(la) * jax.lax.stop_gradient(logp + self.target_entropy))

        al_loss, al_grad = jax.value_and_grad(alpha_loss)(s.log_alpha)
        log_alpha, alpha_opt = apply_grads(self.alpha_tx, al_grad, s.alpha_opt, s.log_alpha)

        new = SACState(
            actor_params=actor_params,
            critic_params=critic_params,
            target_critic_params=polyak(s.target_critic_params, critic_params, cfg.tau),
            log_alpha=log_alpha,
            actor_opt=actor_opt,
            critic_opt=critic_opt,
            alpha_opt=alpha_opt,
            rng=rng,
            step=s.step + 1,
        )
        metrics = {
            "critic_loss": c_loss,
            "actor_loss": a_loss,
            "alpha_loss": al_loss,
            "alpha": alpha,
            "entropy": -jnp.mean(logp),
            "q": jnp.mean(q),
        }
        return new, metrics
