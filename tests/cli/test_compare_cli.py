"""`coronarybench compare`: the paired-test table, --json, and bad input (one line, exit 2)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

from coronarybench.eval.results import Episode, make_results, write_json_atomic


def _write(path, successes, agent="a", dataset="synthetic"):
    eps = [
        Episode("c0", k, t, bool(ok), 0.0 if ok else 0.5, 30, 4.0 if ok else 53.3, 0.1, False, 0.0)
        for (k, t), ok in successes.items()
    ]
    cfg = {"task": {"max_steps": 400}, "protocol": {"seed": 0}}
    return write_json_atomic(path, make_results(agent, dataset, "test", cfg, eps))


def _pair(tmp_path):
    rng = np.random.default_rng(1)
    keys = [(k, t) for k in range(6) for t in range(4)]
    a = {key: rng.random() < 0.8 for key in keys}
    b = {key: rng.random() < 0.4 for key in keys}
    return _write(tmp_path / "a.json", a, "sac"), _write(tmp_path / "b.json", b, "td3"), a, b


def test_table(tmp_path, cli):
    pa, pb, a, b = _pair(tmp_path)
    code, out, err = cli(["compare", str(pa), str(pb)])
    assert code == 0 and err == ""
    ref = stats.ttest_rel([float(a[k]) for k in a], [float(b[k]) for k in a])
    sr_line = next(line for line in out.splitlines() if "SR" in line and "all pairs" in line)
    assert f"{ref.statistic:.2f}" in sr_line and f"{ref.pvalue:.3g}" in sr_line
    assert sr_line.split()[-1] == "24"  # n pairs
    assert "A: sac" in out and "B: td3" in out and "across trials" in out


def test_json_and_unmatched_warning(tmp_path, cli):
    pa, pb, a, b = _pair(tmp_path)
    pb = _write(tmp_path / "b.json", {k: v for k, v in b.items() if k[0] > 0}, "td3")
    code, out, err = cli(["compare", str(pa), str(pb), "--json"])
    assert code == 0
    doc = json.loads(out)
    assert doc["n_matched"] == 20 and doc["unmatched"] == [4, 0]
    assert doc["tests"][0]["metric"] == "SR" and doc["tests"][0]["n"] == 20
    assert err.startswith("warning: 4 episode(s) of")


def _bad_cases(tmp_path):
    notjson = tmp_path / "notjson.json"
    notjson.write_text("{")
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"schema": "something/1"}))
    vmr = _write(tmp_path / "vmr.json", {(0, 0): True, (1, 0): True}, dataset="vmr")
    apart = _write(tmp_path / "apart.json", {(9, 9): True})
    return {
        "missing": (tmp_path / "missing.json", "no such results file"),
        "not json": (notjson, "not valid JSON"),
        "schema": (other, "not a results file (schema 'something/1'"),
        "dataset": (vmr, "dataset 'synthetic' vs 'vmr'"),
        "no match": (apart, "no matched"),
    }


@pytest.mark.parametrize("case", ["missing", "not json", "schema", "dataset", "no match"])
def test_bad_input_exits_2(tmp_path, cli, case):
    good = _write(tmp_path / "good.json", {(0, 0): True, (1, 0): False})
    path, needle = _bad_cases(tmp_path)[case]
    code, out, err = cli(["compare", str(good), str(path)])
    lines = err.strip().splitlines()
    assert code == 2 and out == ""
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0]
    assert str(path) in lines[0]
