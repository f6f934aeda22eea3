"""`coronarybench run`: a tiny evaluation writes a valid results file; bad input exits 2.

Learned agents (--checkpoint, --train-steps) and the MJX backend: one subprocess runs the
MJX evaluation (a short wire keeps its compile at ~30-60 s on 2 cores); training is tested
through `_train_policy` on PointReach (the CLI's MJX training compiles for minutes on CPU).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from coronarybench.errors import InputError
from coronarybench.eval.results import file_sha256, load_results

SHORT_WIRE = ["--set", "sim_wire_length_mm=25", "--set", "sim_segment_max_mm=12"]


def test_tiny_run_writes_results(tmp_path, cli):
    argv = ["run", "--agent", "expert", "--dataset", "shape:straight", "--cases", "1"]
    argv += ["--targets", "2", "--trials", "1", "--max-steps", "30", "--motion", "static"]
    argv += ["--set", "random_initial_rotation=false", "--out", str(tmp_path / "res"), "--quiet"]
    argv += ["--agent-set", "patience=6"]
    code, out, err = cli(argv)
    assert code == 0, err
    files = list((tmp_path / "res").glob("*.json"))
    assert [f.name for f in files] == ["expert_shape-straight_test_s0.json"]
    doc = load_results(files[0])
    assert doc["agent"] == "expert" and doc["dataset"] == "shape:straight"
    assert len(doc["episodes"]) == 2 and {e.target for e in doc["episodes"]} == {0, 1}
    assert doc["summary"]["success_rate"] == 1.0 and doc["summary"]["sim_errors"] == 0
    assert doc["config"]["task"]["max_steps"] == 30 and doc["config"]["task"]["w_tar"] == 5.0
    assert doc["config"]["protocol"]["cases"] == ["shape:straight"]
    assert doc["config"]["agent"] == {"patience": 6}
    assert all(0 < e.steps < 30 for e in doc["episodes"])
    extra = doc["episode_metrics"]
    assert len(extra) == 2 and all(0.0 <= x["wall_contact_fraction"] <= 1.0 for x in extra)
    assert all(x["waypoints_passed"] == x["n_waypoints"] for x in extra)  # successes pass all
    from coronarybench.agents.expert import TRY_STATS

    assert all(set(x["agent_stats"]) == set(TRY_STATS) for x in extra)  # the expert's counters
    assert "success rate" in out and "100.0%" in out
    assert not [p for p in os.listdir(tmp_path / "res") if p.endswith(".tmp")]


@pytest.mark.parametrize(
    "extra,needle",
    [
        (["--agent", "nope"], "unknown agent"),
        (["--dataset", "shape:nope"], "unknown shape"),
        (["--case", "shape:curved"], "unknown case"),
        (["--targets", "16"], "at most 15 targets"),
        (["--set", "bogus=1"], "unknown field"),
        (["--agent", "sac"], "needs --checkpoint FILE (a trained policy) or --train-steps N"),
        (["--agent", "td3", "--checkpoint", "x", "--train-steps", "8"], "not both"),
        (["--agent", "td3", "--train-steps", "0"], "must be >= 1"),
        (["--agent", "expert", "--train-steps", "8"], "are for sac, td3"),
        (["--agent", "td3", "--checkpoint", "nope.msgpack"], "no such agent file"),
        (["--agent", "expert", "--backend", "mjx"], "no functional policy"),
        (["--backend", "mjx", "--video", "v.mp4"], "use --backend cpu"),
        (["--agent", "cem-mpc"], "use --backend mjx"),
        (["--backend", "mjx", "--batch", "0"], "must be >= 1"),
        (["--agent-set", "bogus=1"], "unexpected keyword argument 'bogus'"),
        (["--agent", "cem-mpc", "--agent-set", "elites=99"], "elites"),
        (["--agent", "td3", "--checkpoint", "x", "--agent-set", "tau=1"], "--train-set"),
        (["--max-wall", "60"], "needs --backend mjx"),
        (["--agent", "random", "--backend", "mjx", "--max-wall", "0"], "positive number"),
    ],
)
def test_bad_input_exits_2(tmp_path, cli, monkeypatch, extra, needle):
    monkeypatch.delenv("XLA_FLAGS", raising=False)  # the mjx options set it; restore after
    argv = ["run", "--dataset", "shape:straight", "--out", str(tmp_path), *extra]
    code, _, err = cli(argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0]


def test_unwritable_out_exits_2(tmp_path, cli):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = cli(["run", "--dataset", "shape:straight", "--out", str(blocker / "d")])
    assert code == 2 and "not writable" in err and len(err.strip().splitlines()) == 1


@pytest.mark.skipif(
    os.environ.get("MUJOCO_GL") not in ("egl", "osmesa"),
    reason="headless rendering needs MUJOCO_GL=egl (libegl1) or osmesa (libosmesa6)",
)
def test_video_of_first_episode(tmp_path, cli):
    import cv2

    argv = ["run", "--dataset", "shape:straight", "--targets", "1", "--trials", "1"]
    argv += ["--max-steps", "4", "--motion", "static", "--out", str(tmp_path), "--quiet"]
    code, _, err = cli([*argv, "--video", str(tmp_path / "ep.mp4")])
    assert code == 0, err
    cap = cv2.VideoCapture(str(tmp_path / "ep.mp4"))
    assert cap.get(cv2.CAP_PROP_FRAME_COUNT) == 5  # reset + 4 steps


def test_parallel_workers_give_the_serial_records(tmp_path, cli):
    """--workers 2 runs episodes in other processes; the records (seeded per episode) and
    their order equal the serial run's."""
    base = ["run", "--agent", "expert", "--dataset", "shape:curved", "--targets", "3"]
    base += ["--trials", "1", "--max-steps", "12", "--quiet"]
    docs = []
    for workers in ("1", "2"):
        out = tmp_path / f"w{workers}"
        code, _, err = cli([*base, "--workers", workers, "--out", str(out)])
        assert code == 0, err
        docs.append(load_results(next(out.glob("*.json"))))
    keep = ("case", "target", "trial", "success", "relative_distance", "steps", "sim_error")
    rows = [[tuple(getattr(e, k) for k in keep) for e in d["episodes"]] for d in docs]
    assert rows[0] == rows[1] and len(rows[0]) == 3
    assert docs[0]["episode_metrics"] == docs[1]["episode_metrics"]


