"""The wall load on each wire segment over a control step, from its substep contact forces.

Shared by the CPU (numpy) and MJX (jax.numpy) backends through the `xp` argument.
"""

from __future__ import annotations

from typing import Any

MODEL_FORCE_PER_N = 1.0e6  # the model's force unit is g·mm/s² = 1e-6 N


def control_step_load(xp: Any, forces: Any, cap: float) -> Any:
    """(n_seg,) mean over the substeps of (substeps, n_seg) substep contact forces, each
    capped at `cap` (same unit): a force sensor that saturates, averaged over the step.

    Why capped: the wire is mass-scaled (SimConfig.mass_scale) for stability, so a contact that
    stops it carries 3000 x the real wire's momentum in one or two 2 ms substeps (measured:
    3.7 kN at 0.02 mm depth, synthetic test/0, the expert at step 7); such inertial transients
    are not a load on the vessel, and capped they add at most cap / substeps each. Why a mean
    over every substep: contacts come and go within a control step (a wire leaning into a bend
    touched in 2-13 of 67 substeps), which one end-of-step sample misses. A sustained load (a
    wire wedged for the whole step) averages to itself.
    """
    return xp.mean(xp.minimum(forces, cap), axis=0)
