"""`coronarybench bench sim`: simulator throughput of the CPU MuJoCo and MJX backends.

Both run the same random policy as benchmarks/sim_cpu.py (a new action every 4 control steps,
insertion forward with probability 0.75 at 0.3..1 of full speed, else backwards; rotation
uniform), so the numbers measure stepping, not a policy. MJX: B envs over the given cases
(env i runs case i mod C), `jit(vmap(step))` timed after compilation.
"""

from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import asdict, fields, replace
from typing import Any

import click
import numpy as np

from coronarybench.errors import InputError


def _sim_config(pairs: tuple[str, ...]):
    """SimConfig with --sim key=value overrides (ints, floats, bools as in the dataclass)."""
    from coronarybench.sim import SimConfig

    cfg = SimConfig()
    types = {f.name: type(getattr(cfg, f.name)) for f in fields(SimConfig)}
    changes: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or key not in types:
            raise InputError(pair, f"--sim takes key=value with key one of {sorted(types)}")
        kind = types[key]
        if kind is bool:
            changes[key] = value.lower() in ("1", "true", "yes")
        elif kind is tuple:
            changes[key] = tuple(float(v) for v in value.split(","))
        else:
            try:
                changes[key] = kind(value)
            except ValueError as err:
                raise InputError(pair, f"{key} needs a {kind.__name__}") from err
    return replace(cfg, **changes)


def trees_of(spec: str) -> list:
    """Trees of a ';'-separated spec: shape:NAME[,NAME], synthetic:SPLIT[/INDEX], vmr:..., paths.

    ``synthetic:train`` is the whole split (``synthetic:train[:N]`` its first N cases).
    """
    from coronarybench.datasets import list_cases, load_tree
    from coronarybench.tasks.cases import shape_cases

    out = []
    for part in (s.strip() for s in spec.split(";")):
        if not part:
            continue
        if part.startswith("shape:"):
            cases = shape_cases(part)
            out += [cases.tree(i) for i in range(len(cases))]
        elif part.startswith("synthetic:") and "/" not in part:
            split, _, n = part.removeprefix("synthetic:").partition("[:")
            count = int(n.rstrip("]")) if n else None
            out += [load_tree(name) for name in list_cases("synthetic", split, count)]
        else:
            out.append(load_tree(part))
    if not out:
        raise InputError(spec, "no cases")
    return out


def random_actions(rng: np.random.Generator, steps: int) -> np.ndarray:
    """(steps, 2) the benchmarks' random policy: a new action every 4 control steps, insertion
    forward with probability 0.75 at 0.3..1 of full speed, else backwards; rotation uniform."""
    out = np.zeros((steps, 2))
    a = np.zeros(2)
    for k in range(steps):
        if k % 4 == 0:
            a = rng.uniform(-1.0, 1.0, 2)
            a[0] = 0.3 + 0.7 * abs(a[0]) if rng.uniform() < 0.75 else -abs(a[0])
        out[k] = a
    return out


def versions() -> dict[str, str]:
    """Package versions (results.versions) plus jaxlib."""
    from importlib.metadata import PackageNotFoundError, version

    from coronarybench.eval.results import versions as base

    out = base()
    try:
        out["jaxlib"] = version("jaxlib")
    except PackageNotFoundError:
        out["jaxlib"] = "not installed"
    return out


def bench_cpu(spec: str, steps: int, config, seed: int = 0, warmup: int = 0) -> dict[str, Any]:
    """One CPU MuJoCo env (CpuSim, float64) on the first case of `spec`; `warmup` untimed
    control steps of the same random policy first (see bench_mjx)."""
    from coronarybench.sim import CpuSim, MotionSpec, build_scene, load_guidewire

    tree = trees_of(spec)[0]
    sim = CpuSim(build_scene(tree, load_guidewire("workhorse"), MotionSpec(), config))
    actions = random_actions(np.random.default_rng(seed), warmup + steps)
    for a in actions[:warmup]:
        sim.step(a)
    actions = actions[warmup:]
    t0 = time.perf_counter()
    unstable = 0
    for a in actions:
        sim.step(a)
        if not sim.is_finite():
            unstable += 1
            sim.reset()
    wall = time.perf_counter() - t0
    return {
        "backend": "cpu",
        "device": f"cpu ({platform.processor() or platform.machine()}, MuJoCo C, 1 thread)",
        "batch": 1,
        "steps": steps,
        "warmup_steps": warmup,
        "compile_s": 0.0,
        "wall_s": wall,
        "control_steps_per_s": steps / wall,
        "physics_steps_per_s": steps * config.substeps / wall,
        "unstable": unstable,
    }


