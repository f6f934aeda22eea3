"""Snapshots of the envs that hit a sim error in a stability count, for a replay elsewhere.

`benchmarks/mjx_stability.py --save-errors FILE` keeps, for each env with an error of the kinds
asked (default: outside the lumen, non-finite), its state before the chunk of control steps in
which the error came and the chunk's actions for it. `benchmarks/mjx_replay.py FILE` runs those
chunks again, on another MJX implementation or in float64, so that an error seen on the GPU
(MJWarp, float32) can be told apart from the model's own behaviour.

Only MuJoCo's integration state of `mjx.Data` is kept (`STATE_FIELDS`); the rest of the env
state (wall pieces, candidates, task info, the auto-reset key) whole. mjx_stability.py's
--save-state keeps the same leaves of the whole batch.
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

DATA = ".data.sim.data."
# MuJoCo's integration state (mj_getState's mjSTATE_INTEGRATION). Everything else in mjx.Data
# (constraint rows, mass matrix, contacts: 90 % of its size) is an output of the next mjx.step.
STATE_FIELDS = (
    "time qpos qvel act ctrl qacc_warmstart mocap_pos mocap_quat xfrc_applied qfrc_applied"
).split()


def kept(name: str) -> bool:
    """Whether a leaf (its key path) is saved: not an output of the next mjx.step."""
    return DATA not in name or name.split(DATA, 1)[1] in STATE_FIELDS


def env_leaves(state: Any, envs: np.ndarray) -> dict[str, np.ndarray]:
    """The kept leaves of a batched env state (leading axis: env) at rows `envs`, as numpy."""
    import jax

    out = {}
    for k, x in jax.tree_util.tree_flatten_with_path(state)[0]:
        name = jax.tree_util.keystr(k)
        if kept(name):
            out[name] = np.asarray(x[envs])  # indexed where it lives: a few rows come over
    return out


class Snapshots:
    """Pre-chunk states and chunk actions of erroring envs, up to `limit` in all."""

    def __init__(self, kinds: tuple[str, ...], limit: int) -> None:
        self.kinds, self.limit = kinds, limit
        self.leaves: list[dict[str, np.ndarray]] = []
        self.actions: list[np.ndarray] = []
        self.meta: list[dict[str, Any]] = []

    def add(self, before: Any, stats: dict[str, Any], first_step: int) -> int:
        """Keep the envs of this chunk (numpy `stats`, (chunk, batch) arrays, with "action"
        (chunk, batch, 2)) whose errors are of `kinds`; `before` is the batch's env state
        before the chunk. Returns how many were kept."""
        err = np.zeros(np.shape(stats["pen"]), bool)
        for kind in self.kinds:
            err |= np.asarray(stats["err"][kind])
        envs = np.flatnonzero(err.any(0))[: max(self.limit - len(self.meta), 0)]
        if envs.size == 0:
            return 0
        self.leaves.append(env_leaves(before, envs))
        self.actions.append(np.swapaxes(np.asarray(stats["action"])[:, envs], 0, 1))
        for env in envs:
            t = int(np.flatnonzero(err[:, env])[0])
            self.meta.append(
                {
                    "env": int(env),
                    "step": first_step,  # the count's control step of the chunk's first step
                    "error_at": t,  # the chunk's step (0-based) of the first such error
                    "case": int(stats["case"][t, env]),
                    "target": int(stats["target"][t, env]),
                    "episode_step": int(stats["depth"][t, env]),  # of the error's step
                    "pen_mm": [float(p) for p in np.asarray(stats["pen"])[:, env]],
                    "kinds": [k for k in self.kinds if stats["err"][k][t, env]],
                }
            )
        return int(envs.size)

    def save(self, path: str, run: dict[str, Any]) -> int:
        """Write the snapshots (stacked over envs) and `run` (the count's settings) to `path`
        atomically; returns the file's size."""
        names = self.leaves[0].keys() if self.leaves else ()
        arrays = {n: np.concatenate([lv[n] for lv in self.leaves]) for n in names}
        arrays["__actions__"] = (
            np.concatenate(self.actions) if self.actions else np.zeros((0, 0, 2), np.float32)
        )
        meta = {"run": run, "snapshots": self.meta}
        tmp = path + ".tmp.npz"
        np.savez_compressed(tmp, __meta__=np.asarray(json.dumps(meta)), **arrays)
        os.replace(tmp, path)
        return os.path.getsize(path)


def load(path: str) -> tuple[dict[str, Any], dict[str, np.ndarray], np.ndarray]:
    """(meta, {leaf: (n, ...)}, actions (n, chunk, 2)) of a --save-errors file."""
    from coronarybench.errors import InputError

    try:
        with np.load(path) as f:
            arrays = {k: f[k] for k in f.files}
        meta = json.loads(str(arrays.pop("__meta__")))
        actions = arrays.pop("__actions__")
    except (OSError, ValueError, KeyError) as e:
        raise InputError(path, f"not a --save-errors file ({e})") from e
    if not meta["snapshots"]:
        raise InputError(path, "holds no snapshots (no error of the kinds asked)")
    return meta, arrays, actions


def fill(template: Any, arrays: dict[str, np.ndarray], source: str) -> Any:
    """`template` (a fresh pytree of the saved one's shapes) with the saved leaves (by key
    path), cast to the template's dtypes: integers saved narrowed come back exactly, and a
    float32 state replays in float64. A kept leaf missing, an extra one or another shape or
    kind is an InputError naming `source`."""
    import jax
    import jax.numpy as jnp

    from coronarybench.errors import InputError

    leaves, tree = jax.tree_util.tree_flatten_with_path(template)
    out, left = [], dict(arrays)
    for k, x in leaves:
        name = jax.tree_util.keystr(k)
        if name not in left:
            if kept(name):
                raise InputError(source, f"no {name} (saved by another version?)")
            out.append(x)
            continue
        v = left.pop(name)
        kinds = {v.dtype.kind, np.dtype(x.dtype).kind}
        if v.shape != x.shape or not (len(kinds) == 1 or kinds <= set("iu")):
            raise InputError(
                source,
                f"{name} is {v.dtype}{list(v.shape)}, this run has {x.dtype}{list(x.shape)} "
                "(another --batch or model?)",
            )
        out.append(jnp.asarray(v, x.dtype))
    if left:
        raise InputError(source, f"leaves this run does not have: {sorted(left)[:3]}")
    return jax.tree_util.tree_unflatten(tree, out)
