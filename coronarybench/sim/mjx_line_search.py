"""MJX's line search as a `while` loop instead of a `scan` over `cond` (opt-in per trace).

MJX (3.17) runs each solver iteration's line search through `solver._while_loop_scan`: a
`lax.scan` of `ls_iterations` steps whose body is `lax.cond(still searching, step, no-op)`,
so that reverse-mode autodiff works. Under `vmap` the `cond` becomes a `select`, and every
env pays all `ls_iterations` (50) line-search steps of every solver iteration, whether or not
any env still searches. A `lax.while_loop` with the same predicate stops once the batch's last
env has stopped: the same steps, the same values (the scan's remaining steps are no-ops), but
only as many steps as the batch's slowest line search needs. The price is no reverse-mode
differentiation through `mjx.step`, which nothing here needs.

`while_line_search()` swaps the loop in for the duration of a trace (MjxSim wraps its reset
and step in it when `SimConfig.mjx_line_search == "while"`); a compiled program keeps what it
was traced with.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterator
from typing import Any

import jax
import jax.numpy as jnp

_LOCK = threading.RLock()


def while_loop_scan(cond_fun: Callable, body_fun: Callable, init_val: Any, max_iter: int) -> Any:
    """`solver._while_loop_scan`'s result, by a `lax.while_loop` of at most `max_iter` steps."""

    def cond(carry):
        _, go, i = carry
        return go & (i < max_iter)

    def body(carry):
        val, _, i = carry
        val = body_fun(val)
        return val, cond_fun(val), i + 1

    init = (init_val, jnp.asarray(cond_fun(init_val)), jnp.int32(0))
    return jax.lax.while_loop(cond, body, init)[0]


@contextlib.contextmanager
def while_line_search(enabled: bool = True) -> Iterator[None]:
    """Trace MJX's line search with `while_loop_scan` inside this block (no-op if disabled)."""
    if not enabled:
        yield
        return
    from mujoco.mjx._src import solver

    if not callable(getattr(solver, "_while_loop_scan", None)):
        raise RuntimeError(
            "mujoco.mjx._src.solver._while_loop_scan not found in this MJX version: set "
            "SimConfig.mjx_line_search='scan'"
        )
    with _LOCK:
        original = solver._while_loop_scan
        solver._while_loop_scan = while_loop_scan
        try:
            yield
        finally:
            solver._while_loop_scan = original
