"""benchmarks/take_off_probe.py: the seeded random action sequences of its --random search."""

from __future__ import annotations

import pytest

from .conftest import load_script


@pytest.fixture(scope="module")
def mod():
    return load_script("take_off_probe")


def test_random_plans_are_seeded_bounded_and_piecewise_constant(mod):
    plans = mod.random_plans(20, 24, seed=3)
    assert len(plans) == 20 and all(len(p) == 24 for p in plans)
    assert plans == mod.random_plans(20, 24, seed=3)
    assert plans != mod.random_plans(20, 24, seed=4)
    for plan in plans:
        assert all(-0.6 <= a <= 0.8 and -1.0 <= b <= 1.0 for a, b in plan)
        # blocks last 1-4 steps, so no run of 5 equal actions (a chance repeat aside)
        runs, run = [], 1
        for prev, cur in zip(plan, plan[1:], strict=False):
            run = run + 1 if cur == prev else 1
            runs.append(run)
        assert max(runs, default=1) <= 4
