"""benchmarks/rerun_episodes.py: which episodes it reruns, the rebuilt task, the merged file."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import pytest

from coronarybench.cli import main
from coronarybench.errors import InputError
from coronarybench.eval.journal import Journal
from coronarybench.eval.results import Episode, load_results

from .conftest import load_script


@pytest.fixture(scope="module")
def mod():
    return load_script("rerun_episodes")


def _ep(case: str, target: int, success: bool = True, steps: int = 9) -> Episode:
    return Episode(case, target, 0, success, 0.0, steps, steps / 7.5, 0.0, False, 0.0)


def test_select_splits_by_the_stat_and_refuses_runs_without_it(mod):
    done = {
        ("a", 0, 0): (_ep("a", 0), {"agent_stats": {"tries_slack_only": 2}}),
        ("a", 1, 0): (_ep("a", 1), {"agent_stats": {"tries_slack_only": 0}}),
    }
    assert mod.select(done, "tries_slack_only") == ([("a", 0, 0)], [("a", 1, 0)])
    done[("a", 2, 0)] = (_ep("a", 2), {"wall_contact_fraction": 0.1})  # an older run's record
    with pytest.raises(InputError, match="no agent_stats"):
        mod.select(done, "tries_slack_only")


def test_task_config_is_rebuilt_with_its_overrides(mod):
    from coronarybench.tasks.config import default_config

    cfg = default_config().override(max_steps=30, motion="static", sim_damping_ratio=0.5)
    record = {"task": json.loads(json.dumps(cfg.to_dict()))}
    assert mod.task_config(record, Path("run.json")) == cfg
    record["task"]["no_such_field"] = 1
    with pytest.raises(InputError, match="run.json"):
        mod.task_config(record, Path("run.json"))


def test_merged_run_reruns_the_chosen_and_checks_the_rest(mod, tmp_path, monkeypatch, capsys):
    """A two-episode CLI run on a synthetic case; one episode marked for a rerun under the
    same settings, the other checked: the merged file equals the run, and a checked episode
    that ends otherwise fails the script; --complete runs what a run cut short lacks."""
    argv = ["run", "--agent", "expert", "--dataset", "synthetic", "--cases", "1", "--targets", "2"]
    argv += ["--trials", "1", "--max-steps", "12", "--quiet"]
    argv += ["--out", str(tmp_path / "res")]
    main(argv)
    run = next((tmp_path / "res").glob("*.json"))
    doc = json.loads(run.read_text())
    doc["episode_metrics"][0]["agent_stats"]["tries"] = 1  # rerun target 0 only
    doc["episode_metrics"][1]["agent_stats"]["tries"] = 0
    run.write_text(json.dumps(doc))
    out = tmp_path / "merged.json"
    argv = [mod.__file__, str(run), "--where", "tries", "--dry-run"]
    monkeypatch.setattr(sys, "argv", argv)
    assert mod.main() == 0 and not out.exists()  # the selection and counters, nothing run
    printed = capsys.readouterr().out
    assert "1 of 2 episodes have tries > 0" in printed and "tries_slack_only" in printed
    argv = [mod.__file__, str(run), "--where", "tries", "--check", "1", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    assert mod.main() == 0
    printed = capsys.readouterr().out
    assert "2 episodes, 1 rerun" in printed and "check: 1 of 1" in printed
    merged, original = load_results(out), load_results(run)
    assert [e.steps for e in merged["episodes"]] == [e.steps for e in original["episodes"]]
    assert merged["config"]["derived"]["rerun"] == [[original["episodes"][0].case, 0, 0]]
    assert merged["config"]["task"] == original["config"]["task"]
    journal_path = Path(f"{out}.partial.jsonl")
    assert not journal_path.exists()  # deleted once the merged file is written
    # a rerun cut off after one episode: --resume takes it from the journal, runs the other
    case = original["episodes"][0].case
    head = {"run": str(run), "agent": merged["config"]["agent"]}
    head["todo"] = [[case, 0, 0], [case, 1, 0]]
    journal = Journal(journal_path, head, resume=False)
    first = merged["episodes"][0]
    journal.add(dataclasses.replace(first, steps=first.steps + 100), merged["episode_metrics"][0])
    journal.close(delete=False)
    monkeypatch.setattr(sys, "argv", [*argv, "--resume"])
    assert mod.main() == 0
    assert "resumed: 1 of 2 episodes" in capsys.readouterr().out
    assert load_results(out)["episodes"][0].steps == first.steps + 100  # from the journal
    assert not journal_path.exists()
    doc["episodes"][1]["steps"] += 1  # the carried-over episode now "ends otherwise"
    run.write_text(json.dumps(doc))
    assert mod.main() == 1
    assert "differs" in capsys.readouterr().out
    # a run cut short after target 0: --complete runs target 1 too, under the new settings
    del doc["episodes"][1], doc["episode_metrics"][1]
    doc["episode_metrics"][0]["agent_stats"]["tries"] = 0
    run.write_text(json.dumps(doc))
    argv = [mod.__file__, str(run), "--where", "tries", "--complete", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    assert mod.main() == 0
    assert "1 missing episodes run" in capsys.readouterr().out
    merged = load_results(out)
    assert [e.steps for e in merged["episodes"]] == [e.steps for e in original["episodes"]]
    assert merged["config"]["derived"]["missing_run"] == [[original["episodes"][1].case, 1, 0]]
