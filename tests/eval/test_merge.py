"""Results files of one evaluation run in parts, merged: the checks and the merged summary."""

from __future__ import annotations

import pytest

from coronarybench.errors import InputError
from coronarybench.eval.merge import merge_results
from coronarybench.eval.results import Episode, make_results, write_json_atomic


def _part(path, case, successes, agent_cfg=None, targets=3, derived=None):
    eps = [
        Episode(case, k, 0, ok, 0.0 if ok else 0.4, 30, 4.0, 0.1, False, 0.05)
        for k, ok in enumerate(successes)
    ]
    cfg = {"task": {"max_steps": 400}, "agent": agent_cfg or {"slack_mm": 12}}
    cfg["protocol"] = {"cases": [case], "targets": targets, "trials": 1, "seed": 0}
    if derived:
        cfg["derived"] = derived
    extra = {"episode_metrics": [{"agent_stats": {"tries": k}} for k in range(len(eps))]}
    return write_json_atomic(path, make_results("expert", "synthetic", "test", cfg, eps, extra))


def test_merged_file_holds_every_part_and_says_where_each_came_from(tmp_path):
    a = _part(tmp_path / "a.json", "synthetic:test/1", [True, False, True])
    b = _part(tmp_path / "b.json", "synthetic:test/0", [True, True], derived={"where": "x"})
    doc, notes = merge_results([a, b])
    assert [(e["case"], e["target"]) for e in doc["episodes"]] == [
        ("synthetic:test/1", 0), ("synthetic:test/1", 1), ("synthetic:test/1", 2),
        ("synthetic:test/0", 0), ("synthetic:test/0", 1),
    ]  # fmt: skip
    assert doc["summary"]["n_episodes"] == 5
    assert doc["summary"]["success_rate"] == pytest.approx(4 / 5)
    assert [m["agent_stats"]["tries"] for m in doc["episode_metrics"]] == [0, 1, 2, 0, 1]
    assert doc["config"]["protocol"]["cases"] == ["synthetic:test/1", "synthetic:test/0"]
    parts = doc["config"]["derived"]["merged_from"]
    assert [p["episodes"] for p in parts] == [3, 2] and parts[1]["derived"] == {"where": "x"}
    assert notes == ["5 of the 6 episodes of these cases' protocol"]  # test/0 lacks target 2


def test_parts_of_other_evaluations_are_refused_by_name(tmp_path):
    a = _part(tmp_path / "a.json", "synthetic:test/0", [True])
    other_agent = _part(tmp_path / "b.json", "synthetic:test/1", [True], {"slack_mm": 4})
    with pytest.raises(InputError, match=r"b\.json.*config\.agent"):
        merge_results([a, other_agent])
    other_targets = _part(tmp_path / "c.json", "synthetic:test/1", [True], targets=15)
    with pytest.raises(InputError, match=r"c\.json.*protocol targets"):
        merge_results([a, other_targets])
    again = _part(tmp_path / "d.json", "synthetic:test/0", [False])
    with pytest.raises(InputError, match=r"d\.json.*also in .*a\.json"):
        merge_results([a, again])
    with pytest.raises(InputError, match="two or more"):
        merge_results([a])
