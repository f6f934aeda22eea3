"""Evaluation protocol: cases x targets x trials, one Episode record each (paper: 15 x 10).

The env and the agent come in as arguments (duck-typed: a gymnasium CoronaryNav env whose
``info["metrics"]`` carries the episode metrics, and an object with ``reset(seed)`` and
``act(obs, info)``), so eval never imports a task or an agent module.
"""

from __future__ import annotations

import os
import threading
import time
import zlib
from collections.abc import Callable, Collection, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from coronarybench.eval.results import Episode


@dataclass(frozen=True)
class Protocol:
    """Which episodes to run: case indices, target indices per case, trials, base seed."""

    cases: Sequence[int]
    targets: Sequence[int]
    trials: int = 10
    seed: int = 0

    @property
    def n_episodes(self) -> int:
        return len(self.cases) * len(self.targets) * self.trials


def trial_seed(base: int, case: str, target: int, trial: int) -> int:
    """The reset seed of one (case, target, trial): trials differ by seed, reproducibly."""
    return zlib.crc32(f"{base}/{case}/{target}/{trial}".encode()) & 0x7FFFFFFF


def run_episode(env, agent, case: int, target: int, seed: int) -> tuple[dict[str, Any], float]:
    """One episode: the final info metrics (+ sim_error_reason, and agent_stats from the agent's
    optional `episode_stats()`) and the agent's compute time (s)."""
    obs, info = env.reset(seed=seed, options={"case": case, "target": target})
    agent.reset(seed)
    compute = 0.0
    while True:
        t0 = time.perf_counter()
        action = agent.act(obs, info)
        compute += time.perf_counter() - t0
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            metrics = dict(info["metrics"])
            metrics["sim_error_reason"] = info.get("sim_error_reason", "")
            stats = getattr(agent, "episode_stats", None)
            metrics["agent_stats"] = dict(stats()) if callable(stats) else {}
            return metrics, compute


def evaluate(
    env,
    agent,
    protocol: Protocol,
    case_names: Sequence[str],
    on_episode: Callable[[Episode, dict[str, Any]], None] | None = None,
    skip: Collection[tuple[str, int, int]] = (),
) -> list[Episode]:
    """Run every (case, target, trial) of `protocol` but those in `skip` (case name, target,
    trial), e.g. the episodes a resumed run already has.

    `on_episode(episode, metrics)` is called after each with the env's final metrics (e.g.
    wall_contact_fraction, reward terms) that the Episode record does not hold.
    """
    out = []
    for c, k, trial in episode_keys(protocol):
        if (case_names[c], k, trial) in skip:
            continue
        ep, m = _episode(env, agent, protocol, case_names, c, k, trial)
        out.append(ep)
        if on_episode is not None:
            on_episode(ep, m)
    return out


def episode_keys(protocol: Protocol) -> list[tuple[int, int, int]]:
    """(case, target, trial) of every episode, in the protocol's order."""
    return [
        (int(c), int(k), t)
        for c in protocol.cases
        for k in protocol.targets
        for t in range(protocol.trials)
    ]


def _episode(env, agent, protocol, case_names, c: int, k: int, trial: int):
    seed = trial_seed(protocol.seed, case_names[c], k, trial)
    m, compute = run_episode(env, agent, c, k, seed)
    ep = Episode(
        case=case_names[c],
        target=int(k),
        trial=trial,
        success=bool(m["success"]),
        relative_distance=float(m["relative_distance"]),
        steps=int(m["steps"]),
        procedure_time_s=float(m["procedure_time_s"]),
        compute_time_s=compute,
        sim_error=bool(m["sim_error"]),
        max_tip_force_n=float(m["max_tip_force_n"]),
    )
    return ep, m


_WORKER: dict[str, Any] = {}


def _exit_with_parent(parent_pid: int, poll_s: float = 1.0) -> None:
    """Exit this process once `parent_pid` is no longer its parent (a killed run's workers
    would otherwise go on with their jobs, each a (case, target) of up to 10 episodes)."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _worker_init(
    make_env: Callable[[], Any], make_agent: Callable[[], Any], parent_pid: int | None = None
) -> None:
    if parent_pid is not None:
        _exit_with_parent(parent_pid)
    _WORKER["env"], _WORKER["agent"] = make_env(), make_agent()


def _worker_run(job: tuple) -> list[tuple[Episode, dict[str, Any]]]:
    protocol, names, c, k, trials = job
    env, agent = _WORKER["env"], _WORKER["agent"]
    return [_episode(env, agent, protocol, names, c, k, t) for t in trials]


@contextmanager
def _children_environ(**values: str) -> Iterator[None]:
    """Set environment variables for processes started inside the block, then restore them.

    CPU-protocol workers run their policy on JAX's CPU backend: one observation per step gains
    nothing from a GPU, and every worker opening its own GPU client (each preallocating most
    of the card) fails from the second one on.
    """
    saved = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def evaluate_parallel(
    make_env: Callable[[], Any],
    make_agent: Callable[[], Any],
    protocol: Protocol,
    case_names: Sequence[str],
    workers: int,
    on_episode: Callable[[Episode, dict[str, Any]], None] | None = None,
    skip: Collection[tuple[str, int, int]] = (),
) -> list[Episode]:
    """`evaluate` over `workers` processes, one env and agent each (picklable factories).

    Every episode is seeded by its (case, target, trial) alone, so the records equal those of
    a serial run; they come back in the protocol's order (without the skipped ones). A job is
    one (case, target) with all its trials, so a worker reuses the case's compiled scene.
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    names = list(case_names)
    jobs = []
    for c in protocol.cases:
        for k in protocol.targets:
            todo = [t for t in range(protocol.trials) if (names[c], int(k), t) not in skip]
            if todo:
                jobs.append((protocol, names, int(c), int(k), todo))
    results: dict[tuple[int, int, int], Episode] = {}
    # spawn: the parent may hold JAX / GL threads that a fork would copy in a broken state.
    ctx = mp.get_context("spawn")
    with (
        _children_environ(JAX_PLATFORMS="cpu"),
        ProcessPoolExecutor(
            workers,
            mp_context=ctx,
            initializer=_worker_init,
            initargs=(make_env, make_agent, os.getpid()),
        ) as pool,
    ):
        futures = {pool.submit(_worker_run, job): job[2] for job in jobs}
        for fut in as_completed(futures):
            for ep, m in fut.result():
                results[(futures[fut], ep.target, ep.trial)] = ep
                if on_episode is not None:
                    on_episode(ep, m)
    return [results[k] for k in episode_keys(protocol) if k in results]