def bench_mjx(
    spec: str,
    batch: int,
    steps: int,
    config,
    seed: int = 0,
    sim_options: dict[str, Any] | None = None,
    profile_dir: str | None = None,
    warmup: int = 0,
) -> dict[str, Any]:
    """`batch` MJX envs over the cases of `spec`: compile time and steady-state throughput.

    `warmup` untimed control steps come first: right after reset the wire is still in the
    catheter with few contacts, and a step costs less than deeper in an episode.
    """
    import jax
    import jax.numpy as jnp

    from coronarybench.sim import MotionSpec, build_scene, load_guidewire, make_case
    from coronarybench.sim.mjx_sim import MjxSim, case_bank
    from coronarybench.sim.mjx_xla import cache_events

    trees = trees_of(spec)
    scene = build_scene(None, load_guidewire("workhorse"), MotionSpec(), config)
    sim = MjxSim(scene, **(sim_options or {}))
    bank = case_bank([make_case(t, MotionSpec(), config) for t in trees], dtype=sim.dtype)
    case_ids = jnp.arange(batch, dtype=jnp.int32) % bank.n_cases
    rolls = jnp.zeros(batch, sim.dtype)
    reset = jax.jit(jax.vmap(sim.reset, in_axes=(None, 0, 0)))
    step = jax.jit(jax.vmap(sim.step, in_axes=(None, 0, 0)), donate_argnums=(1,))
    actions = random_actions(np.random.default_rng(seed), 1 + warmup + steps)
    t0 = time.perf_counter()
    state = jax.block_until_ready(reset(bank, case_ids, rolls))
    reset_s = time.perf_counter() - t0
    first = jnp.broadcast_to(jnp.asarray(actions[0], sim.dtype), (batch, 2))
    t0 = time.perf_counter()
    with cache_events() as cache:
        compiled = step.lower(bank, state, first).compile()
    compile_s = time.perf_counter() - t0
    for a in actions[: 1 + warmup]:  # the first call and `warmup` more (not timed)
        state = compiled(bank, state, jnp.broadcast_to(jnp.asarray(a, sim.dtype), (batch, 2)))
    state = jax.block_until_ready(state)
    if profile_dir:
        jax.profiler.start_trace(profile_dir)
    t0 = time.perf_counter()
    for a in actions[1 + warmup :]:
        state = compiled(bank, state, jnp.broadcast_to(jnp.asarray(a, sim.dtype), (batch, 2)))
    jax.block_until_ready(state)
    wall = time.perf_counter() - t0
    if profile_dir:
        jax.profiler.stop_trace()
    finite = np.asarray(jax.vmap(sim.is_finite)(state))
    # In slices of envs: the check measures every wire sample against every ball, which at
    # 4,096 envs wanted 18 GB at once and ran the H100 out of memory (session 14).
    pen_of = jax.jit(jax.vmap(sim.penetration, in_axes=(None, 0)))
    pen = np.concatenate(
        [
            np.asarray(pen_of(bank, jax.tree.map(lambda x, i=i: x[i : i + 256], state)))
            for i in range(0, batch, 256)
        ]
    )
    dev = jax.devices()[0]
    return {
        "backend": "mjx",
        "impl": sim.impl,
        "device": f"{dev.platform} ({getattr(dev, 'device_kind', '')})",
        "dtype": str(sim.dtype),
        "batch": batch,
        "steps": steps,
        "warmup_steps": warmup,
        "cases": len(trees),
        "reset_compile_s": reset_s,
        "compile_s": compile_s,
        "compile_cache": cache,  # persistent-cache hits and misses of the step's compile
        "wall_s": wall,
        "control_steps_per_s": batch * steps / wall,
        "physics_steps_per_s": batch * steps * config.substeps / wall,
        "unstable": int((~finite).sum()),
        "max_penetration_mm": float(np.nanmax(np.where(finite, pen, np.nan), initial=-np.inf)),
        "sim_options": dict(sim_options or {}),
    }


