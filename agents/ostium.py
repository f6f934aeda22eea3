"""Side-branch entry for the scripted expert: aim the J-tip at the ostium, overshoot, pull back.

At a take-off into a narrow side branch (synthetic test/2 target 0: from r 1.9 mm into r 0.87 mm
at 64 deg) the path follower of `expert.py` reached the ostium again and again and passed it.
`benchmarks/expert_diagnose.py --case 2 --target 0 --agent-set ostium=1 --ostium` shows why:
the J-tip carries no load and translates with the shaft, which crosses the parent diagonally
from its far wall, so at the ostium the tip is a median 1.0 mm off the parent's axis toward
the branch (static vessel; the wall, and the opening, are at 1.9 mm) even with the bend aimed
at the branch. The shipped 30 deg / 2.5 mm J reaches 0.64 mm off the shaft's line; shaped
60 deg over 4 mm (`workhorse-sb`), 1.5 mm median. With that shape an operator's manoeuvre
enters:

- approach: slow down over the last `approach_mm` before the take-off while rolling the bend
  toward the branch; hold the insertion within `hold_mm` of it until aimed (within `aim_rad`),
  for `hold_steps` at most;
- missed (the tip went on down the parent): go on to `over_mm` past the junction, then pull
  back slowly with the bend still toward the branch: the tip rides the parent's wall on the
  branch side and drops into the opening as it passes; back `pull_mm` before the take-off
  without that, approach again;
- in the mouth (past the parent's wall line, near the branch's axis): push at `enter_speed`;
- entered (`enter_mm` beyond the mouth, within the branch's lumen): control goes back to the
  path follower. After `max_tries` misses the take-off is left to the path follower.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def take_offs(
    path: np.ndarray,
    radii: np.ndarray,
    min_turn_rad: float = 0.5,
    max_ratio: float = 0.75,
    span_mm: float = 3.0,
) -> list[tuple[float, float]]:
    """(arclength, parent radius) of the planned path's take-offs into narrower side branches:
    nodes where the direction over the `span_mm` after differs by more than `min_turn_rad`
    from the one over the `span_mm` before, and the lumen radius drops below `max_ratio` of
    the parent's (a bend of one vessel keeps its radius)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    out: list[tuple[float, float, float]] = []  # (arclength, radius before, turn)
    for i in range(1, len(path) - 1):
        if s[i] < span_mm or s[i] > s[-1] - span_mm:
            continue
        a = path[i] - _at(path, s, s[i] - span_mm)
        b = _at(path, s, s[i] + span_mm) - path[i]
        cos = a @ b / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-12)
        turn = float(np.arccos(np.clip(cos, -1.0, 1.0)))
        r_in = float(np.interp(s[i] - span_mm, s, radii))
        r_out = float(np.interp(s[i] + span_mm, s, radii))
        if turn > min_turn_rad and r_out < max_ratio * r_in:
            if out and s[i] - out[-1][0] < span_mm:  # one take-off, several sharp nodes:
                if turn > out[-1][2]:  # keep the sharpest (the junction itself)
                    out[-1] = (float(s[i]), max(r_in, out[-1][1]), turn)
                continue
            out.append((float(s[i]), r_in, turn))
    return [(a, r) for a, r, _ in out]


def _at(path: np.ndarray, s: np.ndarray, x: float) -> np.ndarray:
    x = float(np.clip(x, 0.0, s[-1]))
    return np.stack([np.interp(x, s, path[:, k]) for k in range(3)])


