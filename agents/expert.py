"""Scripted expert: follow the planned centerline path with privileged state from the env.

Reads ``info`` of CoronaryNavEnv (tip, tip direction, wire points, planned path, remaining
path, on-path flag, insertion, wall and tip loads). It advances while the tip is on the planned
path, rolls the wire so the bent J-tip points at a look-ahead point of the path (which steers
it into the right branch at bifurcations), slows down where the path turns sharply and near the
target (one control step at full speed moves 3.3 mm, more than the 2 mm success radius). On a
failed try (the tip down a wrong branch, no progress for `patience` steps, slack building up) it
pulls back `pull_mm` along the path, rolls in place (a few steps at most), and re-approaches
slowly with the next roll offset. It eases off when a wall or tip contact load is high.

Failure modes it guards against (benchmarks/expert_diagnose.py traces on synthetic test/0-1):
- false "off path": a tip near the wall of a wide vessel projects onto a side branch's first
  node at a junction (on_path false, 2 mm off the path) although it follows the main vessel;
  the retries this caused trapped every test/1 target at s = 17 mm. Only a remaining path that
  grows by `off_grow_mm` counts as off the path now;
- wrong branch at a sharp take-off: slow down until the J-tip points into it, hold to roll
  for `align_steps` at most; retries pull back ~10 mm so that the roll has room to act;
- prolapse: with the tip held in a narrow branch, insertion went into a growing loop of slack in
  the wide proximal vessel until the shaft's wall load passed the 2 N error limit; slack over
  `slack_mm` counts as a failed try. Deep in the tree the wire rides the bends' outer walls and
  the cardiac motion moves the path by a few mm, so the session-4 limit of 4 mm fired while the
  tip advanced; 12 mm did better on every case paired in session 29 (benchmarks.md);
- stalls in proximal bends: with a two-section wire the full shaft stiffness began 30 mm behind
  the tip, and pushing it into an R = 5 mm bend takes EI k^2 / 2 = 1.4 N, more than the 0.5 N
  velocity servo (synthetic test/19 and test/13 stalled at 49 mm of insertion). The shipped
  wires now taper (GuidewireSpec.taper_length_mm); the drive is still a velocity servo (stall
  load ~0.5 N x speed command), and pushing at full speed into a stall made the tip pierce a
  0.6 mm lumen (test/0 target 0), so it is not done; but a slowed command (0.35-0.5 at a
  sharp turn or on a re-approach) is a weaker push, and deep in it stalled the slide for tens
  of steps with the tip on the path (synthetic test/6 target 12, session 31). `push_boost`
  raises the command step by step while the slide lags it (opt-in: no gain over the split);
- roll chatter at +-pi (the servo flipped direction every step): hysteresis on the direction;
- the J-tip turning against the proximal roll in curved vessels (whip; synthetic test/2 turned
  -0.45 x the hub's roll at 1.5 N, benchmarks/roll_response.py): the response's sign is
  measured over the last rolling steps and the roll reversed when it is negative.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from coronarybench.agents.ostium import OstiumEntry
from coronarybench.agents.polyline import point_at, point_back, project_on_polyline
from coronarybench.agents.tip_roll import (
    ROLL_PER_STEP,
    STEP_MM,
    RollResponse,
    bend_angle_toward,
    shaft_and_bend,
)

__all__ = [
    "ROLL_PER_STEP",
    "STEP_MM",
    "ExpertAgent",
    "bend_angle_toward",
    "point_at",
    "point_back",
    "project_on_polyline",
    "shaft_and_bend",
]

# ExpertAgent.episode_stats: failed tries, and those with each cause.
TRY_STATS = ("tries", "tries_off", "tries_slack", "tries_stalled", "tries_slack_only")


class ExpertAgent:
    """Centerline-following controller (privileged; the reference for success rates)."""

    name = "expert"

    def __init__(
        self,
        lookahead_mm: float = 6.0,
        off_path_mm: float = 1.0,
        off_grow_mm: float = 2.5,
        patience: int = 6,
        roll_gain: float = 0.7,
        roll_sign: float = 1.0,
        align_speed: float = 0.35,
        align_angle: float = 0.5,
        sharp_turn: float = 0.5,
        tangent_weight: float = 1.0,
        ease_force_n: float = 0.6,
        back_force_n: float = 1.2,
        tip_force_n: float = 0.4,
        slack_mm: float = 12.0,
        retry_roll: float = 0.6,
        min_speed: float = 0.35,
        pull_mm: float = 10.0,
        max_back_steps: int = 5,
        align_steps: int = 4,
        response_window: int = 6,
        response_min_rad: float = 1.0,
        response_flip: float = 0.2,
        ostium: bool | dict[str, float] = False,
        retry_random: bool = False,
        push_boost: float = 0.0,
    ) -> None:
        self.lookahead_mm = lookahead_mm
        self.off_path_mm = off_path_mm
        self.off_grow_mm = off_grow_mm
        self.patience = patience
        self.roll_gain = roll_gain
        self.roll_sign = roll_sign
        self.align_speed = align_speed
        self.align_angle = align_angle
        self.sharp_turn = sharp_turn
        self.tangent_weight = tangent_weight
        self.ease_force_n = ease_force_n
        self.back_force_n = back_force_n
        self.tip_force_n = tip_force_n
        self.slack_mm = slack_mm
        self.retry_roll = retry_roll
        self.min_speed = min_speed
        self.pull_mm = pull_mm
        self.max_back_steps = max_back_steps
        self.align_steps = align_steps
        self.response_window = response_window
        self.response_min_rad = response_min_rad
        self.response_flip = response_flip
        # Opt-in: random retry offsets lost 4 and won none of 76 episodes against the fixed
        # schedule (benchmarks.md, session 27): a large offset spoils easy targets.
        self.retry_random = retry_random
        # The drive is a velocity servo: its force is ~0.5 N x the speed command, so a slowed
        # approach stalls in tortuous distal vessels (synthetic test/6 target 12: the insertion
        # held at 104 mm for 30 steps at 0.35). While the slide moves less than half of what
        # was commanded, the command rises by `push_boost` a step. Opt-in: at 0.25 it won 16
        # and lost 17 of the 300 whole-split episodes, with 1 sim error, and 11 / 8 of those
        # rerun on one machine (benchmarks.md, session 31): it frees deep stalls, and a boost
        # on the first push after a retraction sent one try into a wrong branch.
        self.push_boost = push_boost
        # Side-branch entry (agents/ostium.py); a dict sets its fields. Off by default: it
        # needs the side-branch tip shape (guidewire workhorse-sb: 74 % vs 69 % on the 120
        # issue-6 episodes), which is not the task's wire yet (benchmarks.md, session 11).
        kw = ostium if isinstance(ostium, dict) else {}
        self.ostium = OstiumEntry(**kw) if ostium else None
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)  # retry offsets with `retry_random`
        self._phase = "adv"  # adv | back (retract) | align (roll in place) | slow (re-approach)
        self._phase_steps = 0
        self._back_to = 0.0  # retract until the tip's arclength is below this
        self._retries = 0
        self._retry_s = 0.0  # tip arclength at the last failed try
        self._bias = 0.0  # roll offset (rad) added to the servo's target after failed tries
        self._best = np.inf
        self._since_best = 0
        self._rem_min = np.inf
        self._slack_ref = np.inf
        self._roll_dir = 0.0
        self._creep = 0  # consecutive steps held in place to roll
        self._boost = 0.0  # added to a forward command while the slide lags it
        self._ins_prev: float | None = None
        self._last_speed = 0.0
        self._response = RollResponse(
            self.roll_sign, self.response_window, self.response_min_rad, self.response_flip
        )
        self._last_roll = 0.0
        self.mode = ""  # what the controller is doing (for traces)
        # Failed tries by what set them off (see episode_stats).
        self._tries = dict.fromkeys(TRY_STATS, 0)
        if self.ostium is not None:
            self.ostium.reset()

    def _roll_error(
        self,
        tip: np.ndarray,
        shaft: np.ndarray,
        bend: np.ndarray,
        goal: np.ndarray,
        tangent: np.ndarray,
    ) -> tuple[float, float]:
        """Signed roll (rad) that turns the J-tip's bend toward `goal`; and how far the path
        bends relative to the shaft (0: straight ahead, so no steering is needed)."""
        want = goal - tip
        # Blend in the path's own direction there: in a wide lumen with the tip off the axis,
        # goal - tip alone points across the vessel rather than into the branch.
        want = want + self.tangent_weight * np.linalg.norm(want) * tangent
        dist = max(np.linalg.norm(want), 1e-9)
        want_perp = want - shaft * (want @ shaft)
        if np.linalg.norm(bend) < 1e-3:
            return 0.0, float(np.linalg.norm(want_perp) / dist)
        angle = np.arctan2(np.cross(bend, want_perp) @ shaft, bend @ want_perp)
        return float(angle), float(np.linalg.norm(want_perp) / dist)

    def _roll(self, angle: float, bias: float | None = None) -> float:
        """Roll command toward `angle` (+ the retry offset), holding its direction near +-pi."""
        bias = self._bias if bias is None else bias
        err = float(np.angle(np.exp(1j * (angle + bias))))
        if abs(err) > 2.5 and self._roll_dir != 0.0:
            err = self._roll_dir * abs(err)  # either way is as far: keep turning the same way
        self._roll_dir = float(np.sign(err))
        gain = self._response.sign * self.roll_gain
        return float(np.clip(gain * err / ROLL_PER_STEP, -1, 1))

    def _enter_branch(
        self,
        info: dict[str, Any],
        path: np.ndarray,
        tip: np.ndarray,
        s: float,
        dist: float,
    ) -> np.ndarray | None:
        """The action of a side-branch entry in progress (agents/ostium.py), else None."""
        ost, radii = self.ostium, info.get("path_radii")
        if ost is None or radii is None or self._phase not in ("adv", "slow"):
            return None
        if ost.s_j is None:
            ost.s_j = ost.next_take_off(path, np.asarray(radii), s)
            if ost.s_j is None:
                return None
        # Aim at the branch's own direction beyond the take-off, not at a look-ahead point.
        ahead = point_at(path, ost.s_j + 3.0) - point_at(path, ost.s_j)
        aim = bend_angle_toward(info, ahead)
        speed = ost.step(path, np.asarray(radii), tip, s, dist, aim)
        # The watchdog starts afresh once the path follower takes over again.
        self._best, self._since_best, self._rem_min, self._slack_ref = np.inf, 0, np.inf, np.inf
        if speed is None:
            return None
        roll = self._roll(aim, 0.0)
        force = float(info.get("wall_force_n", 0.0))
        if force > self.back_force_n:
            speed = min(speed, -0.3)
        elif force > self.ease_force_n:
            speed = min(speed, 0.1)
        self.mode = f"ostium s{ost.s_j:.0f} {ost.phase} a{aim:+.1f} try{ost.tries}"
        return np.array([speed, roll], dtype=np.float32)

    def _fail(self, s: float) -> None:
        """A failed try: pull back `pull_mm` along the path, then roll in place, then re-approach
        slowly with the next roll offset (+a, -a, +2a, -2a, then round again; with
        `retry_random` one drawn uniformly from [-pi, pi))."""
        self._phase, self._phase_steps = "back", 0
        self._back_to = s - self.pull_mm
        self._retry_s = max(s, self._retry_s) if self._retries else s
        self._retries += 1
        if self.retry_random:  # any roll offset, seeded by the episode: tries decorrelate
            self._bias = float(self._rng.uniform(-np.pi, np.pi))
            return
        k = ((self._retries + 1) // 2 - 1) % 2 + 1
        self._bias = self.retry_roll * k * (1 if self._retries % 2 else -1)

    def _count_try(self, off: bool, buckled: bool, stalled: bool) -> None:
        hits = (True, off, buckled, stalled, buckled and not (off or stalled))
        for key, hit in zip(TRY_STATS, hits, strict=True):
            self._tries[key] += int(hit)

    def episode_stats(self) -> dict[str, int]:
        """Failed tries of this episode by cause (a try may have several): `off` the path,
        `slack` over `slack_mm`, `stalled` (no progress for `patience` steps), and
        `slack_only`, the tries that only the slack check ended. An episode with no
        `slack_only` try runs step for step the same at any larger `slack_mm`."""
        return dict(self._tries)

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        shaft, bend = shaft_and_bend(info)
        if self._response.update(shaft, bend, self._last_roll):
            self._roll_dir = 0.0  # the sign flipped: no held direction
        self._update_boost(float(info.get("insertion_mm", 0.0)))
        action = self._act(info, shaft, bend)
        self._last_speed, self._last_roll = float(action[0]), float(action[1])
        return action

    def _update_boost(self, insertion: float) -> None:
        """Raise the push while the slide lags a forward command, ease it once it follows."""
        prev, self._ins_prev = self._ins_prev, insertion
        if prev is None or self._last_speed <= 0.05:
            self._boost = 0.0
            return
        moved = (insertion - prev) / (self._last_speed * STEP_MM)
        if moved < 0.5:
            self._boost = min(1.0, self._boost + self.push_boost)
        elif moved > 0.8:
            self._boost = max(0.0, self._boost - self.push_boost)

    def _act(self, info: dict[str, Any], shaft: np.ndarray, bend: np.ndarray) -> np.ndarray:
        path = np.asarray(info["planned_path"])
        tip = np.asarray(info["tip"])
        rem = float(info["remaining_path_mm"])
        s, dist = project_on_polyline(path, tip)
        total = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
        goal = point_at(path, s + self.lookahead_mm)
        tangent = point_at(path, s + self.lookahead_mm + 1.0) - point_at(
            path, s + self.lookahead_mm - 1.0
        )
        tangent /= max(np.linalg.norm(tangent), 1e-9)
        angle, turn = self._roll_error(tip, shaft, bend, goal, tangent)
        steer = turn > 0.12
        roll = self._roll(angle) if steer else 0.0
        err = abs(np.angle(np.exp(1j * (angle + self._bias))))
        self._phase_steps += 1
        # Progress watchdog: no new best remaining path for `patience` steps -> retry.
        if rem < self._best - 0.3:
            self._best, self._since_best = rem, 0
        else:
            self._since_best += 1
        # Off the path: the projection of a tip near the wall of a wide vessel often falls on a
        # side branch's first node (on_path false, 2 mm off the path) while the tip is fine;
        # only a remaining path that grows while advancing means it really went down a branch.
        self._rem_min = min(self._rem_min, rem)
        off = not info["on_path"] and dist > self.off_path_mm
        off = off and rem > self._rem_min + self.off_grow_mm
        # Slack: insertion beyond the tip's arclength (its minimum so far is the reference; the
        # moving path changes s by a few mm, hence the margin) means the wire buckles behind a
        # held tip; more insertion only grows the loop and the wall load.
        slack = float(info.get("insertion_mm", s)) - s
        self._slack_ref = min(self._slack_ref, slack)
        buckled = slack - self._slack_ref > self.slack_mm
        if s >= total - 1e-6 and np.linalg.norm(tip - path[-1]) > 1.0:  # past the target
            self.mode = "overshoot"
            return np.array([-0.3, roll], dtype=np.float32)
        entering = self._enter_branch(info, path, tip, s, dist)
        if entering is not None:
            return entering
        stalled = self._since_best > self.patience
        if self._phase in ("adv", "slow") and (off or buckled or stalled):
            self._count_try(off, buckled, stalled)
            self._fail(s)
        if self._phase == "adv" and s > self._retry_s + 2 * self.lookahead_mm:
            self._retries, self._bias = 0, 0.0  # past the obstacle: aim straight again
        if self._phase == "back":
            if self._phase_steps > 1 and (
                s <= self._back_to or self._phase_steps > self.max_back_steps
            ):
                self._phase, self._phase_steps = "align", 0
            else:
                self.mode = f"back b{self._bias:+.1f}"
                return np.array([-1.0, roll], dtype=np.float32)
        if self._phase == "align":
            if err > self.align_angle and self._phase_steps <= self.align_steps:
                self.mode = f"align a{angle:+.1f} b{self._bias:+.1f}"
                return np.array([0.0, roll], dtype=np.float32)
            self._phase, self._phase_steps = "slow", 0
            self._best, self._since_best, self._rem_min = np.inf, 0, np.inf
            # Slack counts from this try's start: the wire rides the outer wall of every bend
            # behind the tip, so insertion - s grows with depth without any buckling (with
            # the tapered wire a global reference failed every try after the first one).
            self._slack_ref = np.inf
        if self._phase == "slow" and s > self._retry_s + 3.0:
            self._phase = "adv"
        # Advance: where the path ahead turns sharply (a branch take-off, a tight bend), slow
        # down until the J-tip points into it: at full speed (3.3 mm a step) it is past the
        # junction before the roll has turned it. Slow down near the target too.
        sharp = steer and turn > self.sharp_turn
        speed = 0.5 if sharp else 1.0
        if steer and err > self.align_angle:
            speed = self.align_speed if sharp else 0.5
        # Far out of line before a sharp turn: roll in place, but for `align_steps` at most
        # (pressed into the wall off the path, rolling alone may never turn the tip).
        hold = sharp and err > np.pi / 2
        self._creep = self._creep + 1 if hold else 0
        if hold and self._creep <= self.align_steps:
            speed = 0.0
        if self._phase == "slow":
            speed = min(speed, self.align_speed)
        speed = min(speed, max(self.min_speed, 0.6 * rem / STEP_MM))
        if speed > 0.0:
            speed = min(1.0, speed + self._boost)
        # A hard wall contact (the wire pressed into a bend or the tip into a wall): ease off,
        # or back off a little, as an operator would, instead of pushing through. A loaded
        # tip while rolling is how it pokes through a thin wall: hold the insertion then.
        force = float(info.get("wall_force_n", 0.0))
        if force > self.back_force_n:
            speed = -0.3
        elif force > self.ease_force_n:
            speed = min(speed, 0.2)
        if float(info.get("tip_force_n", 0.0)) > self.tip_force_n:
            speed, roll = min(speed, 0.0), 0.5 * roll
        self.mode = (
            f"{self._phase} a{angle:+.1f} t{turn:.2f} b{self._bias:+.1f} "
            f"sl{slack - self._slack_ref:.1f}"
        )
        return np.array([speed, roll], dtype=np.float32)
