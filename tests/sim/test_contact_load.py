"""Wall load: inertial spikes of the mass-scaled wire are capped; brief contacts still count."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from coronarybench.sim.contact_load import control_step_load


def test_spikes_are_capped_and_every_substep_counts():
    f = np.zeros((67, 3))
    f[10, 0] = 3700.0  # one substep: a contact stopping the scaled wire
    f[:, 1] = 3.0  # a wire wedged for the whole control step
    f[::10, 2] = 0.5  # a contact in 7 of the 67 substeps
    load = control_step_load(np, f, 5.0)
    np.testing.assert_allclose(load, [5.0 / 67, 3.0, 0.5 * 7 / 67])
    np.testing.assert_allclose(control_step_load(np, f, np.inf), f.mean(axis=0))


def test_numpy_and_jax_agree():
    f = np.random.default_rng(0).exponential(1.0, (67, 34))
    np.testing.assert_allclose(
        np.asarray(control_step_load(jnp, jnp.asarray(f), 2.0)), control_step_load(np, f, 2.0),
        rtol=1e-6,
    )  # fmt: skip