def test_resume_skips_journaled_episodes(tmp_path, cli):
    """An interrupted run leaves OUT/NAME.partial.jsonl; --resume runs only the rest and the
    records equal an uninterrupted run's; the journal is gone afterwards."""
    base = ["run", "--agent", "expert", "--dataset", "shape:straight", "--targets", "3"]
    base += ["--trials", "1", "--max-steps", "10", "--quiet"]
    code, _, err = cli([*base, "--out", str(tmp_path / "full")])
    assert code == 0, err
    full = load_results(tmp_path / "full" / "expert_shape-straight_test_s0.json")
    # Fake an interruption after two episodes: a journal holding them (and a cut-off line).
    out = tmp_path / "resumed"
    out.mkdir()
    lines = (tmp_path / "full").glob("*.jsonl")
    assert not list(lines)
    import json
    from dataclasses import asdict

    head = {"agent": "expert", **full["config"]}
    head["protocol"] = {k: v for k, v in head["protocol"].items() if k != "workers"}
    rows = [json.dumps({"config": head})]
    for ep, extra in list(zip(full["episodes"], full["episode_metrics"], strict=True))[:2]:
        rows.append(json.dumps({"episode": asdict(ep), "extra": extra}))
    rows.append('{"episode": {"case": "shape:str')
    (out / "expert_shape-straight_test_s0.partial.jsonl").write_text("\n".join(rows))
    code, _, err = cli([*base, "--out", str(out), "--resume"])
    assert code == 0, err
    again = load_results(out / "expert_shape-straight_test_s0.json")
    # Compute times differ from run to run; everything else is the same.
    strip = [dict(asdict(e), compute_time_s=0) for e in full["episodes"]]
    assert [dict(asdict(e), compute_time_s=0) for e in again["episodes"]] == strip
    assert again["episodes"][:2] == full["episodes"][:2]  # taken from the journal
    assert not list(out.glob("*.jsonl"))
    # A journal of another config is refused with one error line.
    (out / "expert_shape-straight_test_s0.partial.jsonl").write_text(rows[0] + "\n")
    code, _, err = cli([*base, "--max-steps", "11", "--out", str(out), "--resume"])
    assert code == 2 and "another config" in err


