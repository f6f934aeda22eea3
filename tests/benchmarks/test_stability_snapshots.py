"""benchmarks/stability_snapshots.py: the erroring envs' pre-chunk states, saved and refilled."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from coronarybench.errors import InputError

from .conftest import fake_state, load_script

snapshots = load_script("stability_snapshots")


def _stats(chunk: int, batch: int) -> dict:
    err = {k: np.zeros((chunk, batch), bool) for k in ("nonfinite", "outside", "force")}
    return {
        "err": err,
        "pen": np.full((chunk, batch), 0.1),
        "case": np.arange(chunk * batch).reshape(chunk, batch) % 7,
        "target": np.ones((chunk, batch), int),
        "depth": np.arange(chunk)[:, None] + np.full((chunk, batch), 100),
        "action": np.arange(chunk * batch * 2, dtype=np.float32).reshape(chunk, batch, 2),
    }


def test_snapshots_keep_the_erroring_envs_and_refill_a_template_of_another_float(tmp_path):
    chunk, batch = 3, 5
    before = fake_state(1, batch)
    stats = _stats(chunk, batch)
    stats["err"]["outside"][2, 3] = True
    stats["err"]["force"][0, 1] = True  # not a kind asked for: not kept
    stats["pen"][:, 3] = [0.3, 0.8, 12.5]
    snaps = snapshots.Snapshots(("outside", "nonfinite"), limit=4)
    assert snaps.add(before, stats, first_step=40) == 1
    stats2 = _stats(chunk, batch)
    stats2["err"]["nonfinite"][0, [0, 2, 4]] = True
    assert snaps.add(fake_state(2, batch), stats2, first_step=43) == 3  # up to the limit of 4
    assert snaps.add(fake_state(3, batch), stats2, first_step=46) == 0
    path = str(tmp_path / "e.npz")
    snaps.save(path, {"impl": "warp", "chunk": chunk})
    assert [p.name for p in tmp_path.iterdir()] == ["e.npz"]  # written atomically
    meta, arrays, actions = snapshots.load(path)
    first = meta["snapshots"][0]
    assert (first["env"], first["step"], first["error_at"], first["case"]) == (3, 40, 2, 13 % 7)
    assert first["episode_step"] == 102 and first["pen_mm"] == [0.3, 0.8, 12.5]
    assert first["kinds"] == ["outside"] and meta["run"]["impl"] == "warp"
    assert [s["env"] for s in meta["snapshots"]] == [3, 0, 2, 4]
    assert actions.shape == (4, chunk, 2)
    np.testing.assert_array_equal(actions[0], stats["action"][:, 3])
    assert ".data.sim.data.efc_J" not in arrays  # an output of the next step
    template = fake_state(9, 4, jnp.float16)  # as float64 under x64: the floats are cast
    state = snapshots.fill(template, arrays, path)
    assert state.data.sim.data.qpos.dtype == jnp.float16
    want = before.data.sim.data.qpos[3].astype(jnp.float16)
    np.testing.assert_array_equal(state.data.sim.data.qpos[0], want)
    np.testing.assert_array_equal(state.data.sim.cand[1:], fake_state(2, batch).data.sim.cand[::2])
    assert state.data.sim.cand.dtype == jnp.int32
    np.testing.assert_array_equal(state.data.sim.data.efc_J, template.data.sim.data.efc_J)


def test_a_file_without_snapshots_or_of_another_size_is_refused(tmp_path):
    empty = str(tmp_path / "empty.npz")
    snapshots.Snapshots(("outside",), limit=4).save(empty, {})
    with pytest.raises(InputError, match="empty.npz.*no snapshots"):
        snapshots.load(empty)
    snaps = snapshots.Snapshots(("outside",), limit=4)
    stats = _stats(2, 3)
    stats["err"]["outside"][1, 0] = True
    snaps.add(fake_state(1, 3), stats, first_step=0)
    path = str(tmp_path / "one.npz")
    snaps.save(path, {})
    _, arrays, _ = snapshots.load(path)
    with pytest.raises(InputError, match=r"one.npz.*this run has"):
        snapshots.fill(fake_state(2, 2), arrays, path)
    bad = tmp_path / "bad.npz"
    bad.write_text("not a zip")
    with pytest.raises(InputError, match="bad.npz"):
        snapshots.load(str(bad))
