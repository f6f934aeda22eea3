"""Training loop: a killed run resumed from its checkpoint equals an uninterrupted run; logs."""

from __future__ import annotations

import csv
import dataclasses

import jax
import numpy as np
import pytest

from coronarybench.agents import Agent
from coronarybench.agents.learned import LearnedAgent, SACAgent, TD3Agent
from coronarybench.agents.td3 import TD3, default_config
from coronarybench.agents.train import TrainConfig, read_checkpoint, train
from coronarybench.errors import InputError
from coronarybench.tasks.point_reach import PointReach

ENV = PointReach(easy=True)
TD3_TINY = TD3(
    ENV.observation_size, ENV.action_size, default_config(hidden=(16, 16), batch_size=16)
)
CFG = TrainConfig(
    total_env_steps=96, num_envs=4, chunk_steps=2, updates_per_chunk=3, warmup_steps=16,
    replay_capacity=40, log_every=16, eval_every=32, eval_episodes=4, checkpoint_every=32,
    seed=3,
)  # fmt: skip


class Killed(Exception):
    pass


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def _assert_same_tree(a, b):
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_resume_after_kill_matches_uninterrupted(tmp_path):
    full = train(ENV, TD3_TINY, CFG, log_dir=tmp_path / "full")
    assert full.env_steps == 96 and full.updates == (12 - 2) * 3 and full.n_traces == 1

    def kill_at_48(row):
        if row["env_steps"] == 48:
            raise Killed

    with pytest.raises(Killed):  # killed after the row at 48; the last checkpoint is at 32
        train(ENV, TD3_TINY, CFG, log_dir=tmp_path / "run", progress_fn=kill_at_48)
    assert [r["env_steps"] for r in _rows(tmp_path / "run/log.csv")] == ["16", "32", "48"]
    assert read_checkpoint(tmp_path / "run/checkpoint.msgpack")["counters"]["env_steps"] == 32

    resumed = train(ENV, TD3_TINY, CFG, log_dir=tmp_path / "run", resume=True)
    assert resumed.env_steps == 96 and resumed.updates == full.updates
    assert resumed.n_traces == 0  # the compiled iteration is reused within a process
    _assert_same_tree(resumed.learner_state, full.learner_state)
    # Everything else saved matches too: replay contents and pointer, env state, rng, counters.
    a = read_checkpoint(tmp_path / "full/checkpoint.msgpack")
    b = read_checkpoint(tmp_path / "run/checkpoint.msgpack")
    assert a["counters"] == b["counters"] and a["meta"] == b["meta"]
    _assert_same_tree(a["leaves"], b["leaves"])
    assert resumed.eval == full.eval
    assert not list((tmp_path / "run").glob("*.tmp"))

    rows, rows_full = _rows(tmp_path / "run/log.csv"), _rows(tmp_path / "full/log.csv")
    assert [r["env_steps"] for r in rows] == [str(16 * i) for i in range(1, 7)]
    cols = {"env_steps", "updates", "episode_return", "success", "critic_loss", "actor_loss"}
    assert cols | {"env_steps_per_s", "updates_per_s", "eval_success"} <= set(rows[0])
    for r, f in zip(rows, rows_full, strict=True):  # same learning curve (timings aside)
        assert r["critic_loss"] == f["critic_loss"] and r["episode_return"] == f["episode_return"]
    assert rows[0]["critic_loss"] == "nan" and rows[-1]["critic_loss"] != "nan"  # warm-up: none
    assert rows[1]["eval_success"] != "nan" and rows[2]["eval_success"] == "nan"


def test_wall_budget_stops_early_and_resumes(tmp_path):
    """max_wall_s ends the run after the first iteration past the budget, with the final log,
    eval and checkpoint; resuming without the budget finishes it as an uninterrupted run."""
    full = train(ENV, TD3_TINY, CFG, log_dir=tmp_path / "full")
    short = dataclasses.replace(CFG, max_wall_s=1e-9)
    cut = train(ENV, TD3_TINY, short, log_dir=tmp_path)
    assert cut.env_steps == 8 and cut.updates == 0 and cut.eval  # one iteration (4 envs x 2)
    assert read_checkpoint(tmp_path / "checkpoint.msgpack")["counters"]["env_steps"] == 8
    assert [r["env_steps"] for r in _rows(tmp_path / "log.csv")] == ["8"]
    resumed = train(ENV, TD3_TINY, CFG, log_dir=tmp_path, resume=True)
    assert resumed.env_steps == 96
    _assert_same_tree(resumed.learner_state, full.learner_state)


def test_no_eval_episodes_skips_the_evaluation(tmp_path):
    """eval_episodes=0: no evaluator is built (one MJX program fewer), rows carry NaN evals."""
    cfg = dataclasses.replace(CFG, total_env_steps=32, eval_episodes=0)
    result = train(ENV, TD3_TINY, cfg, log_dir=tmp_path)
    assert result.env_steps == 32 and result.eval == {}
    rows = _rows(tmp_path / "log.csv")
    assert rows and all(r["eval_success"] == "nan" for r in rows)
    with pytest.raises(InputError, match="eval_episodes"):
        train(ENV, TD3_TINY, dataclasses.replace(cfg, eval_episodes=-1))


def test_resume_rejects_other_config(tmp_path):
    cfg = dataclasses.replace(CFG, total_env_steps=16)
    train(ENV, TD3_TINY, cfg, log_dir=tmp_path)
    with pytest.raises(InputError, match="another learner or loop config"):
        train(
            ENV, TD3_TINY, dataclasses.replace(cfg, warmup_steps=8), log_dir=tmp_path, resume=True
        )
    with pytest.raises(InputError):
        train(ENV, TD3_TINY, dataclasses.replace(cfg, checkpoint_every=8))  # no log_dir


def test_learned_agent_from_checkpoint_and_file(tmp_path):
    result = train(ENV, TD3_TINY, dataclasses.replace(CFG, total_env_steps=32), log_dir=tmp_path)
    obs = np.linspace(-0.5, 0.5, ENV.observation_size).astype(np.float32)
    key = jax.random.PRNGKey(0)
    expected = np.asarray(TD3_TINY.act(result.policy_params, obs, key, deterministic=True))
    agent = LearnedAgent.load(tmp_path / "checkpoint.msgpack")
    assert isinstance(agent, Agent) and agent.name == "td3"
    agent.reset(1)
    a = agent.act(obs, {})
    assert a.dtype == np.float32 and a.shape == (2,)
    np.testing.assert_array_equal(a, expected)
    agent.save(tmp_path / "td3.msgpack")
    np.testing.assert_array_equal(TD3Agent(checkpoint=tmp_path / "td3.msgpack").act(obs, {}), a)
    with pytest.raises(InputError):
        SACAgent(checkpoint=tmp_path / "td3.msgpack")
    with pytest.raises(InputError):
        agent.act(np.zeros(3, np.float32), {})
    (tmp_path / "junk.msgpack").write_bytes(b"not msgpack")
    with pytest.raises(InputError):
        LearnedAgent.load(tmp_path / "junk.msgpack")
