"""benchmarks/leaderboard.py: the leaderboard goes into its marked section of a document."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from coronarybench.eval.results import Episode, make_results, write_json_atomic

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "leaderboard.py"


def _results(path: Path, agent: str, successes: int) -> Path:
    eps = [
        Episode("c0", k, 0, k < successes, 0.0 if k < successes else 0.4, 30, 4.0, 0.1, False, 0.0)
        for k in range(4)
    ]
    return write_json_atomic(path, make_results(agent, "synthetic", "test", {}, eps))


def _script(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True)


def test_section_is_written_then_replaced(tmp_path):
    doc = tmp_path / "b.md"
    doc.write_text("# benchmarks\n\nintro\n")
    a, b = _results(tmp_path / "a.json", "expert", 4), _results(tmp_path / "b.json", "sac", 1)
    proc = _script("--section", "t1", "--doc", str(doc), str(a), str(b))
    assert proc.returncode == 0, proc.stderr
    text = doc.read_text()
    assert text.startswith("# benchmarks\n\nintro\n")
    assert text.count("<!-- leaderboard:t1 -->") == 1 and "| expert |" in text and "| sac |" in text
    assert "100.0" in text and "25.0" in text  # SR in % from the episodes
    doc.write_text(text + "\n## after\n")
    assert _script("--section", "t1", "--doc", str(doc), str(a)).returncode == 0
    again = doc.read_text()
    assert "| sac |" not in again and "| expert |" in again and again.endswith("## after\n")
    assert again.count("<!-- /leaderboard:t1 -->") == 1


def test_bad_input_leaves_the_document(tmp_path):
    doc = tmp_path / "b.md"
    doc.write_text("keep\n")
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    proc = _script("--section", "t1", "--doc", str(doc), str(bad))
    assert proc.returncode == 2 and "error:" in proc.stderr and doc.read_text() == "keep\n"
    assert _script("--section", "a b", "--doc", str(doc), str(bad)).returncode == 2