@dataclass
class OstiumEntry:
    """State and rules of one side-branch entry (see the module docstring)."""

    approach_mm: float = 8.0
    hold_mm: float = 1.5
    aim_rad: float = 0.35
    hold_steps: int = 10
    approach_speed: float = 0.25
    enter_speed: float = 0.3
    enter_mm: float = 2.5
    miss_mm: float = 1.5
    over_mm: float = 5.0
    pull_speed: float = 0.15
    pull_mm: float = 4.0
    max_tries: int = 6

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.s_j: float | None = None  # arclength of the take-off being entered
        self.done: list[float] = []  # take-offs entered or given up on
        self.tries = 0
        self.phase = "approach"  # approach | over (past it, going on) | pull (back, slowly)
        self.held = 0
        self.r_parent = 0.0

    def next_take_off(self, path: np.ndarray, radii: np.ndarray, s: float) -> float | None:
        """The take-off ahead that the tip is now approaching (None if none)."""
        for s_j, r_p in take_offs(path, radii):
            if any(abs(s_j - d) < 1.0 for d in self.done):
                continue
            if s_j - self.approach_mm < s < s_j + r_p + self.enter_mm:
                self.r_parent = r_p
                return s_j
        return None

    def step(
        self,
        path: np.ndarray,
        radii: np.ndarray,
        tip: np.ndarray,
        s: float,
        dist: float,
        aim_error: float,
    ) -> float | None:
        """The insertion command while entering (the caller rolls the J-tip's bend toward the
        branch: `aim_error` rad away now), None once entered or given up."""
        assert self.s_j is not None
        s_j = self.s_j
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        # The branch's lumen begins about a parent radius past the junction node (which lies on
        # the parent's axis); it is entered `enter_mm` beyond that.
        s_in = s_j + self.r_parent + self.enter_mm
        r_b = float(np.interp(s_in, cum, radii))
        if s > s_in and dist < r_b:
            return self._finish()
        along, side = ostium_frame(path, s_j, tip)[0]  # past the junction; toward the branch
        # In the branch's mouth: past the parent's wall line, near the branch's axis (close to
        # the ostium: farther on, the parent itself may bend across that line).
        in_mouth = side > self.r_parent - 0.1 and dist < r_b and along < self.r_parent + 2.0
        if in_mouth:
            self.phase = "approach"
            return self.enter_speed
        if self.phase == "approach" and along > self.miss_mm and dist > r_b + 0.3:
            self.tries += 1  # gone on down the parent: overshoot, then pull back along it
            if self.tries >= self.max_tries:
                return self._finish()
            self.phase = "over"
        if self.phase == "over":
            if along < self.over_mm:
                return self.approach_speed
            self.phase = "pull"
        if self.phase == "pull":
            # Pulled back with the bend toward the branch, the J-tip rides the parent's wall on
            # the branch side and drops into the ostium as it passes (then in_mouth above).
            if along > -self.pull_mm:
                return -self.pull_speed
            self.phase, self.held = "approach", 0
        if abs(aim_error) < self.aim_rad or self.held >= self.hold_steps:
            return self.approach_speed
        if s > s_j - self.hold_mm:
            self.held += 1
            return 0.0
        return self.approach_speed

    def _finish(self) -> None:
        """Mark the take-off as dealt with and hand control back."""
        self.done.append(float(self.s_j))
        self.s_j, self.tries, self.phase, self.held = None, 0, "approach", 0
        return None


def ostium_axes(path: np.ndarray, s_j: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(junction point, the parent's direction there, the unit direction across the parent
    toward the branch) of the take-off at arclength `s_j`."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    p_j = _at(path, cum, s_j)
    u_p = p_j - _at(path, cum, s_j - 2.0)
    u_p /= max(np.linalg.norm(u_p), 1e-9)
    u_b = _at(path, cum, s_j + 4.0) - p_j
    side = u_b - u_p * (u_b @ u_p)
    return p_j, u_p, side / max(np.linalg.norm(side), 1e-9)


def ostium_frame(path: np.ndarray, s_j: float, points: np.ndarray) -> np.ndarray:
    """Coordinates (mm) of `points` at a take-off: (along the parent past the junction node,
    off the parent's axis toward the branch side). The branch's wall, and its ostium, lie at
    a parent radius toward the branch side (for traces: benchmarks/expert_diagnose.py)."""
    p_j, u_p, side = ostium_axes(path, s_j)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    parent = path[: int(np.searchsorted(cum, s_j)) + 1]
    a, b = parent[:-1], parent[1:]
    ab = b - a
    out = []
    for q in np.atleast_2d(points):
        t = np.clip(np.sum((q - a) * ab, 1) / np.maximum(np.sum(ab * ab, 1), 1e-12), 0, 1)
        foot = a + t[:, None] * ab
        axis = foot[int(np.argmin(np.linalg.norm(foot - q, axis=1)))]
        out.append(((q - p_j) @ u_p, (q - axis) @ side))
    return np.asarray(out)
