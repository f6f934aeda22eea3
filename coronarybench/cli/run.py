"""`coronarybench run`: evaluate an agent (cases x targets x trials) and write a results JSON.

``--backend cpu`` (default) steps CPU MuJoCo episodes one by one (``--workers`` processes);
``--backend mjx`` runs them in jitted batches on the MJX functional env (`evaluate_functional`;
GPU when JAX has one). Learned agents (sac, td3) need ``--checkpoint FILE`` or
``--train-steps N``: the latter first trains on MJX (``--train-dataset``/``--train-split``,
default the synthetic train split) into ``--log-dir`` (checkpoint.msgpack, log.csv, and the
evaluated policy.msgpack with its training record policy.json). ``--resume`` continues an
interrupted run: the training from its checkpoint and the evaluation from its journal.
``--train-only`` stops after the training (the policy is evaluated later with --checkpoint,
e.g. on CPU cores while the GPU trains the next agent).
"""

from __future__ import annotations

import os
import time
from functools import partial
from pathlib import Path
from typing import Any

import click

from coronarybench.cli.options import check_out_dir, parse_overrides, slug
from coronarybench.cli.recorder import Recorder
from coronarybench.cli.training import LEARNED, check_learned, checkpoint_training, train_policy
from coronarybench.errors import InputError

# Per-episode env metrics kept in the results file beside the Episode records.
EXTRA_METRICS = (
    "wall_contact_fraction",
    "initial_path_mm",
    "waypoints_passed",
    "n_waypoints",
    "sim_error_reason",
)


