"""`coronarybench run` for learned agents: a policy from --train-steps or from --checkpoint.

`train_policy` trains SAC/TD3 on the MJX env (agents.train) into a log folder and writes the
evaluated policy with its training record beside it (policy.msgpack + policy.json);
`checkpoint_training` recovers that record for a given --checkpoint.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import fields
from pathlib import Path
from typing import Any

from coronarybench.errors import InputError

LEARNED = ("sac", "td3")


def check_learned(agent_name: str, checkpoint: str | None, train_steps: int | None) -> None:
    """A learned agent needs exactly one of --checkpoint / --train-steps; others neither."""
    if agent_name not in LEARNED:
        if checkpoint is not None or train_steps is not None:
            learned = ", ".join(LEARNED)
            raise InputError(agent_name, f"--checkpoint and --train-steps are for {learned}")
        return
    if checkpoint is None and train_steps is None:
        raise InputError(
            agent_name,
            "a learned agent needs --checkpoint FILE (a trained policy) or --train-steps N "
            "(train on MJX first)",
        )
    if checkpoint is not None and train_steps is not None:
        raise InputError(agent_name, "give --checkpoint or --train-steps, not both")
    if train_steps is not None and train_steps < 1:
        raise InputError("--train-steps", "must be >= 1")


def train_configs(algo: str, steps: int, num_envs: int, seed: int, settings: dict[str, Any]):
    """(TrainConfig, learner config overrides) from --train-steps/--num-envs/--train-set."""
    from coronarybench.agents import sac, td3
    from coronarybench.agents.train import TrainConfig

    learner_fields = {f.name: f for f in fields({"sac": sac.SACConfig, "td3": td3.TD3Config}[algo])}
    loop_fields = {f.name for f in fields(TrainConfig)}
    loop = {"total_env_steps": steps, "num_envs": num_envs, "seed": seed}
    learner: dict[str, Any] = {}
    for key, value in settings.items():
        if key in loop_fields:
            loop[key] = value
        elif key in learner_fields:
            default = learner_fields[key].default
            if isinstance(default, tuple):  # hidden=64,64
                value = tuple(int(v) for v in str(value).split(","))
            learner[key] = value
        else:
            raise InputError("--train-set", f"unknown field {key!r} (TrainConfig or {algo})")
    if "replay_capacity" not in settings:
        # Room for every transition of the run (no overwrite), at most the default 1e6.
        per_it = loop["num_envs"] * loop.get("chunk_steps", TrainConfig.chunk_steps)
        need = math.ceil(loop["total_env_steps"] / per_it) * per_it
        loop["replay_capacity"] = min(TrainConfig.replay_capacity, need)
    try:
        return TrainConfig(**loop), learner
    except TypeError as err:
        raise InputError("--train-set", str(err)) from None


def train_policy(
    algo: str,
    steps: int,
    env_args: dict[str, Any],
    num_envs: int,
    log_dir: Path,
    resume: bool,
    settings: dict[str, Any],
    seed: int,
    console: Any,
):
    """Train `algo` on CoronaryNavMjx; (agent, policy file, training block, agent config).

    The policy goes to LOG_DIR/policy.msgpack and its training block to LOG_DIR/policy.json
    (read back when that file is later given as --checkpoint).
    """
    from dataclasses import asdict

    from coronarybench.agents.learned import LearnedAgent, make_learner
    from coronarybench.agents.train import train
    from coronarybench.eval.results import jax_device, training_block, write_json_atomic
    from coronarybench.tasks.coronary_nav_mjx import CoronaryNavMjx

    cfg, learner_cfg = train_configs(algo, steps, num_envs, seed, settings)
    env = CoronaryNavMjx(**env_args)
    learner = make_learner(algo, env.observation_size, env.action_size, learner_cfg)

    def progress(row: dict[str, float]) -> None:
        if console is not None:
            console.print(
                f"train {int(row['env_steps'])}/{cfg.total_env_steps} env steps: return "
                f"{row['episode_return']:.2f}, success {row['success']:.2f}, eval success "
                f"{row['eval_success']:.2f}, {row['env_steps_per_s']:.0f} env steps/s"
            )

    log_dir.mkdir(parents=True, exist_ok=True)
    policy = log_dir / "policy.msgpack"
    before = _sidecar(policy) if resume and policy.is_file() else None
    result = train(env, learner, cfg, log_dir=log_dir, resume=resume, progress_fn=progress)
    agent = LearnedAgent.from_training(learner, result.learner_state)
    agent.save(policy)
    block = training_block(
        env_steps=result.env_steps,
        updates=result.updates,
        wall_time_s=result.wall_s,  # this call's (a resumed run: the part after the resume)
        device=jax_device(),
        checkpoint=policy,
        train_dataset=env_args["dataset"],
        train_split=env_args["split"],
        train_cases=len(env.cases),
        env_steps_per_s=result.env_steps_per_s,
        updates_per_s=result.updates_per_s,
        eval=result.eval,
        resumed=bool(resume),
    )
    if before is not None and before["checkpoint"]["sha256"] == block["checkpoint"]["sha256"]:
        block = before  # a resume after training had finished: the same weights, their record
    write_json_atomic(policy.with_suffix(".json"), block)
    agent_cfg = {
        "train_steps": steps,
        "train": asdict(cfg),
        "learner": learner.config.to_dict(),
        "train_dataset": env_args["dataset"],
        "train_split": env_args["split"],
        "train_cases": env.cases.names,
        "log_dir": str(log_dir),
    }
    return agent, policy, block, json.loads(json.dumps(agent_cfg))


def _sidecar(path: str | os.PathLike) -> dict[str, Any] | None:
    """The training block in PATH.json written with the policy, if it matches PATH's hash."""
    from coronarybench.eval.results import file_sha256

    side = Path(path).with_suffix(".json")
    if not side.is_file():
        return None
    sha = file_sha256(path)
    try:
        block = json.loads(side.read_text(encoding="utf-8"))
        if block["checkpoint"]["sha256"] != sha:
            return None
    except (json.JSONDecodeError, KeyError, TypeError, OSError):
        return None
    block["checkpoint"] = {"path": str(path), "sha256": sha}
    return block


def checkpoint_training(path: str | os.PathLike) -> dict[str, Any]:
    """The training block of a --checkpoint: its policy.json (`_sidecar`), else a training
    checkpoint's counters, else unknown (-1 steps and updates, NaN time)."""
    from coronarybench.agents.train import read_checkpoint
    from coronarybench.eval.results import training_block

    block = _sidecar(path)
    if block is not None:
        return block
    try:
        counters = read_checkpoint(path)["counters"]
        steps, updates = int(counters["env_steps"]), int(counters["updates"])
    except Exception:  # noqa: BLE001  (an agent file: no counters)
        steps = updates = -1
    return training_block(
        env_steps=steps, updates=updates, wall_time_s=math.nan, device="unknown", checkpoint=path
    )
