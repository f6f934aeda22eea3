"""Scripted expert: reaches targets on the simple shapes, both branches of a Y bifurcation."""

from __future__ import annotations

import numpy as np
import pytest

from coronarybench.agents import Agent, agent_names, make_agent
from coronarybench.agents.expert import ROLL_PER_STEP, point_at, project_on_polyline
from coronarybench.errors import InputError
from coronarybench.eval.protocol import run_episode
from coronarybench.tasks.coronary_nav import CoronaryNavEnv

STATIC = {"motion": "static", "random_initial_rotation": False}


def test_registry():
    assert {"expert", "random"} <= set(agent_names())
    assert isinstance(make_agent("expert"), Agent)
    with pytest.raises(InputError):
        make_agent("nope")


def test_polyline_helpers():
    path = np.array([[0.0, 0, 0], [10, 0, 0], [10, 10, 0]])
    s, d = project_on_polyline(path, np.array([10.5, 4.0, 0.0]))
    assert np.isclose(s, 14.0) and np.isclose(d, 0.5)
    np.testing.assert_allclose(point_at(path, 12.0), [10, 2, 0])
    np.testing.assert_allclose(point_at(path, 99.0), [10, 10, 0])


def _nearest_targets(env: CoronaryNavEnv, side: float | None) -> int:
    """Index of the shallowest target (on the +y / -y branch when `side` is given)."""
    tree = env.cases.tree(0)
    nodes = env.targets(0)
    ok = [side is None or side * tree.points[n, 1] > 2.0 for n in nodes]
    order = np.argsort(np.where(ok, tree.arclength[nodes], np.inf))
    return int(order[0])


@pytest.mark.parametrize(
    "shape,side", [("straight", None), ("curved", None), ("ybif", 1.0), ("ybif", -1.0)]
)
def test_expert_reaches_target(shape, side):
    env = CoronaryNavEnv(dataset=f"shape:{shape}", max_steps=40, **STATIC)
    k = _nearest_targets(env, side)
    metrics, compute = run_episode(env, make_agent("expert"), 0, k, seed=0)
    assert metrics["success"] == 1.0, metrics
    assert metrics["sim_error"] == 0.0
    assert metrics["steps"] < 40 and compute < 1.0


def test_expert_deep_branch_with_roll():
    """A deep target on the +y branch from a rolled start (the expert must steer the J-tip)."""
    env = CoronaryNavEnv(dataset="shape:ybif", max_steps=60, motion="static")
    tree = env.cases.tree(0)
    nodes = env.targets(0)
    k = int(np.argmax(np.where(tree.points[nodes, 1] > 2.0, tree.arclength[nodes], -1)))
    metrics, _ = run_episode(env, make_agent("expert"), 0, k, seed=3)
    assert metrics["success"] == 1.0, metrics


def _info(tip_x: float, insertion: float, bend: tuple[float, float, float]) -> dict:
    """Privileged info of a straight wire along x whose J-tip bends toward `bend`, on a path
    that runs along x and turns to +y at x = 13."""
    path = np.array([[float(x), 0.0, 0.0] for x in range(0, 14)] + [[13.0, 10.0, 0.0]])
    wire = np.array([[x, 0.0, 0.0] for x in np.linspace(tip_x - 30.0, tip_x - 1.0, 30)])
    d = np.array([1.0, 0.0, 0.0]) + 0.5 * np.asarray(bend)
    d /= np.linalg.norm(d)
    tip = wire[-1] + d
    return {
        "planned_path": path,
        "tip": tip,
        "tip_direction": d,
        "wire_points": np.vstack([wire, tip]),
        "remaining_path_mm": float(13.0 - tip[0] + 10.0),
        "on_path": True,
        "wall_force_n": 0.0,
        "insertion_mm": insertion,
    }


def test_expert_rolls_before_a_sharp_turn():
    """J-tip bent away from the branch just ahead: roll toward it without advancing."""
    agent = make_agent("expert")
    action = agent.act(np.zeros(1), _info(9.0, 6.0, (0.0, 0.0, 1.0)))
    assert action[0] <= 0.0 and abs(action[1]) > 0.5
    aligned = make_agent("expert").act(np.zeros(1), _info(9.0, 6.0, (0.0, 1.0, 0.0)))
    assert aligned[0] > 0.3


def test_expert_retracts_when_the_wire_buckles():
    """Insertion goes on at full speed while the tip stays put (a loop of slack forms): pull
    back once the slack passes slack_mm (12 mm), before the progress watchdog would."""
    agent = make_agent("expert")
    speeds = [agent.act(np.zeros(1), _info(5.0, 2.0 + 3 * i, (0, 0, 0)))[0] for i in range(6)]
    assert min(speeds[:5]) > 0.0 and speeds[5] < 0.0  # 15 mm of slack at the sixth step
    stats = agent.episode_stats()  # one try, ended by the slack check alone
    assert stats == {"tries": 1, "tries_off": 0, "tries_slack": 1, "tries_stalled": 0,
                     "tries_slack_only": 1}  # fmt: skip
    agent = make_agent("expert", slack_mm=4.0)  # the limit before session 29
    speeds = [agent.act(np.zeros(1), _info(5.0, 2.0 + i, (0.0, 0.0, 0.0)))[0] for i in range(6)]
    assert speeds[0] > 0.0 and speeds[-1] < 0.0 and agent.episode_stats()["tries_slack"] == 1
    agent.reset()
    assert agent.episode_stats()["tries"] == 0


