"""Rerun only the episodes of a run that an agent setting can change, and pair them.

    python benchmarks/rerun_episodes.py RUN.partial.jsonl --where tries_slack_only \
        --agent-set slack_mm=12 --workers 2 --check 4 --out merged.json

A larger `slack_mm` changes the expert only where its slack check alone ended a try: an
episode whose `agent_stats` (kept per episode by `coronarybench run`) has no such try runs
step for step the same with it. So only the episodes with `agent_stats[WHERE] > 0` are run
again with `--agent-set`; the others are carried over. The task config is rebuilt from the
run's record (an error if today's code cannot rebuild it exactly). `--check N` also reruns N of the
carried-over episodes (chosen by `--seed`) and reports any that end differently, which tests
that claim on this machine and code. Rerun on the machine (and code) of the run: a run from
another platform differs by itself in a few per cent of its episodes (benchmarks.md, session
28). Exit 1 when a checked episode differs.

`--complete` also runs, with `--agent-set`, the episodes of the run's protocol that its journal
does not hold (a run cut short), so that the merged file is the whole protocol under the new
setting; they are listed apart in `config.derived` and left out of the pairing.

Finished episodes are appended to OUT.partial.jsonl as they come; `--resume` goes on from it
after an interruption (the same run, settings and selection), and it is deleted once OUT is
written.

`--dry-run` prints only the run's counters, summed over its failures and its successes, and
how many episodes would be rerun. Otherwise it prints the paired result (B = merged) and
writes a results JSON (`--out`, atomically) whose episodes are the carried-over and the rerun
ones, with `config.derived` saying which is which; `python benchmarks/paired_success.py RUN
OUT` compares the two.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np

from coronarybench.agents import make_agent
from coronarybench.cli.options import parse_overrides
from coronarybench.errors import InputError
from coronarybench.eval.journal import Journal, read_run
from coronarybench.eval.protocol import Protocol, evaluate_parallel
from coronarybench.eval.results import Episode, make_results, write_json_atomic
from coronarybench.tasks.cases import resolve_cases
from coronarybench.tasks.config import NavConfig, default_config
from coronarybench.tasks.coronary_nav import CoronaryNavEnv

Key = tuple[str, int, int]


def select(done: dict[Key, tuple[Episode, dict]], where: str) -> tuple[list[Key], list[Key]]:
    """(keys with agent_stats[where] > 0, the others); an episode without the stat is an error."""
    chosen, rest = [], []
    for key, (_, extra) in sorted(done.items()):
        stats = extra.get("agent_stats")
        if not isinstance(stats, dict) or where not in stats:
            raise InputError(
                f"{key}", f"no agent_stats[{where!r}] (a run from before it was kept?)"
            )
        (chosen if stats[where] > 0 else rest).append(key)
    return chosen, rest


def task_config(config: dict, path: Path) -> NavConfig:
    """The run's task config, rebuilt as the default with the recorded fields that differ."""
    want, default = config.get("task", {}), json.loads(json.dumps(default_config().to_dict()))
    changes = {k: v for k, v in want.items() if k != "sim" and default.get(k) != v}
    sim = want.get("sim", {})
    changes |= {f"sim_{k}": v for k, v in sim.items() if default["sim"].get(k) != v}
    try:
        cfg = default_config().override(**changes)
    except (InputError, TypeError) as err:
        raise InputError(str(path), f"task config not rebuilt: {err}") from None
    if json.loads(json.dumps(cfg.to_dict())) != want:
        raise InputError(str(path), "task config not rebuilt exactly from today's code")
    return cfg


def rerun(
    keys: list[Key],
    task: NavConfig,
    agent_kwargs: dict,
    workers: int,
    on_episode: Callable[[Episode, dict], None] | None = None,
) -> dict[Key, tuple[Episode, dict]]:
    """Run exactly these (case, target, trial) episodes with the expert under `agent_kwargs`
    (`on_episode` sees each as it finishes)."""
    runs = sorted({k[0] for k in keys})
    dataset, split = dataset_split(runs[0])
    if dataset in ("synthetic", "vmr"):  # case names of a dataset are not case specs
        make_env = partial(CoronaryNavEnv, dataset=dataset, split=split, config=task)
        names = resolve_cases(dataset, split).names
    else:
        make_env, names = partial(CoronaryNavEnv, dataset=None, cases=runs, config=task), runs
    targets = sorted({k[1] for k in keys})
    trials = max(k[2] for k in keys) + 1
    todo = set(keys)
    every = {(n, t, r) for n in runs for t in targets for r in range(trials)}
    protocol = Protocol([names.index(n) for n in runs], targets, trials, 0)
    out: dict[Key, tuple[Episode, dict]] = {}

    def done(ep: Episode, m: dict) -> None:
        out[ep.key] = (ep, m)
        if on_episode is not None:
            on_episode(ep, m)

    evaluate_parallel(
        make_env,
        partial(make_agent, "expert", **agent_kwargs),
        protocol,
        names,
        workers,
        on_episode=done,
        skip=every - todo,
    )
    return out


def protocol_keys(config: dict, path: Path) -> set[Key]:
    """Every (case, target, trial) of the run's recorded protocol."""
    proto = config.get("protocol", {})
    try:
        cases, targets, trials = proto["cases"], int(proto["targets"]), int(proto["trials"])
    except (KeyError, TypeError, ValueError):
        raise InputError(str(path), "no protocol (cases, targets, trials) recorded") from None
    return {(c, t, r) for c in cases for t in range(targets) for r in range(trials)}