@click.command("run")
@click.option("--agent", "agent_name", default="expert", show_default=True, help="Agent name.")
@click.option(
    "--dataset",
    default="synthetic",
    show_default=True,
    help="synthetic | vmr | PATH | shape:NAME[,NAME] (straight, curved, ybif, helix).",
)
@click.option("--split", default="test", show_default=True)
@click.option("--cases", "n_cases", type=int, default=None, help="Use the first N cases.")
@click.option("--case", "case_names", multiple=True, help="Only these case names (repeatable).")
@click.option("--targets", "n_targets", type=int, default=15, show_default=True)
@click.option("--trials", type=int, default=10, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--out", "out_dir", default="results", show_default=True, help="Output folder.")
@click.option("--max-steps", type=int, default=None, help="Override the 400-step episode limit.")
@click.option("--motion", type=click.Choice(["cardiac", "static"]), default=None)
@click.option("--set", "settings", multiple=True, help="Task config override key=value.")
@click.option("--data-dir", default=None, help="Folder of VMR projects.")
@click.option(
    "--video",
    type=click.Path(dir_okay=False),
    default=None,
    help="Record the first episode to FILE.mp4 (headless: MUJOCO_GL=egl or osmesa).",
)
@click.option(
    "--workers",
    type=int,
    default=1,
    show_default=True,
    help="Parallel processes (CPU MuJoCo; 0: one per core). Results equal a serial run's.",
)
@click.option(
    "--backend",
    type=click.Choice(["cpu", "mjx"]),
    default="cpu",
    show_default=True,
    help="cpu: CPU MuJoCo episodes; mjx: jitted batches of episodes on the MJX env.",
)
@click.option("--batch", type=int, default=128, show_default=True, help="Episodes per batch (mjx).")
@click.option(
    "--max-wall",
    type=float,
    default=None,
    help="mjx: stop after this many seconds (compile included), keeping finished episodes in "
    "the journal for --resume; the results file is written only when all are done.",
)
@click.option(
    "--checkpoint",
    type=click.Path(dir_okay=False),
    default=None,
    help="sac/td3: evaluate this policy file or training checkpoint.",
)
@click.option(
    "--train-steps",
    type=int,
    default=None,
    help="sac/td3: first train this many env steps on MJX, then evaluate the policy.",
)
@click.option("--train-dataset", default="synthetic", show_default=True, help="Training cases.")
@click.option("--train-split", default="train", show_default=True)
@click.option("--train-cases", type=int, default=None, help="Train on the first N cases.")
@click.option("--num-envs", type=int, default=64, show_default=True, help="Training envs.")
@click.option("--log-dir", default=None, help="Training folder (default OUT/AGENT_train).")
@click.option(
    "--train-set",
    "train_settings",
    multiple=True,
    help="TrainConfig or learner config override key=value (warmup_steps=1000, hidden=64,64).",
)
@click.option(
    "--agent-set",
    "agent_settings",
    multiple=True,
    help="Agent config override key=value (cem-mpc: horizon=4, samples=32; expert: patience=8).",
)
@click.option(
    "--resume",
    is_flag=True,
    help="Continue an interrupted run: training from LOG_DIR/checkpoint.msgpack, evaluation "
    "from its journal (OUT/NAME.partial.jsonl).",
)
@click.option(
    "--train-only",
    is_flag=True,
    help="sac/td3 with --train-steps: train and write the policy, no evaluation (evaluate it "
    "later with --checkpoint LOG_DIR/policy.msgpack, e.g. on CPU cores).",
)
@click.option("--quiet", is_flag=True, help="No progress bar.")
def run(
    agent_name: str,
    dataset: str,
    split: str,
    n_cases: int | None,
    case_names: tuple[str, ...],
    n_targets: int,
    trials: int,
    seed: int,
    out_dir: str,
    max_steps: int | None,
    motion: str | None,
    settings: tuple[str, ...],
    data_dir: str | None,
    video: str | None,
    workers: int,
    backend: str,
    batch: int,
    max_wall: float | None,
    checkpoint: str | None,
    train_steps: int | None,
    train_dataset: str,
    train_split: str,
    train_cases: int | None,
    num_envs: int,
    log_dir: str | None,
    train_settings: tuple[str, ...],
    agent_settings: tuple[str, ...],
    resume: bool,
    train_only: bool,
    quiet: bool,
) -> None:
    """Run the evaluation protocol for AGENT and write one results JSON to --out.

    Learned agents (sac, td3) need --checkpoint or --train-steps (training on MJX first);
    --backend mjx evaluates batches of episodes on the MJX env (the expert is CPU-only).
    """
    if backend == "mjx" or train_steps is not None:
        from coronarybench.sim.mjx_xla import cpu_backend_env, enable_compilation_cache

        os.environ.update(cpu_backend_env())  # before JAX starts its backend
        enable_compilation_cache()  # a second run loads the compiled MJX programs
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from coronarybench.agents import make_agent
    from coronarybench.eval.journal import Journal
    from coronarybench.eval.protocol import Protocol, episode_keys, evaluate, evaluate_parallel
    from coronarybench.eval.results import make_results, summarise, write_json_atomic

    if trials < 1 or n_targets < 1 or (n_cases is not None and n_cases < 1):
        raise InputError("run", "--cases, --targets and --trials must be >= 1")
    if workers < 0:
        raise InputError("--workers", "must be >= 0")
    if batch < 1 or num_envs < 1:
        raise InputError("run", "--batch and --num-envs must be >= 1")
    if backend == "mjx" and video:
        raise InputError("--video", "records CPU MuJoCo episodes; use --backend cpu")
    if max_wall is not None and (backend != "mjx" or max_wall <= 0):
        raise InputError("--max-wall", "needs --backend mjx and a positive number of seconds")
    check_learned(agent_name, checkpoint, train_steps)
    if train_only and train_steps is None:
        raise InputError("--train-only", "needs --train-steps (a learned agent to train)")
    workers = workers or os.cpu_count() or 1
    out = check_out_dir(out_dir)
    agent_kwargs = _agent_overrides(agent_name, agent_settings)
    agent = None if agent_name in LEARNED else _make(make_agent, agent_name, agent_kwargs)
    if backend == "cpu" and getattr(agent, "functional_only", False):
        raise InputError(agent_name, "plans on the MJX simulator state; use --backend mjx")
    if backend == "mjx" and agent is not None:
        from coronarybench.eval.functional import has_functional_policy

        if not has_functional_policy(agent):
            raise InputError(
                agent_name, "has no functional policy for the MJX backend; use --backend cpu"
            )
    overrides = parse_overrides(settings)
    if max_steps is not None:
        overrides["max_steps"] = max_steps
    if motion is not None:
        overrides["motion"] = motion
    env_args = dict(dataset=dataset, split=split, n_cases=n_cases, data_dir=data_dir, **overrides)
    console = Console(stderr=True)
    train_env = dict(env_args, dataset=train_dataset, split=train_split, n_cases=train_cases)
    train_dir = Path(log_dir) if log_dir else out / f"{slug(agent_name)}_train"
    if train_only:
        _, policy_file, block, _ = train_policy(
            agent_name, train_steps, train_env, num_envs, train_dir, resume,
            parse_overrides(train_settings), seed, None if quiet else console,
        )  # fmt: skip
        console.print(f"{block['env_steps']} env steps, {block['updates']} updates")
        console.print(f"policy: {policy_file}")
        return
    if backend == "mjx":
        from coronarybench.tasks.coronary_nav_mjx import CoronaryNavMjx

        env = CoronaryNavMjx(**env_args)
    else:
        from coronarybench.tasks.coronary_nav import CoronaryNavEnv

        env = CoronaryNavEnv(render_mode="rgb_array" if video else None, **env_args)
    names = env.cases.names
    chosen = [env.cases.index(c) for c in case_names] if case_names else list(range(len(names)))
    if n_targets > env.config.n_targets:
        raise InputError("--targets", f"at most {env.config.n_targets} targets per case")
    protocol = Protocol(chosen, list(range(n_targets)), trials, seed)
    config = {
        "task": env.config.to_dict(),
        "protocol": {
            "cases": [names[c] for c in chosen],
            "targets": n_targets,
            "trials": trials,
            "seed": seed,
        },
    }
    if backend != "cpu":
        config["protocol"]["backend"] = backend
    training = None
    if agent_kwargs:
        config["agent"] = dict(agent_kwargs)
    if agent_name in LEARNED:
        if train_steps is not None:
            agent, policy_file, training, config["agent"] = train_policy(
                agent_name, train_steps, train_env, num_envs, train_dir, resume,
                parse_overrides(train_settings), seed, None if quiet else console,
            )  # fmt: skip
        else:
            agent = make_agent(agent_name, checkpoint=checkpoint)
            policy_file, training = Path(checkpoint), checkpoint_training(checkpoint)
            config["agent"] = {"checkpoint": str(policy_file)}
        config["agent"]["sha256"] = training["checkpoint"]["sha256"]
        agent_kwargs = {"checkpoint": str(policy_file)}
    tag = "" if backend == "cpu" else f"_{backend}"  # a CPU and an MJX run can share --out
    final = out / f"{slug(agent_name)}_{slug(dataset)}_{split}_s{seed}{tag}.json"
    journal = Journal(final.with_suffix(".partial.jsonl"), {"agent": agent_name, **config}, resume)
    timings: dict[str, float] = {}
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("success {task.fields[sr]}"),
        TimeElapsedColumn(),
        console=console,
        disable=quiet,
    ) as bar:
        task = bar.add_task(f"{agent_name} on {dataset}", total=protocol.n_episodes, sr="-")
        done = [ep for ep, _ in journal.done.values()]
        if done:
            bar.update(task, advance=len(done))

        def tick(ep, metrics) -> None:
            done.append(ep)
            extra = {k: metrics[k] for k in EXTRA_METRICS}
            # The agent's own per-episode counters (CPU backend; {} where it keeps none).
            extra["agent_stats"] = metrics.get("agent_stats", {})
            journal.add(ep, extra)
            sr = sum(e.success for e in done) / len(done)
            bar.update(task, advance=1, sr=f"{sr:.0%}")

        if backend == "mjx":
            from coronarybench.eval.functional import evaluate_functional, functional_policy

            policy, init_carry = functional_policy(agent, env)
            evaluate_functional(
                env, policy, init_carry, protocol, names, batch=batch, on_episode=tick,
                skip=set(journal.done), timings=timings, **_chunked(max_wall, console, quiet),
            )  # fmt: skip
        elif workers > 1 and not video:
            evaluate_parallel(
                partial(CoronaryNavEnv, **env_args),
                partial(make_agent, agent_name, **agent_kwargs),
                protocol,
                names,
                workers,
                on_episode=tick,
                skip=set(journal.done),
            )
        else:
            runner = Recorder(env, video) if video else env
            evaluate(runner, agent, protocol, names, on_episode=tick, skip=set(journal.done))
    keys = [(names[c], k, t) for c, k, t in episode_keys(protocol)]
    if timings.get("unfinished"):
        journal.close(delete=False)
        raise InputError(
            "--max-wall",
            f"{timings['unfinished']} of {len(keys)} episodes unfinished after {max_wall:g} s; "
            f"the {len(journal.done)} finished are in {journal.path} (--resume runs the rest)",
        )
    episodes = [journal.done[k][0] for k in keys]
    extra: dict[str, Any] = {"episode_metrics": [journal.done[k][1] for k in keys]}
    if backend == "mjx":
        config["protocol"]["batch"] = batch
        extra["timing"] = timings  # compile_s, run_s, batches, env_steps (empty if all resumed)
    else:
        config["protocol"]["workers"] = workers
    doc = make_results(agent_name, dataset, split, config, episodes, extra, training=training)
    path = write_json_atomic(final, doc)
    journal.close(delete=True)
    _print_summary(summarise(episodes), episodes, path)


