"""MJX's two implementations behind MjxSim: JAX (default) and Warp (MuJoCo Warp via a JAX FFI).

`make_impl(name, model, config, jacobian)` sets the MjModel's MJX options (mjx_xla), puts the
model on the device and returns an object with the model (`mx`), the initial data (`d0`), the
trace context (`tracing`) and `step(m, d, after) -> (data, after(data), overflow)`.

Warp (needs warp-lang: ``pip install 'mujoco-mjx[warp]'``) keeps the contacts of all worlds of
a vmapped batch in one pool of `naconmax` slots (the ``contact__*`` fields are not batched),
while the constraint rows (``efc__*``, `njmax` per world) are. The pool is rebuilt by every
step's collision pass, so between steps MjxSim's state carries the Warp data without its
unbatched fields (`WarpImpl.pack`; otherwise `vmap` would stack one copy of the whole pool per
env) and each step puts a zeroed pool back, sized for the batch it runs in: `step` is a
`custom_vmap` whose rule knows the batch size. Per world, `naconmax` and `njmax` are MJX-JAX's
static sizes (`make_condim`: the most contacts each pair's collider can emit; `make_efc_type`:
every row of those contacts and of the joint limits), so no contact and no row is dropped; a
step that lost some anyway (MJWarp's overflow bits; nested vmaps undersize the pool) says so.
"""

from __future__ import annotations

import contextlib
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from coronarybench.errors import InputError
from coronarybench.sim.mjx_line_search import while_line_search
from coronarybench.sim.mjx_xla import MATMUL_PRECISION, mjx_model_options

IMPLS = ("jax", "warp")
WARP_INSTALL = "pip install 'mujoco-mjx[warp]' (or pip install warp-lang)"


def require_warp() -> None:
    """Raise InputError unless warp-lang imports and MJX found it."""
    try:
        import warp  # noqa: F401
        from mujoco.mjx import warp as mjx_warp
    except ImportError as err:
        raise InputError("impl='warp'", f"needs warp-lang: {WARP_INSTALL}") from err
    if not mjx_warp.WARP_INSTALLED:
        raise InputError("impl='warp'", f"MJX could not load warp-lang: {WARP_INSTALL}")


def make_impl(name: str, model: Any, config: Any, jacobian: str | None) -> JaxImpl | WarpImpl:
    """The implementation `name` of `model` (options set in place from `config`).

    `jacobian` None: "dense" on JAX (MJX unrolls the sparse factorisation over all dof levels),
    MuJoCo's "auto" on Warp (MJWarp rejects dense above 60 dofs).
    """
    if name not in IMPLS:
        raise InputError("MjxSim", f"impl must be one of {IMPLS}, got {name!r}")
    if jacobian not in (None, "dense", "sparse", "auto"):
        raise InputError("MjxSim", "jacobian must be 'dense', 'sparse' or 'auto'")
    if name == "warp":
        return WarpImpl(model, config, jacobian or "auto")
    return JaxImpl(model, config, jacobian or "dense")


class JaxImpl:
    """MJX's JAX implementation (float64 under JAX_ENABLE_X64)."""

    name = "jax"

    def __init__(self, model: Any, config: Any, jacobian: str) -> None:
        from mujoco import mjx

        mjx_model_options(model, config, jacobian)
        self._mjx = mjx
        self.jacobian = jacobian
        self.line_search = config.mjx_line_search == "while"
        self.mx = mjx.put_model(model)
        self.d0 = mjx.make_data(self.mx)

    def tracing(self) -> contextlib.ExitStack:
        """Full-float32 dots and MJX's line search as a while loop (mjx_line_search)."""
        stack = contextlib.ExitStack()
        stack.enter_context(jax.default_matmul_precision(MATMUL_PRECISION))
        stack.enter_context(while_line_search(self.line_search))
        return stack

    def step(self, m: Any, d: Any, after) -> tuple[Any, Any, jax.Array]:
        d = self._mjx.step(m, d)
        return d, after(d), jnp.bool_(False)


