"""benchmarks/mjx_stability.py's --save-state / --load-state: what is kept, exactly, and errors."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from coronarybench.errors import InputError

from .conftest import fake_state, load_script

stability = load_script("mjx_stability")


def _carry(seed: int, n: int = 3):
    key = np.random.default_rng(seed + 100).integers(0, 100, (n, 2))
    return fake_state(seed, n), jnp.int32(seed), jnp.asarray(key, jnp.uint32)


def test_state_round_trip_keeps_state_fields_and_drops_derived_ones(tmp_path):
    path = str(tmp_path / "s.npz")
    saved = _carry(1)
    stability.save_state(path, saved, {"steps": 12, "calls": [{"steps": 12}]})
    assert [p.name for p in tmp_path.iterdir()] == ["s.npz"]  # written atomically
    with np.load(path) as f:
        assert f["[0].data.sim.cand"].dtype == np.int16  # narrowed on disk
        assert "[0].data.sim.data.efc_J" not in f.files  # an output of the next step
    fresh = _carry(2)
    (state, k, key), record = stability.load_state(path, fresh)
    assert record["steps"] == 12 and int(k) == 1
    assert key.dtype == jnp.uint32  # stored as int8, cast back exactly
    np.testing.assert_array_equal(key, saved[2])
    np.testing.assert_array_equal(state.data.sim.data.qpos, saved[0].data.sim.data.qpos)
    np.testing.assert_array_equal(state.obs, saved[0].obs)
    assert state.data.sim.cand.dtype == jnp.int32
    np.testing.assert_array_equal(state.data.sim.cand, saved[0].data.sim.cand)
    # not saved: the template's value stays
    np.testing.assert_array_equal(state.data.sim.data.efc_J, fresh[0].data.sim.data.efc_J)


def test_state_read_first_fills_after_the_file_is_gone(tmp_path):
    path = tmp_path / "s.npz"
    saved = _carry(1)
    stability.save_state(str(path), saved, {"steps": 12, "calls": []})
    leaves = stability.read_state(str(path))
    path.unlink()  # as a carried file is, by the next device call
    (state, k, _), record = stability.load_state(str(path), _carry(2), leaves)
    assert record["steps"] == 12 and int(k) == 1
    np.testing.assert_array_equal(state.data.sim.data.qpos, saved[0].data.sim.data.qpos)


def test_count_exits_on_a_missing_state_before_it_builds_anything(tmp_path):
    missing = str(tmp_path / "gone.npz")
    with pytest.raises(SystemExit, match=r"gone\.npz.*not a saved stability state"):
        stability.main(["--load-state", missing, "--batch", "2", "--total", "8"])


def test_load_state_rejects_another_batch_and_a_bad_file(tmp_path):
    path = str(tmp_path / "s.npz")
    stability.save_state(path, _carry(1, n=3), {"steps": 0, "calls": []})
    with pytest.raises(InputError, match=r"s\.npz.*another --batch"):
        stability.load_state(path, _carry(2, n=4))
    bad = tmp_path / "bad.npz"
    bad.write_text("not a zip")
    with pytest.raises(InputError, match="bad.npz"):
        stability.load_state(str(bad), _carry(2))


def test_error_records_say_where_each_error_was(capsys):
    chunk, batch = 3, 4
    err = {k: np.zeros((chunk, batch), bool) for k in stability.ERROR_KINDS}
    err["outside"][1, 2] = True
    err["force"][1, 2] = True
    err["force"][2, 0] = True
    stats = {
        "err": err,
        "case": np.arange(chunk * batch).reshape(chunk, batch) % 5,
        "target": np.ones((chunk, batch), int),
        "depth": np.full((chunk, batch), 150),
        "pen": np.full((chunk, batch), 0.1),
    }
    stats["pen"][1, 2] = 12.5
    rec = stability.error_records(stats, first_step=40)
    assert [(r["step"], r["env"], r["case"]) for r in rec] == [(41, 2, 1), (42, 0, 3)]
    assert rec[0]["kinds"] == ["outside", "force"] and rec[0]["pen_mm"] == 12.5
    assert rec[1]["kinds"] == ["force"] and rec[1]["episode_step"] == 150
    stability.print_error_table(rec)
    out = capsys.readouterr().out
    assert "| 101-200 | 0 | 1 | 2 |" in out
    assert "outside: cases (errors) 1 (1)" in out


def test_stopper_stops_on_a_signal_a_stop_file_or_the_wall_clock(tmp_path):
    import os
    import signal

    handlers = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        stop = stability.Stopper(max_wall=3600.0, stop_file=str(tmp_path / "stop"))
        assert stop.reason is None
        (tmp_path / "stop").touch()
        assert "stop file" in stop.reason
        stop = stability.Stopper(max_wall=3600.0)
        os.kill(os.getpid(), signal.SIGTERM)  # handled: the process goes on
        assert stop.reason == "SIGTERM"
        stop = stability.Stopper(max_wall=0.0)
        assert stop.reason == "--max-wall 0 s"
    finally:
        for s, h in handlers.items():
            signal.signal(s, h)