# ----------------------------------------------------------------------------- learned agents
def _td3_file(path):
    """An untrained TD3 policy of CoronaryNav's observation size, saved as an agent file."""
    import jax

    from coronarybench.agents.learned import LearnedAgent
    from coronarybench.agents.td3 import TD3, default_config
    from coronarybench.tasks.config import default_config as nav_config

    n = nav_config().obs_size
    learner = TD3(n, 2, default_config(hidden=(8, 8)))
    params = learner.policy_params(learner.init(jax.random.PRNGKey(0)))
    LearnedAgent("td3", params, n, 2, learner.config.to_dict()).save(path)
    return path


def test_mjx_backend_gives_the_cpu_records(tmp_path, cli):
    """--backend mjx (a subprocess: the CLI sets XLA_FLAGS itself before JAX starts) writes
    the CPU path's schema, and with the same checkpoint, seeds and no roll the same episodes
    (float32 vs float64: RD within 1e-3)."""
    ckpt = str(_td3_file(tmp_path / "td3.msgpack"))
    base = ["run", "--agent", "td3", "--checkpoint", ckpt, "--dataset", "shape:straight"]
    base += ["--targets", "2", "--trials", "1", "--max-steps", "3", "--motion", "static"]
    base += ["--set", "random_initial_rotation=false", *SHORT_WIRE, "--quiet"]
    code, _, err = cli([*base, "--out", str(tmp_path / "cpu")])
    assert code == 0, err
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    # --max-wall runs the batch in chunks (a generous budget: all episodes finish)
    argv = [sys.executable, "-m", "coronarybench.cli", *base, "--backend", "mjx", "--batch", "4"]
    argv += ["--max-wall", "3600"]
    proc = subprocess.run(
        [*argv, "--out", str(tmp_path / "mjx")], env=env, capture_output=True, text=True,
        timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-4000:]
    name = "td3_shape-straight_test_s0.json"
    cpu = json.loads((tmp_path / "cpu" / name).read_text())
    mjx_file = tmp_path / "mjx" / name.replace(".json", "_mjx.json")
    mjx = json.loads(mjx_file.read_text())
    load_results(mjx_file)  # a valid results file
    assert set(cpu) | {"timing"} == set(mjx) and set(cpu["summary"]) == set(mjx["summary"])
    assert mjx["config"]["protocol"]["backend"] == "mjx" and mjx["config"]["protocol"]["batch"] == 4
    assert mjx["timing"]["compile_s"] > 0 and mjx["timing"]["batches"] == 1
    assert mjx["config"]["task"] == cpu["config"]["task"]
    sha = file_sha256(ckpt)
    assert cpu["training"] == mjx["training"] and mjx["training"]["checkpoint"]["sha256"] == sha
    assert mjx["training"]["env_steps"] == -1  # a bare agent file: provenance unknown
    assert cpu["config"]["agent"] == mjx["config"]["agent"] == {"checkpoint": ckpt, "sha256": sha}
    assert len(mjx["episodes"]) == 2
    for a, b in zip(cpu["episodes"], mjx["episodes"], strict=True):
        assert set(a) == set(b)
        for k in ("case", "target", "trial", "steps", "success", "sim_error"):
            assert a[k] == b[k], k
        for k in ("relative_distance", "procedure_time_s", "max_tip_force_n"):
            assert b[k] == pytest.approx(a[k], abs=1e-3), k
    for a, b in zip(cpu["episode_metrics"], mjx["episode_metrics"], strict=True):
        assert set(a) == set(b) and a["sim_error_reason"] == b["sim_error_reason"]
        assert b["initial_path_mm"] == pytest.approx(a["initial_path_mm"], abs=1e-3)


