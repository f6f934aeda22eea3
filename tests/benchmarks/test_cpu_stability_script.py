"""benchmarks/cpu_stability.py --compare: runs of the same episodes side by side."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from coronarybench.eval.results import write_json_atomic

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "cpu_stability.py"


def _run(path: Path, settings: list[str], episodes: list[tuple[int, str, bool, bool]]) -> str:
    eps = [
        {"episode": i, "case": "c", "steps": n, "why": why, "success": ok, "cut": cut}
        for i, (n, why, ok, cut) in enumerate(episodes)
    ]
    write_json_atomic(path, {"episodes": eps, "settings": settings})
    return str(path)


def test_compare_tabulates_each_episode(tmp_path):
    a = _run(
        tmp_path / "a.json",
        [],
        [(183, "wall force 2.6 N over the limit", False, False), (400, "", False, False)],
    )
    b = _run(
        tmp_path / "b.json", ["motion=static"], [(57, "", True, False), (203, "", False, True)]
    )
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--compare", a, b, "--first", "3"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "| default | **183** | 400 | - | 1 / 2 |" in out
    assert "| `--set motion=static` | success | (203) | - | 0 / 2 |" in out
