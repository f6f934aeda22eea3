"""`load_script`, which imports a benchmarks/ script as a module; stand-ins for a batched env
state (the leaf paths of CoronaryNavMjx's under the training wrappers), for the tests of
mjx_stability.py's saved states and stability_snapshots.py."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import jax.numpy as jnp
import numpy as np
from flax import struct

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


def load_script(name: str) -> ModuleType:
    """benchmarks/NAME.py as a module (the scripts are not a package)."""
    spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@struct.dataclass
class _Data:  # stands in for mjx.Data: one state field, one derived one
    qpos: jnp.ndarray
    efc_J: jnp.ndarray  # noqa: N815 (MJX's name)


@struct.dataclass
class _Sim:
    data: _Data
    cand: jnp.ndarray


@struct.dataclass
class _Nav:
    sim: _Sim


@struct.dataclass
class FakeState:
    data: _Nav
    obs: jnp.ndarray


def fake_state(seed: int, n: int, dtype=jnp.float32) -> FakeState:
    """A state of `n` envs: qpos (kept), efc_J (derived), int32 candidates, obs."""
    r = np.random.default_rng(seed)
    data = _Data(jnp.asarray(r.normal(size=(n, 5)), dtype), jnp.full((n, 4, 5), seed, dtype))
    sim = _Sim(data, jnp.asarray(r.integers(0, 900, (n, 8)), jnp.int32))
    return FakeState(_Nav(sim), jnp.asarray(r.normal(size=(n, 2)), dtype))