def _chunked(max_wall: float | None, console, quiet: bool) -> dict[str, Any]:
    """evaluate_functional's options for --max-wall: the clock and a progress line after every
    loop step (an MJX step takes far longer than the check)."""
    if max_wall is None:
        return {}
    t0 = time.perf_counter()

    def line(step: int, done: int, size: int) -> None:
        if not quiet:
            console.print(
                f"step {step}: {done}/{size} of the batch done, {time.perf_counter() - t0:.0f} s"
            )

    return {"chunk": 1, "max_wall_s": max_wall, "on_chunk": line}


def _agent_overrides(agent_name: str, pairs: tuple[str, ...]) -> dict[str, Any]:
    """--agent-set pairs; learned agents take theirs through --train-set."""
    if pairs and agent_name in LEARNED:
        raise InputError("--agent-set", f"{agent_name} takes its settings through --train-set")
    return parse_overrides(pairs)


def _make(make_agent, name: str, kwargs: dict[str, Any]):
    """make_agent with --agent-set overrides; an unknown field is a clear input error."""
    try:
        return make_agent(name, **kwargs)
    except TypeError as err:
        raise InputError("--agent-set", f"{name}: {err}") from None


def _print_summary(s: dict, episodes, path: Path) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title="CoronaryNav evaluation")
    table.add_column("metric")
    table.add_column("value", justify="right")
    table.add_row("episodes", str(s["n_episodes"]))
    table.add_row("success rate", f"{s['success_rate']:.1%} ± {s['success_rate_std']:.1%}")
    table.add_row(
        "RD (failures)", f"{s['relative_distance']:.3f} ± {s['relative_distance_std']:.3f}"
    )
    table.add_row("T (successes, s)", f"{s['time_s']:.2f} ± {s['time_s_std']:.2f}")
    table.add_row("max tip force (N)", f"{max(e.max_tip_force_n for e in episodes):.3f}")
    table.add_row("sim errors", str(s["sim_errors"]))
    console = Console()
    console.print(table)
    console.print(f"results: {path}")