def test_expert_pushes_harder_while_the_slide_lags():
    """The drive's force scales with its command: with push_boost, a slowed push whose slide
    does not move is raised step by step up to full speed, and not while the slide follows."""
    info = _info(9.0, 6.0, (0.0, 1.0, 0.0))  # aligned before the sharp turn: a slowed push
    agent = make_agent("expert", push_boost=0.25)
    speeds = [agent.act(np.zeros(1), info)[0] for _ in range(4)]
    assert speeds[0] < 0.9 and speeds[1] > speeds[0] and speeds[3] == pytest.approx(1.0)
    plain = make_agent("expert")  # the default: off
    assert [plain.act(np.zeros(1), info)[0] for _ in range(4)] == [speeds[0]] * 4
    moving, ins = make_agent("expert", push_boost=0.25), 6.0
    for _ in range(4):  # the slide follows the command: no boost
        speed = moving.act(np.zeros(1), _info(9.0, ins, (0.0, 1.0, 0.0)))[0]
        ins += speed * 25.0 / 7.5
    assert speed == pytest.approx(speeds[0])


def test_expert_holds_to_roll_for_a_few_steps_only():
    """Rolling in place before a sharp turn gives up after `align_steps` (no creep forever)."""
    agent = make_agent("expert", align_steps=3)
    info = _info(9.0, 6.0, (0.0, 0.0, 1.0))
    speeds = [agent.act(np.zeros(1), info)[0] for _ in range(5)]
    assert max(speeds[:3]) <= 0.0 and speeds[3] > 0.0


def test_expert_off_path_only_when_remaining_grows():
    """A tip near the wall that projects onto a side branch (on_path false, 2 mm off) is not a
    failure unless the remaining path grows; then it pulls back ~pull_mm along the path."""
    agent = make_agent("expert", pull_mm=4.0)
    info = _info(5.0, 4.0, (0.0, 1.0, 0.0))
    info.update(on_path=False, tip=info["tip"] + [0.0, 0.0, 2.0])
    assert agent.act(np.zeros(1), info)[0] > 0.0
    info["remaining_path_mm"] += 3.0
    assert agent.act(np.zeros(1), info)[0] < 0.0
    speeds = []
    for x in (4.0, 2.5, 0.5):  # the tip comes back 1.5-2 mm a step
        back = _info(x, 4.0, (0.0, 1.0, 0.0))
        speeds.append(agent.act(np.zeros(1), back)[0])
    assert speeds[:2] == [-1.0, -1.0] and speeds[-1] >= 0.0


def _steer(agent, response: float, steps: int = 16) -> list[float]:
    """Close the loop on a J-tip that turns `response` x the commanded proximal roll (held at
    x = 9 before the turn to +y); returns the bend's angle from +y after each step."""
    phi, out = np.pi - 0.3, []  # bent nearly away from the branch
    for _ in range(steps):
        bend = (0.0, np.cos(phi), np.sin(phi))
        action = agent.act(np.zeros(1), _info(9.0, 6.0, bend))
        phi += response * float(action[1]) * ROLL_PER_STEP
        out.append(abs(float(np.angle(np.exp(1j * phi)))))
    return out


def test_expert_adapts_to_a_reversed_roll_response():
    """In some bends the J-tip turns against the proximal roll (synthetic test/2): the expert
    measures the response and reverses its roll; with the sign fixed it spins away."""
    # (After a few steps without progress the watchdog's retry offset moves the aim: min.)
    assert min(_steer(make_agent("expert"), 1.0)) < 0.2
    assert min(_steer(make_agent("expert"), -1.0)) < 0.2
    assert min(_steer(make_agent("expert", response_flip=np.inf), -1.0)) > 1.5


def test_expert_random_retry_offsets_are_seeded_and_spread():
    """With `retry_random` each failed try draws its roll offset from the episode's seed: the
    same seed repeats them, offsets cover the circle, not only +-a and +-2a."""

    def offsets(seed: int) -> list[float]:
        agent = make_agent("expert", retry_random=True)
        agent.reset(seed)
        out = []
        for _ in range(12):
            agent._fail(5.0)
            out.append(agent._bias)
        return out

    a = offsets(3)
    assert a == offsets(3) and a != offsets(4)
    assert all(-np.pi <= b < np.pi for b in a) and max(np.abs(a)) > 1.2 + 0.5
    fixed = make_agent("expert")
    fixed.reset(3)
    for _ in range(4):
        fixed._fail(5.0)
    assert fixed._bias == pytest.approx(-1.2)