@click.group()
def bench() -> None:
    """Throughput benchmarks."""


@bench.command("sim")
@click.option("--backend", type=click.Choice(["cpu", "mjx"]), default="mjx", show_default=True)
@click.option("--batch", type=int, default=1024, show_default=True, help="MJX envs.")
@click.option("--steps", type=int, default=20, show_default=True, help="Timed control steps.")
@click.option(
    "--warmup",
    type=int,
    default=0,
    show_default=True,
    help="Untimed control steps first (deeper in an episode a step costs more).",
)
@click.option(
    "--case",
    "spec",
    default="shape:curved",
    show_default=True,
    help="Case spec(s), ';'-separated: shape:NAME, synthetic:train/3, synthetic:train[:8], PATH.",
)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--sim", "sim_set", multiple=True, help="SimConfig override key=value.")
@click.option(
    "--schedule", type=click.Choice(["episode", "control"]), default="episode", show_default=True
)
@click.option("--wall-every", type=int, default=1, show_default=True, help="MJX variant.")
@click.option(
    "--impl",
    type=click.Choice(["jax", "warp"]),
    default="jax",
    show_default=True,
    help="MJX implementation (warp: MuJoCo Warp, needs warp-lang).",
)
@click.option("--profile", "profile_dir", default=None, help="jax.profiler trace folder (MJX).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def sim(
    backend: str,
    batch: int,
    steps: int,
    warmup: int,
    spec: str,
    seed: int,
    sim_set: tuple[str, ...],
    schedule: str,
    wall_every: int,
    impl: str,
    profile_dir: str | None,
    as_json: bool,
) -> None:
    """Control and physics steps per second, compile time, device and versions."""
    if batch < 1 or steps < 1 or warmup < 0:
        raise InputError("bench sim", "--batch and --steps must be >= 1, --warmup >= 0")
    config = _sim_config(sim_set)
    if backend == "cpu":
        out = bench_cpu(spec, steps, config, seed, warmup)
    else:
        from coronarybench.sim.mjx_xla import cpu_backend_env, enable_compilation_cache

        os.environ.update(cpu_backend_env())  # before JAX starts its backend
        cache = enable_compilation_cache()
        opts = {"schedule": schedule, "wall_every": wall_every, "impl": impl}
        out = bench_mjx(spec, batch, steps, config, seed, opts, profile_dir, warmup)
        out["compilation_cache"] = cache  # compile_cache["hits"] > 0: compile_s was a load
    out.update({"case": spec, "sim_config": asdict(config), "versions": versions()})
    if as_json:
        click.echo(json.dumps(out, indent=1, default=str))
        return
    v = out["versions"]
    name = f"{backend} ({out['impl']})" if backend == "mjx" else backend
    click.echo(
        f"{name} on {out['device']}: batch {out['batch']}, {steps} control steps "
        f"({config.substeps} substeps each) after {warmup} untimed, case {spec}"
    )
    click.echo(
        f"  control steps/s {out['control_steps_per_s']:,.1f}   "
        f"physics steps/s {out['physics_steps_per_s']:,.0f}   compile {out['compile_s']:.1f} s   "
        f"unstable {out['unstable']}"
    )
    click.echo(
        f"  jax {v.get('jax')} (jaxlib {v.get('jaxlib')}), mujoco {v.get('mujoco')}, "
        f"mujoco-mjx {v.get('mujoco-mjx')}, python {v.get('python')}"
    )
    if backend == "mjx":
        hit = " (step loaded from it)" if out["compile_cache"]["hits"] else ""
        click.echo(f"  compilation cache: {out['compilation_cache'] or 'off'}{hit}")