def test_max_wall_keeps_the_journal_and_writes_no_results(tmp_path, cli, monkeypatch):
    """Episodes left when --max-wall runs out: one error line naming the journal, exit 2, no
    results file; the finished episode stays in the journal for --resume."""
    import coronarybench.eval.functional as functional
    from coronarybench.cli.run import EXTRA_METRICS
    from coronarybench.eval.results import Episode

    monkeypatch.delenv("XLA_FLAGS", raising=False)
    monkeypatch.setenv("CORONARYBENCH_COMPILE_CACHE", "off")
    seen = {}

    def cut_short(env, policy, init_carry, protocol, names, **kw):
        seen.update(kw)
        ep = Episode(names[0], 0, 0, True, 0.0, 5, 0.7, 0.1, False, 0.0)
        kw["on_episode"](ep, {k: 0.0 for k in EXTRA_METRICS} | {"sim_error_reason": ""})
        kw["timings"]["unfinished"] = protocol.n_episodes - 1
        return [ep]

    monkeypatch.setattr(functional, "evaluate_functional", cut_short)
    argv = ["run", "--agent", "random", "--backend", "mjx", "--dataset", "shape:straight"]
    argv += [
        "--targets",
        "3",
        "--trials",
        "1",
        "--max-wall",
        "5",
        "--quiet",
        "--out",
        str(tmp_path),
    ]
    code, _, err = cli(argv)
    assert code == 2 and "2 of 3 episodes unfinished after 5 s" in err and "--resume" in err
    assert seen["max_wall_s"] == 5.0 and seen["chunk"] >= 1
    assert not list(tmp_path.glob("*.json"))
    (journal,) = tmp_path.glob("*.partial.jsonl")
    assert len(journal.read_text().splitlines()) == 2  # the config line and the one episode


def test_train_configs_from_options():
    from coronarybench.cli.training import train_configs as _train_configs

    cfg, learner = _train_configs("sac", 100, 4, 7, {"hidden": "32,16", "warmup_steps": 8})
    assert (cfg.total_env_steps, cfg.num_envs, cfg.seed, cfg.warmup_steps) == (100, 4, 7, 8)
    assert cfg.replay_capacity == 128  # every transition fits: 13 iterations of 4 x 8
    assert learner == {"hidden": (32, 16)}
    cfg, learner = _train_configs("td3", 10**8, 64, 0, {"hidden": 64, "seed": 3})
    assert cfg.replay_capacity == 1_000_000 and cfg.seed == 3 and learner == {"hidden": (64,)}
    with pytest.raises(InputError, match="unknown field 'bogus'"):
        _train_configs("td3", 10, 2, 0, {"bogus": 1})
    with pytest.raises(InputError, match="unknown field 'init_alpha'"):
        _train_configs("td3", 10, 2, 0, {"init_alpha": 0.1})  # a SAC field


def _fake_nav(monkeypatch) -> list[dict]:
    """CoronaryNavMjx replaced by the easy PointReach (two named cases); its kwargs, per env."""
    import coronarybench.tasks.coronary_nav_mjx as nav_mjx
    from coronarybench.tasks.cases import CaseSet
    from coronarybench.tasks.point_reach import PointReach

    made = []

    class FakeNav(PointReach):
        def __init__(self, **kwargs):
            super().__init__(easy=True)
            self.cases = CaseSet(["a", "b"], [None, None])
            made.append(kwargs)

    monkeypatch.setattr(nav_mjx, "CoronaryNavMjx", FakeNav)
    return made


