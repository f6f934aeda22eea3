"""benchmarks/take_off_failures.py: failures grouped by the sharpest side-branch take-off."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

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
