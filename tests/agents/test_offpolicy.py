"""SAC and TD3: act and update contracts (shared cases), each one's own rules, and both learn
PointReach (easy)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.scipy.stats import norm

from coronarybench.agents import sac, td3
from coronarybench.agents.networks import tanh_gaussian_sample
from coronarybench.agents.replay import Transition
from coronarybench.agents.train import TrainConfig, make_evaluator, train
from coronarybench.tasks.point_reach import PointReach

LEARNERS = {"sac": (sac.SAC, sac.default_config), "td3": (td3.TD3, td3.default_config)}
ALGOS = sorted(LEARNERS)


def _learner(algo: str, obs: int = 4, act: int = 2, **overrides):
    cls, default_config = LEARNERS[algo]
    return cls(obs, act, default_config(**overrides))


def _batch(key, n=32, obs=4, act=2) -> Transition:
    k = jax.random.split(key, 4)
    return Transition(
        obs=jax.random.normal(k[0], (n, obs)),
        action=jax.random.uniform(k[1], (n, act), minval=-1, maxval=1),
        reward=jax.random.normal(k[2], (n,)),
        next_obs=jax.random.normal(k[3], (n, obs)),
        done=jnp.zeros(n).at[0].set(1.0),
        truncation=jnp.zeros(n),
    )


def _kernel(params):
    return params["params"]["MLP_0"]["Dense_0"]["kernel"]


# ----------------------------------------------------------------------------- shared cases
@pytest.mark.parametrize("algo", ALGOS)
def test_act_shapes_bounds_and_determinism(algo):
    learner = _learner(algo, hidden=(32, 32), batch_size=32)
    s = learner.init(jax.random.PRNGKey(0))
    obs = jnp.ones((5, 4))
    a_det = learner.act(s.actor_params, obs, jax.random.PRNGKey(1), deterministic=True)
    a_sto = learner.act(s.actor_params, obs, jax.random.PRNGKey(1), deterministic=False)
    assert a_det.shape == a_sto.shape == (5, 2) and np.all(np.abs(a_sto) <= 1)
    assert np.all(np.abs(a_det) <= 1)
    assert not np.allclose(a_det, a_sto)
    np.testing.assert_array_equal(
        a_det, learner.act(s.actor_params, obs, jax.random.PRNGKey(9), deterministic=True)
    )


@pytest.mark.parametrize("algo", ALGOS)
def test_update_moves_critic_and_polyak_target(algo):
    """After the first update that moves the targets (TD3: the `policy_delay`-th), the target
    critic sits tau of the way to the updated critic."""
    learner = _learner(algo, hidden=(32, 32), batch_size=32)
    delay = getattr(learner.config, "policy_delay", 1)
    s = learner.init(jax.random.PRNGKey(0))
    for i in range(delay):
        prev = s
        s, m = learner.update(s, _batch(jax.random.PRNGKey(2 + i)))
    assert {"critic_loss", "actor_loss", "q"} <= set(m)
    assert all(np.isfinite(float(v)) for v in m.values())
    assert int(s.step) == delay
    tau = learner.config.tau
    expected = (1 - tau) * _kernel(prev.target_critic_params) + tau * _kernel(s.critic_params)
    np.testing.assert_allclose(_kernel(s.target_critic_params), expected, rtol=1e-6, atol=1e-7)
    assert not np.allclose(_kernel(s.critic_params), _kernel(prev.critic_params))


@pytest.mark.parametrize("algo", ALGOS)
def test_learns_point_reach_easy(algo):
    env = PointReach(easy=True)
    learner = _learner(algo, env.observation_size, env.action_size, hidden=(64, 64), batch_size=128)
    cfg = TrainConfig(
        total_env_steps=6144, num_envs=16, chunk_steps=4, updates_per_chunk=16,
        warmup_steps=1024, replay_capacity=20_000, log_every=2048, eval_every=0,
        eval_episodes=64, seed=0,
    )  # fmt: skip
    result = train(env, learner, cfg)
    rnd = lambda p, o, k: jax.random.uniform(k, (*o.shape[:-1], 2), minval=-1, maxval=1)  # noqa: E731
    random = make_evaluator(env, rnd, 64, env.config.max_steps)(None, jax.random.PRNGKey(5))
    assert result.n_traces == 1 and result.env_steps == 6144
    assert result.eval["success"] >= max(0.8, float(random["success"]) + 0.4), result.eval
    assert result.eval["return"] > float(random["return"]) + 2.0
    rows = result.history
    assert rows[-1]["episode_return"] > rows[0]["episode_return"] + 1.0
    assert result.env_steps_per_s > 0 and result.updates_per_s > 0


# ----------------------------------------------------------------------------- SAC only
def test_tanh_gaussian_log_prob_matches_density():
    mean, log_std = jnp.array([[0.3, -1.0]]), jnp.array([[-0.5, 0.2]])
    a, logp = tanh_gaussian_sample(mean, log_std, jax.random.PRNGKey(0))
    u = jnp.arctanh(a)
    direct = norm.logpdf(u, mean, jnp.exp(log_std)) - jnp.log(1 - a**2)
    np.testing.assert_allclose(logp, direct.sum(-1), rtol=1e-4, atol=1e-4)
    assert np.all(np.abs(a) < 1)


def test_sac_temperature_update():
    agent = _learner("sac", hidden=(32, 32), batch_size=32)
    s = agent.init(jax.random.PRNGKey(0))
    s1, m = agent.update(s, _batch(jax.random.PRNGKey(2)))
    assert {"alpha", "alpha_loss", "entropy"} <= set(m)
    assert float(s1.log_alpha) != float(s.log_alpha)
    assert agent.target_entropy == -2.0


# ----------------------------------------------------------------------------- TD3 only
def test_td3_delayed_actor_and_target_updates():
    agent = _learner("td3", hidden=(32, 32), batch_size=32, policy_delay=2)
    s0 = agent.init(jax.random.PRNGKey(0))
    s1, m1 = agent.update(s0, _batch(jax.random.PRNGKey(1)))
    # Critic step only: actor and both targets unchanged, actor loss not computed.
    assert not np.allclose(_kernel(s1.critic_params), _kernel(s0.critic_params))
    np.testing.assert_array_equal(_kernel(s1.actor_params), _kernel(s0.actor_params))
    np.testing.assert_array_equal(_kernel(s1.target_critic_params), _kernel(s0.critic_params))
    assert np.isnan(float(m1["actor_loss"])) and np.isfinite(float(m1["critic_loss"]))
    s2, m2 = agent.update(s1, _batch(jax.random.PRNGKey(2)))
    assert not np.allclose(_kernel(s2.actor_params), _kernel(s1.actor_params))
    assert np.isfinite(float(m2["actor_loss"])) and int(s2.step) == 2
    tau = agent.config.tau
    expected = (1 - tau) * _kernel(s1.target_actor_params) + tau * _kernel(s2.actor_params)
    np.testing.assert_allclose(_kernel(s2.target_actor_params), expected, rtol=1e-6, atol=1e-7)


def test_td3_act_noise_and_bounds():
    agent = _learner("td3", hidden=(32, 32), exploration_noise=0.3)
    s = agent.init(jax.random.PRNGKey(0))
    obs = jnp.ones((2000, 4))
    det = agent.act(s.actor_params, obs, jax.random.PRNGKey(1), deterministic=True)
    sto = agent.act(s.actor_params, obs, jax.random.PRNGKey(1), deterministic=False)
    assert det.shape == (2000, 2) and np.all(np.abs(sto) <= 1)
    noise = np.asarray(sto - det)
    assert 0.2 < noise.std() < 0.35  # ~0.3 (less where clipping at +-1 bites)