def test_train_only_writes_the_policy_and_no_results(tmp_path, cli, monkeypatch):
    """--train-only trains (on the fake env) into --log-dir and stops: no results file."""
    import coronarybench.sim.mjx_xla as mjx_xla

    monkeypatch.setattr(mjx_xla, "cpu_backend_env", lambda: {})  # in-process: leave JAX be
    monkeypatch.setattr(mjx_xla, "enable_compilation_cache", lambda: None)
    made = _fake_nav(monkeypatch)
    argv = ["run", "--agent", "td3", "--dataset", "synthetic", "--train-steps", "16"]
    argv += ["--num-envs", "2", "--log-dir", str(tmp_path / "log"), "--out", str(tmp_path / "res")]
    for kv in ("chunk_steps=2", "warmup_steps=4", "batch_size=4", "hidden=8,8", "eval_episodes=0"):
        argv += ["--train-set", kv]
    code, _, err = cli([*argv, "--train-only", "--quiet"])
    assert code == 0, err
    assert "policy:" in err and (tmp_path / "log/policy.msgpack").is_file()
    assert json.loads((tmp_path / "log/policy.json").read_text())["env_steps"] == 16
    assert made[0]["split"] == "train" and not list((tmp_path / "res").glob("*.json"))
    code, _, err = cli(["run", "--agent", "expert", "--train-only", "--out", str(tmp_path)])
    assert code == 2 and "--train-only" in err


def test_train_policy_writes_policy_and_its_record(tmp_path, monkeypatch):
    """Training (PointReach standing in for CoronaryNavMjx) saves policy.msgpack and its
    training block in policy.json; --checkpoint reads that block back (or a training
    checkpoint's counters, or nothing for a bare file); a resume of a finished run keeps it."""
    import shutil

    from coronarybench.cli.training import checkpoint_training as _checkpoint_training
    from coronarybench.cli.training import train_policy as _train_policy

    made = _fake_nav(monkeypatch)
    settings = {"chunk_steps": 2, "updates_per_chunk": 1, "warmup_steps": 4, "batch_size": 4}
    settings |= {"hidden": "8,8", "eval_episodes": 2, "log_every": 8}
    env_args = {"dataset": "synthetic", "split": "train", "n_cases": None, "max_steps": 5}
    log = tmp_path / "log"
    agent, policy, block, cfg = _train_policy("td3", 16, env_args, 2, log, False, settings, 0, None)
    assert made == [env_args] and policy == log / "policy.msgpack"
    assert agent.learner.obs_size == 4 and agent.learner.config.hidden == (8, 8)
    assert (block["env_steps"], block["updates"]) == (16, 3)  # 4 iterations, 1 of warm-up
    assert block["device"].startswith("cpu") and block["wall_time_s"] > 0
    assert block["checkpoint"] == {"path": str(policy), "sha256": file_sha256(policy)}
    assert block["train_dataset"] == "synthetic" and block["train_split"] == "train"
    assert cfg["train"]["replay_capacity"] == 16 and cfg["train_cases"] == ["a", "b"]
    assert cfg["learner"]["hidden"] == [8, 8] and cfg["train"]["num_envs"] == 2
    assert _checkpoint_training(policy) == json.loads(json.dumps(block))
    ckpt = _checkpoint_training(log / "checkpoint.msgpack")
    assert (ckpt["env_steps"], ckpt["updates"], ckpt["device"]) == (16, 3, "unknown")
    bare = shutil.copy(policy, tmp_path / "bare.msgpack")
    assert _checkpoint_training(bare)["env_steps"] == -1
    assert _checkpoint_training(bare)["checkpoint"]["sha256"] == block["checkpoint"]["sha256"]
    again = _train_policy("td3", 16, env_args, 2, log, True, settings, 0, None)
    assert again[2] == json.loads(json.dumps(block))  # same weights: the first run's record
    # A stale record (another file's hash) is not used.
    side = json.loads((log / "policy.json").read_text())
    side["checkpoint"]["sha256"] = "0" * 64
    (log / "policy.json").write_text(json.dumps(side))
    assert _checkpoint_training(policy)["env_steps"] == -1