class WarpImpl:
    """MJX's Warp implementation (float32), its contact pool sized per vmapped batch."""

    name = "warp"

    def __init__(self, model: Any, config: Any, jacobian: str) -> None:
        require_warp()
        import warp
        from mujoco import mjx
        from mujoco.mjx._src import collision_driver, constraint
        from mujoco.mjx.third_party.mujoco_warp._src.types import OverflowType as Over
        from mujoco.mjx.warp import types as warp_types

        # Warp logs its banner and every kernel-module load to stdout (--json outputs): warnings
        # only (warp-lang >= 1.18; `quiet` before)
        warp.config.log_level = getattr(warp, "LOG_WARNING", 30)
        warp.config.quiet = True
        mjx_model_options(model, config, jacobian)
        self._mjx = mjx
        self.jacobian = jacobian
        dims = collision_driver.make_condim(model)
        self.ncon = max(1, int(dims.size))  # contact slots per world
        self.njmax = max(1, int(constraint.make_efc_type(model, dims).size))  # rows per world
        try:
            self.mx = mjx.put_model(model, impl="warp")
        except (ValueError, NotImplementedError) as err:  # e.g. dense Jacobian above 60 dofs
            raise InputError("MjxSim(impl='warp')", str(err)) from err
        # MJWarp prints a line per world and solver (or line-search) iteration cap reached: on
        # a GPU batch that floods the log. The caps still set their overflow bits; only the
        # print goes (a cap is not a sim error: the state stays finite and is checked as such)
        opt = self.mx.opt
        quiet = int(opt._impl.warn_overflow) & ~int(Over.ITERATIONS | Over.LS_ITERATIONS)
        self.mx = self.mx.replace(opt=opt.replace(_impl=opt._impl.replace(warn_overflow=quiet)))
        d0 = mjx.make_data(model, impl="warp", naconmax=self.ncon, njmax=self.njmax)
        # MJWarp's per-world overflow bits (sticky until reset) that mean contacts or rows lost
        self._lost = int(
            Over.NEFC | Over.NJMAX_NNZ | Over.BROADPHASE | Over.NARROWPHASE | Over.CCD | Over.HFIELD
        )
        # pool sizes per world (static fields; naccdmax, the convex-collision share, too)
        self._sizes = {"naconmax": self.ncon, "naccdmax": int(d0._impl.naccdmax)}
        batched = warp_types._BATCH_DIM["Data"]
        unbatched = [k for k in warp_types.DataWarp.__annotations__ if not batched.get(k, True)]
        self._fixed: dict[str, Any] = {}  # constants (index arrays, zeroed counters)
        self._pool: dict[str, tuple[tuple[int, ...], Any, Any]] = {}  # contact__*: per slot
        for k in unbatched:
            x = getattr(d0._impl, k)
            if not isinstance(x, np.ndarray | jax.Array):
                continue  # static sizes (naconmax, njmax, nworld, ...)
            x = np.asarray(x)
            if k.startswith("contact__") and x.ndim and x.shape[0] == self.ncon:
                fill = np.unique(x)
                if fill.size != 1:
                    raise RuntimeError(f"MJX Warp data: {k} does not start uniform")
                self._pool[k] = (x.shape[1:], x.dtype, fill[0])
            else:
                self._fixed[k] = x
        self.d0 = self.pack(d0)

    def tracing(self) -> contextlib.AbstractContextManager:
        """Full-float32 dots for MjxSim's own JAX work (Warp's kernels are float32 anyway)."""
        return jax.default_matmul_precision(MATMUL_PRECISION)

    def pack(self, d: Any) -> Any:
        """`d` without its unbatched fields (the contact pool, counters and constants)."""
        drop = dict.fromkeys([*self._fixed, *self._pool])
        return d.replace(_impl=d._impl.replace(**drop, **self._sizes))

    def unpack(self, d: Any, worlds: int) -> Any:
        """Packed `d` with a zeroed contact pool for `worlds` worlds and the constants back."""
        n = worlds * self.ncon
        pool = {k: jnp.full((n, *s), v, t) for k, (s, t, v) in self._pool.items()}
        sizes = {k: worlds * v for k, v in self._sizes.items()}
        return d.replace(_impl=d._impl.replace(**self._fixed, **pool, **sizes))

    def step(self, m: Any, d: Any, after) -> tuple[Any, Any, jax.Array]:
        """One mjx.step of packed `d`: (packed data, after(full data), contacts or rows lost).

        `after` reads the full data (the pool included) inside the batch; it must close over
        no traced values.
        """

        def one(m, d, worlds):
            out = self._mjx.step(m, self.unpack(d, worlds))
            lost = jnp.any((out._impl.overflow & self._lost) != 0)
            return self.pack(out), after(out), lost

        @jax.custom_batching.custom_vmap
        def stepped(m, d):
            return one(m, d, 1)

        @stepped.def_vmap
        def _batched(axis_size, in_batched, m, d):
            # vmap `one` over the batched leaves only (an in_axes tree cannot hold None leaves
            # inside MJX's dataclasses)
            leaves, tree = jax.tree.flatten((m, d))
            flags = jax.tree.leaves(in_batched)

            def run(batched, fixed):
                parts = (iter(fixed), iter(batched))
                return one(*jax.tree.unflatten(tree, [next(parts[f]) for f in flags]), axis_size)

            batched = [x for x, f in zip(leaves, flags, strict=True) if f]
            fixed = [x for x, f in zip(leaves, flags, strict=True) if not f]
            out = jax.vmap(run, in_axes=(0, None))(batched, fixed)
            return out, jax.tree.map(lambda _: True, out)

        return stepped(m, d)
