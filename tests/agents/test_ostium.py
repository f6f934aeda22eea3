"""Side-branch entry of the scripted expert: take-off detection and the entry's rules."""

from __future__ import annotations

import numpy as np

from coronarybench.agents.ostium import OstiumEntry, ostium_frame, take_offs


def _branch_path(turn_deg: float, r_after: float) -> tuple[np.ndarray, np.ndarray]:
    """20 mm along x (r 2 mm), then 20 mm at `turn_deg` from x in the xy plane."""
    a = np.radians(turn_deg)
    first = np.array([[x, 0.0, 0.0] for x in np.arange(0.0, 20.5, 0.5)])
    after = first[-1] + np.outer(np.arange(0.5, 20.5, 0.5), [np.cos(a), np.sin(a), 0.0])
    path = np.vstack([first, after])
    radii = np.where(np.arange(len(path)) < len(first), 2.0, r_after)
    return path, radii


def test_take_offs_finds_a_narrow_side_branch_only():
    path, radii = _branch_path(60.0, 0.9)
    found = take_offs(path, radii)
    assert len(found) == 1
    s_j, r_parent = found[0]
    assert abs(s_j - 20.0) < 0.6 and r_parent == 2.0
    assert take_offs(*_branch_path(60.0, 1.9)) == []  # a bend of one vessel
    assert take_offs(*_branch_path(15.0, 0.9)) == []  # a gentle continuation


def _entry_step(ost: OstiumEntry, path, radii, tip_x: float, aim: float, off: float = 0.0):
    tip = np.array([tip_x, off, 0.0])
    return ost.step(path, radii, tip, s=tip_x, dist=abs(off), aim_error=aim)


def test_entry_holds_until_aimed_then_advances():
    path, radii = _branch_path(60.0, 0.9)
    ost = OstiumEntry(hold_steps=3)
    ost.s_j = ost.next_take_off(path, radii, 14.0)
    assert ost.s_j is not None and abs(ost.s_j - 20.0) < 0.6
    assert _entry_step(ost, path, radii, 15.0, aim=1.0) == ost.approach_speed
    held = [_entry_step(ost, path, radii, 19.5, aim=1.0) for _ in range(4)]
    assert held == [0.0, 0.0, 0.0, ost.approach_speed]  # gives up holding after 3
    fresh = OstiumEntry()
    fresh.s_j, fresh.r_parent = ost.s_j, ost.r_parent
    assert _entry_step(fresh, path, radii, 19.5, aim=0.1) == fresh.approach_speed


def test_entry_overshoots_pulls_back_and_pushes_in_the_mouth():
    path, radii = _branch_path(60.0, 0.9)
    ost = OstiumEntry()
    ost.s_j = ost.next_take_off(path, radii, 16.0)
    # Past the take-off along the parent (x), 2 mm off the branch's path: a miss. It goes on
    # to `over_mm` past the junction, then pulls back slowly.
    assert _entry_step(ost, path, radii, 22.0, aim=0.0, off=2.0) > 0.0
    assert ost.tries == 1 and ost.phase == "over"
    assert _entry_step(ost, path, radii, ost.s_j + ost.over_mm + 0.5, aim=0.0, off=2.0) < 0.0
    assert ost.phase == "pull"
    # The tip drops into the branch's mouth while pulled back: push.
    mouth = path[0] + np.array([20.0, 0.0, 0.0]) + 2.6 * np.array([0.5, 0.866, 0.0])
    assert ost.step(path, radii, mouth, s=ost.s_j + 2.6, dist=0.2, aim_error=0.0) > 0.0
    # Inside the branch, beyond its mouth: control goes back to the path follower.
    s_in = ost.s_j + ost.r_parent + ost.enter_mm + 0.5
    tip = path[0] + np.array([20.0, 0.0, 0.0]) + (s_in - 20.0) * np.array([0.5, 0.866, 0.0])
    assert ost.step(path, radii, tip, s=s_in, dist=0.1, aim_error=0.0) is None
    assert ost.s_j is None and len(ost.done) == 1
    assert ost.next_take_off(path, radii, 18.0) is None  # dealt with


def test_expert_with_entry_still_reaches_both_branches():
    """The opt-in entry rules hand control back: the Y bifurcation's targets stay reachable."""
    from coronarybench.agents import make_agent
    from coronarybench.eval.protocol import run_episode
    from coronarybench.tasks.coronary_nav import CoronaryNavEnv

    env = CoronaryNavEnv(dataset="shape:ybif", max_steps=60, motion="static")
    tree = env.cases.tree(0)
    nodes = env.targets(0)
    entered = 0
    for side in (1.0, -1.0):
        k = int(np.argmax(np.where(side * tree.points[nodes, 1] > 2.0, tree.arclength[nodes], -1)))
        agent = make_agent("expert", ostium=True)
        metrics, _ = run_episode(env, agent, 0, k, seed=3)
        assert metrics["success"] == 1.0, (side, metrics)
        entered += len(agent.ostium.done)
    assert entered >= 1  # one branch is narrower: its take-off went through the entry rules


def test_ostium_frame_measures_offsets_toward_the_branch():
    path, radii = _branch_path(60.0, 0.9)
    ((s_j, _),) = take_offs(path, radii)
    pts = np.array([[18.0, 1.5, 0.0], [18.0, -1.0, 0.3], [21.0, 0.0, 0.0]])
    # Along x from the junction (at x = s_j), across toward +y (the branch's side).
    expected = [[18.0 - s_j, 1.5], [18.0 - s_j, -1.0], [21.0 - s_j, 0.0]]
    np.testing.assert_allclose(ostium_frame(path, s_j, pts), expected, atol=1e-9)
