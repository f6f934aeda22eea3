"""A training run's files: the checkpoint (every leaf of the loop state) and the CSV log.

``checkpoint.msgpack`` (flax.serialization msgpack) holds ``format``, ``counters``
(iteration, env steps, updates), ``meta`` (the learner name, learner and loop configs and
sizes, as JSON) and ``leaves``: every leaf of the loop state in `jax.tree.leaves` order (the
learner state's first), keyed by their index. The checkpoint is written to a temporary file
then ``os.replace``d and a log row is one write, so a killed run leaves neither half a
checkpoint nor half a row.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization

from coronarybench.errors import InputError

if TYPE_CHECKING:
    from coronarybench.agents.train import Learner, LoopState, TrainConfig

# Loop-config fields that shape the saved state: a resumed run must use the same values.
STATE_FIELDS = ("num_envs", "chunk_steps", "updates_per_chunk", "warmup_steps", "replay_capacity")


def run_meta(learner: Learner, cfg: TrainConfig) -> dict[str, Any]:
    """The configs and sizes of a run, as a checkpoint reads them back (JSON round trip)."""
    meta = {"learner": learner.name, "learner_config": learner.config.to_dict()}
    meta |= {"obs_size": learner.obs_size, "action_size": learner.action_size}
    return json.loads(json.dumps({**meta, "train": asdict(cfg)}))


def save_checkpoint(path: Path, loop: LoopState, counters: dict[str, int], meta: dict) -> None:
    """Write every leaf of `loop` plus counters and configs, atomically (tmp + os.replace)."""
    leaves = jax.device_get(jax.tree.leaves(loop))
    blob = {
        "format": 1,
        "counters": counters,
        "meta": json.dumps(meta, sort_keys=True),
        "leaves": {str(i): np.asarray(x) for i, x in enumerate(leaves)},
    }
    tmp = path.with_suffix(".tmp")
    tmp.write_bytes(serialization.msgpack_serialize(blob))
    os.replace(tmp, path)


def read_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """The raw checkpoint: {"counters", "meta" (configs), "leaves"}."""
    blob = serialization.msgpack_restore(Path(path).read_bytes())
    return {**blob, "meta": json.loads(blob["meta"])}


def restore_loop(path: Path, blob: dict[str, Any], template: LoopState) -> LoopState:
    """The checkpoint's arrays in the structure of `template` (shapes and dtypes checked)."""
    leaves, treedef = jax.tree.flatten(template)
    saved = blob["leaves"]
    if len(saved) != len(leaves):
        raise InputError(path, f"checkpoint has {len(saved)} arrays, the run expects {len(leaves)}")
    out = []
    for i, ref in enumerate(leaves):
        x = np.asarray(saved[str(i)])
        if x.shape != ref.shape or x.dtype != ref.dtype:
            raise InputError(
                path, f"array {i} is {x.dtype}{x.shape}, expected {ref.dtype}{ref.shape}"
            )
        out.append(jnp.asarray(x))
    return jax.tree.unflatten(treedef, out)


def check_resumable(path: Path, saved: dict, now: dict) -> None:
    """Raise unless the checkpoint's meta `saved` has the learner and state-shaping configs."""
    same = saved["learner"] == now["learner"] and saved["learner_config"] == now["learner_config"]
    same = same and all(saved["train"][k] == now["train"][k] for k in STATE_FIELDS + ("seed",))
    if not same:
        raise InputError(path, "checkpoint was written with another learner or loop config")


def truncate_csv(path: Path, env_steps: int) -> None:
    """Drop rows logged after the checkpoint (a killed run may have logged past it)."""
    if not path.exists():
        return
    lines = path.read_text().splitlines(keepends=True)
    keep = lines[:1] + [ln for ln in lines[1:] if int(float(ln.split(",")[0])) <= env_steps]
    tmp = path.with_suffix(".tmp")
    tmp.write_text("".join(keep))
    os.replace(tmp, path)


def append_row(path: Path, row: dict[str, float]) -> None:
    """Append one log row (with the header line if the file is new or empty)."""
    new = not path.exists() or path.stat().st_size == 0
    text = (",".join(row) + "\n" if new else "") + ",".join(f"{v:.6g}" for v in row.values())
    with open(path, "a") as f:  # one write per row: a reader never sees half a row
        f.write(text + "\n")
        f.flush()
