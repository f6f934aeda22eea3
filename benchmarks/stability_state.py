"""The state of a stability count between processes, and when a count stops.

`benchmarks/mjx_stability.py --save-state` writes the batch's kept leaves (stability_snapshots'
`kept`: MuJoCo's integration state and the env state around it) with the running totals;
`--load-state` puts them back into a fresh carry, so a count goes on over several lent-GPU
calls. `Stopper` ends a count between chunks on SIGTERM / SIGINT or when a stop file appears,
so that a call about to run out of time still gets its totals, state and snapshots.
"""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

from stability_snapshots import fill, kept


def _narrow(x):
    """Integer arrays in the smallest dtype that holds them (wall-piece candidate indices are
    most of the file); `load_state` casts back, so the values are exact."""
    import numpy as np

    if x.dtype.kind not in "iu" or x.size == 0:
        return x
    for t in (np.int8, np.int16, np.int32):
        if np.iinfo(t).min <= x.min() and x.max() <= np.iinfo(t).max:
            return x.astype(t) if np.dtype(t).itemsize < x.dtype.itemsize else x
    return x


def save_state(path: str, carry, record: dict) -> int:
    """Write the carry's kept leaves and `record` (totals so far) to `path` atomically."""
    import jax
    import numpy as np

    leaves = jax.tree_util.tree_flatten_with_path(carry)[0]
    arrays = {jax.tree_util.keystr(k): np.asarray(x) for k, x in leaves}
    arrays = {k: _narrow(v) for k, v in arrays.items() if kept(k)}
    tmp = path + ".tmp.npz"
    np.savez_compressed(tmp, __record__=np.asarray(json.dumps(record)), **arrays)
    os.replace(tmp, path)
    return os.path.getsize(path)


def read_state(path: str) -> tuple[dict, dict]:
    """(saved leaves, record) of a --save-state file, read whole into memory. mjx_stability.py
    reads it before it builds anything: a carried file can be gone by the time the env is
    compiled (session 31: the next device call's tree no longer held it)."""
    import numpy as np

    from coronarybench.errors import InputError

    try:
        f = np.load(path)
        with f:
            saved = {k: f[k] for k in f.files}
        record = json.loads(str(saved.pop("__record__")))
    except (OSError, ValueError, KeyError) as e:
        raise InputError(path, f"not a saved stability state ({e})") from e
    return saved, record


def load_state(path: str, template, saved: tuple[dict, dict] | None = None):
    """(carry, record): `template` (a fresh carry) with the leaves saved in `path` (or in
    `saved`, what `read_state(path)` gave)."""
    leaves, record = saved if saved is not None else read_state(path)
    return fill(template, leaves, path), record


class Stopper:
    """Asks a count to stop between chunks: on SIGTERM or SIGINT, once `stop_file` exists, or
    once `max_wall` seconds have passed since it was made. `reason` says which (None: go on)."""

    def __init__(self, max_wall: float, stop_file: str | None = None) -> None:
        self.max_wall, self.stop_file = max_wall, stop_file
        self.signal: str | None = None
        self.t0 = time.perf_counter()
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, self._on_signal)

    def _on_signal(self, signum: int, _frame) -> None:
        self.signal = signal.Signals(signum).name

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    @property
    def reason(self) -> str | None:
        if self.signal:
            return self.signal
        if self.stop_file and Path(self.stop_file).exists():
            return f"stop file {self.stop_file}"
        if self.elapsed() > self.max_wall:
            return f"--max-wall {self.max_wall:g} s"
        return None