def print_stats(done: dict[Key, tuple[Episode, dict]], where: str, chosen: int) -> None:
    """The run's agent_stats summed over its failures and its successes."""
    print(f"{chosen} of {len(done)} episodes have {where} > 0")
    for label, success in (("failures", False), ("successes", True)):
        rows = [x["agent_stats"] for e, x in done.values() if e.success == success]
        sums = {k: sum(r.get(k, 0) for r in rows) for k in (rows[0] if rows else {})}
        n = sum(r.get(where, 0) > 0 for r in rows)
        print(f"  {len(rows)} {label} ({n} with {where} > 0): " + ", ".join(
            f"{k} {v}" for k, v in sums.items()))  # fmt: skip


def dataset_split(name: str) -> tuple[str, str]:
    """("synthetic", "test") from a case name such as "synthetic:test/0"."""
    dataset, _, rest = name.partition(":")
    return (dataset, rest.split("/")[0]) if rest else ("cases", "")


def same(a: Episode, b: Episode) -> bool:
    return a.success == b.success and a.steps == b.steps and a.sim_error == b.sim_error


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("run", type=Path, help="journal (*.partial.jsonl) or results JSON")
    p.add_argument("--where", default="tries_slack_only", help="agent_stats key; rerun if > 0")
    p.add_argument("--agent-set", action="append", default=[], help="expert override k=v")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--check", type=int, default=0, help="also rerun N carried-over episodes")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, help="merged results (required unless --dry-run)")
    p.add_argument(
        "--complete",
        action="store_true",
        help="also run the protocol's episodes the run did not finish (with --agent-set)",
    )
    p.add_argument(
        "--resume", action="store_true", help="go on from OUT.partial.jsonl (a rerun cut off)"
    )
    p.add_argument(
        "--dry-run", action="store_true", help="only print the counters and the selection"
    )
    args = p.parse_args()
    if args.out is None and not args.dry_run:
        p.error("--out is required (or --dry-run)")
    try:
        config, done = read_run(args.run)
        task = task_config(config, args.run)
        if config.get("protocol", {}).get("seed", 0) != 0:
            raise InputError(str(args.run), "only runs with the protocol seed 0 are supported")
        base = dict(config["agent"]) if isinstance(config.get("agent"), dict) else {}
        kwargs = base | parse_overrides(tuple(args.agent_set))
        chosen, rest = select(done, args.where)
        missing = sorted(protocol_keys(config, args.run) - set(done)) if args.complete else []
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print_stats(done, args.where, len(chosen))
    if args.complete:
        print(f"{len(missing)} episodes of the protocol not in the run, run with {kwargs}")
    if args.dry_run:
        return 0
    rng = np.random.default_rng(args.seed)
    picks = [rest[i] for i in rng.permutation(len(rest))[: args.check]]
    todo = chosen + missing + picks
    # Finished episodes go to a journal beside --out, so a cut-off rerun goes on (--resume).
    head = {"run": str(args.run), "agent": kwargs, "todo": [list(k) for k in todo]}
    try:
        journal = Journal(Path(f"{args.out}.partial.jsonl"), head, resume=args.resume)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    new = dict(journal.done)
    if new:
        print(f"resumed: {len(new)} of {len(todo)} episodes from {journal.path}")
    rest_todo = [k for k in todo if k not in new]
    if rest_todo:
        new |= rerun(rest_todo, task, kwargs, args.workers, on_episode=journal.add)
    mismatched = [k for k in picks if not same(done[k][0], new[k][0])]
    for k in picks:
        tag = "differs" if k in mismatched else "same"
        print(f"check {k}: {tag} ({done[k][0].steps} / {new[k][0].steps} steps)")
    merged = {k: done[k] for k in rest} | {k: new[k] for k in chosen + missing}
    paired = sorted(done)  # the episodes both have
    wins = sum(merged[k][0].success and not done[k][0].success for k in chosen)
    losses = sum(done[k][0].success and not merged[k][0].success for k in chosen)
    print(
        f"{len(paired)} episodes, {len(chosen)} rerun with {kwargs} ({args.where} > 0); "
        f"successes {sum(done[k][0].success for k in paired)} -> "
        f"{sum(merged[k][0].success for k in paired)}; wins {wins}, losses {losses}; "
        f"sim errors {sum(done[k][0].sim_error for k in paired)} -> "
        f"{sum(merged[k][0].sim_error for k in paired)}; "
        f"check: {len(picks) - len(mismatched)} of {len(picks)} carried-over episodes the same"
    )
    if missing:
        n_ok = sum(new[k][0].success for k in missing)
        print(f"{len(missing)} missing episodes run: {n_ok} successes")
    for k in chosen:
        a, b = done[k][0], merged[k][0]
        print(f"  {k}: {a.success:d} {a.steps} -> {b.success:d} {b.steps}")
    derived = {
        "from": str(args.run),
        "where": args.where,
        "rerun": [list(k) for k in chosen],
        "missing_run": [list(k) for k in missing],
        "checked": [list(k) for k in picks],
        "check_mismatches": [list(k) for k in mismatched],
    }
    run_config = dict(config, agent=kwargs, derived=derived)
    keys = sorted(merged)
    doc = make_results(
        "expert",
        *dataset_split(keys[0][0]),
        run_config,
        [merged[k][0] for k in keys],
        {"episode_metrics": [merged[k][1] for k in keys]},
    )
    write_json_atomic(args.out, doc)
    journal.close(delete=True)
    print(f"wrote {args.out}")
    return 1 if mismatched else 0


if __name__ == "__main__":
    sys.exit(main())
