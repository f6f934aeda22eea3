"""benchmarks/take_off_failures.py: failures grouped by the sharpest side-branch take-off."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from coronarybench.eval.journal import Journal
from coronarybench.eval.results import Episode, make_results, write_json_atomic

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "take_off_failures.py"


def test_failures_are_grouped_by_take_off(tmp_path):
    # synthetic test/16: every target path here crosses a 53 deg take-off into a branch of
    # about half the parent's radius (benchmarks.md, session 20); target 0 fails both trials
    eps = [
        Episode("synthetic:test/16", k, t, k > 0, 0.0 if k > 0 else 0.5, 30, 4.0, 0.1, False, 0.0)
        for k in range(2)
        for t in range(2)
    ]
    path = write_json_atomic(
        tmp_path / "r.json", make_results("expert", "synthetic", "test", {}, eps)
    )
    out = subprocess.run(
        [sys.executable, str(SCRIPT), str(path)], capture_output=True, text=True, check=True
    ).stdout
    assert "synthetic:test/16    target  0: 2/2 failed | sharpest narrow take-off  53 deg" in out
    assert "| 53-60 | 2 | 4 | 2 (50 %) |" in out and "| 0-30 | 0 | 0 | 0 (0 %) |" in out
    # the take-off lies 48.8 mm from the inlet: both pairs in the middle depth bin
    assert "at  48.8 mm, r 1.70 -> 0.88 mm" in out
    assert "| 35-100 | 2 | 4 | 2 (50 %) |" in out and "| 100-250 | 0 | 0 | 0 (0 %) |" in out
    # the parent bends away from the branch over the 10 mm before: the chord a pushed wire
    # takes meets the branch at 74.6 deg, more than the 53 deg of the local turn
    assert "r 1.70 -> 0.88 mm | approach  75 deg" in out  # 74.6, printed 75
    assert "| 60-75 | 2 | 4 | 2 (50 %) |" in out and "| 75-90 | 0 | 0 | 0 (0 %) |" in out
    # both targets lie beyond the take-off at 48.8 mm, within 100 mm of the inlet
    assert "| 50-100 | 2 | 4 | 2 (50 %) |" in out.split("path length")[1]
    # by take-off: both failures at the one at 48.8 mm, steep to the approach (>= 60 deg), so
    # a controller that never failed elsewhere would still be at 50 %
    line = "synthetic:test/16    at  48.8 mm,  53 deg, approach  75 deg: 1 target(s), 2 failed"
    assert line in out
    assert "2 of 2 failures at 1 take-offs; 2 of 4 episodes through one >= 60 deg" in out
    assert "were all others successes, SR 50.0 %" in out


def test_approach_turn_of_a_straight_and_a_bent_polyline():
    sys.path.insert(0, str(SCRIPT.parent))
    from take_off_failures import approach_turn

    # straight in along x, then 60 deg up at s = 10: the chord is the parent's own axis
    s = np.linspace(0.0, 10.0, 21)
    up = np.array([np.cos(np.pi / 3), np.sin(np.pi / 3), 0.0])
    pts = np.vstack([np.c_[s, 0 * s, 0 * s], [10.0, 0.0, 0.0] + np.outer(s[1:11], up)])
    assert abs(approach_turn(pts, 10.0, 10.0) - 60.0) < 1e-6
    # the parent arcs 30 deg toward the branch's side over its last 10 mm (the branch on the
    # inner side of the bend): the chord is 15 deg behind the end's tangent, so a 60 deg
    # take-off is 75 deg off the chord
    r = 10.0 / (np.pi / 6)
    th = np.linspace(0.0, np.pi / 6, 41)
    arc = np.c_[r * np.sin(th), r * (1.0 - np.cos(th)), 0 * th]
    branch_dir = np.array([0.0, 1.0, 0.0])  # the end's tangent (30 deg) turned 60 deg more
    pts = np.vstack([arc, arc[-1] + np.outer(np.linspace(0.5, 5.0, 10), branch_dir)])
    assert abs(approach_turn(pts, 10.0, 10.0) - 75.0) < 0.2


def test_a_runs_journal_is_read_like_a_results_file(tmp_path):
    # a run cut short leaves OUT/NAME.partial.jsonl: its finished episodes are grouped the same
    path = tmp_path / "expert_synthetic_test_s0.partial.jsonl"
    journal = Journal(path, {"agent": "expert"}, resume=False)
    for t in range(2):
        journal.add(Episode("synthetic:test/16", 0, t, t == 1, 0.0, 30, 4.0, 0.1, False, 0.0), {})
    journal.close(delete=False)
    with path.open("a", encoding="utf-8") as f:
        f.write('{"episode": {"case": "synthetic:test/16"')  # a line cut off by the kill
    out = subprocess.run(
        [sys.executable, str(SCRIPT), str(path)], capture_output=True, text=True, check=True
    ).stdout
    assert "synthetic:test/16    target  0: 1/2 failed" in out
    assert "| 53-60 | 1 | 2 | 1 (50 %) |" in out


def test_failures_are_placed_against_the_next_sharp_take_off(tmp_path):
    sys.path.insert(0, str(SCRIPT.parent))
    from take_off_failures import arclength, case_targets, default_config, load_tree

    cfg, case = default_config(), "synthetic:test/16"
    tree = load_tree(case)
    node = case_targets(tree, case, cfg.n_targets, cfg.target_min_distance_mm, 0.5)[0]
    length = float(arclength(tree.points[tree.path_to_inlet(int(node))])[-1])
    # target 0 lies beyond the 53 deg take-off at 48.8 mm; an initial path of 100 mm and RD
    # d put the tip at length - 100 d from the inlet, so RD = (length - end) / 100
    ends = {0: 47.0, 1: 20.0, 2: length}  # 1.8 mm before the take-off, far before, past it
    eps = [
        Episode(case, 0, t, False, (length - s) / 100.0, 400, 53.3, 0.1, False, 0.0)
        for t, s in ends.items()
    ]
    extra = {"episode_metrics": [{"initial_path_mm": 100.0} for _ in eps]}
    doc = make_results("expert", "synthetic", "test", {}, eps, extra)
    path = write_json_atomic(tmp_path / "r.json", doc)
    out = subprocess.run(
        [sys.executable, str(SCRIPT), str(path)], capture_output=True, text=True, check=True
    ).stdout
    assert "trial 0: ended at  47.0 mm | next at  48.8 mm ( -1.8 mm)" in out
    assert "within 5 mm before a take-off: 1; further before one: 1; none ahead: 1" in out
