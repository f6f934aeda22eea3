"""benchmarks/insertion_response.py: the push the wire passes on through a bend."""

from __future__ import annotations

import numpy as np

from coronarybench.tasks.coronary_nav import CoronaryNavEnv

from .conftest import load_script

mod = load_script("insertion_response")


def _env(**config) -> CoronaryNavEnv:
    return CoronaryNavEnv(
        dataset="shape:curved", motion="static", random_initial_rotation=False, **config
    )


def test_less_bend_damping_lets_the_wire_slide_further_through_a_bend():
    # Wire sliding through a bend that stays put changes its joints' angles: the bend damping
    # drags against the push (benchmarks.md, session 26).
    # 21 steps: 70 mm commanded, the tube's bend reached and its end not yet (measured: 63.6
    # mm at damping 1, 66.2 at 0.1)
    damped = mod.insertion_response(_env(), 0, steps=21, every=7)
    light = mod.insertion_response(_env(sim_damping_ratio=0.1), 0, steps=21, every=7)
    assert [r[0] for r in damped] == [7, 14, 21]
    assert np.isfinite(np.asarray(damped)).all()
    assert damped[1][1] > 0.95 * 14 * 25.0 / 7.5  # before the bend, nearly all of it
    assert 0.0 < damped[-1][1] < light[-1][1] - 1.0
