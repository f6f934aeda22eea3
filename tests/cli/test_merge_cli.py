"""`coronarybench merge`: the merged file and its table, and bad input (one line, exit 2)."""

from __future__ import annotations

from coronarybench.eval.results import Episode, make_results, write_json_atomic


def _write(path, case, successes):
    eps = [Episode(case, k, 0, ok, 0.0, 30, 4.0, 0.1, False, 0.0) for k, ok in enumerate(successes)]
    cfg = {"task": {}, "protocol": {"cases": [case], "targets": 3, "trials": 1, "seed": 0}}
    return write_json_atomic(path, make_results("expert", "synthetic", "test", cfg, eps))


def test_merge_cli_writes_the_file_and_exits_2_on_bad_input(tmp_path, cli):
    a = _write(tmp_path / "a.json", "synthetic:test/0", [True, False, True])
    b = _write(tmp_path / "b.json", "synthetic:test/1", [True, True, True])
    out = tmp_path / "m.json"
    code, stdout, err = cli(["merge", str(a), str(b), "--out", str(out)])
    assert code == 0 and out.exists() and "| 6 | 83.3" in stdout and "merged 2 files" in err
    code, _, err = cli(["merge", str(a), str(a), "--out", str(tmp_path / "n.json")])
    assert code == 2 and "a.json" in err and not (tmp_path / "n.json").exists()
