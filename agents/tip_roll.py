"""The J-tip's roll for the scripted expert: the drive's per-step reach, the bend's angle about
the wire's axis, and the sign of the tip's response to the proximal roll.

In curved vessels the J-tip can turn against the hub's roll (the "whip" of a shaped tip:
benchmarks/roll_response.py, synthetic test/2 at 1.5 N: +7.97 rad of proximal roll turned the
tip -3.56 rad; shape:curved +5.40 of +7.97), so the expert measures the response as it rolls.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from coronarybench.agents.polyline import point_back

__all__ = ["ROLL_PER_STEP", "STEP_MM", "RollResponse", "bend_angle_toward", "shaft_and_bend"]

STEP_MM = 25.0 / 7.5  # insertion per control step at full speed
ROLL_PER_STEP = np.pi / 7.5  # roll per control step at full rotation speed


def shaft_and_bend(info: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """(unit shaft direction: the chord from 6 mm back to the tip, the tip direction's part
    perpendicular to it: the J-tip's bend) from the env's privileged info."""
    wire, tip = np.asarray(info["wire_points"]), np.asarray(info["tip"])
    shaft = tip - point_back(wire, 6.0)
    shaft /= max(np.linalg.norm(shaft), 1e-9)
    d = np.asarray(info["tip_direction"])
    return shaft, d - shaft * (d @ shaft)


def bend_angle_toward(info: dict[str, Any], direction: np.ndarray) -> float:
    """Signed angle (rad) about the wire's axis from the J-tip's bend to `direction`; 0 when
    either is along the axis. The axis is the wire 2.5-4.5 mm behind the tip: over a longer
    chord the parent's curvature adds a bend of its own that swings with the wire's position."""
    wire = np.asarray(info["wire_points"])
    shaft = point_back(wire, 2.5) - point_back(wire, 4.5)
    shaft /= max(np.linalg.norm(shaft), 1e-9)
    d = np.asarray(info["tip_direction"])
    bend, want = d - shaft * (d @ shaft), direction - shaft * (direction @ shaft)
    if np.linalg.norm(bend) <= 1e-3 or np.linalg.norm(want) <= 1e-6:
        return 0.0
    return float(np.arctan2(np.cross(bend, want) @ shaft, bend @ want))


class RollResponse:
    """Sign of the tip's roll response (+1: the J-tip turns the way the hub rolls), re-estimated
    from the last rolling steps.

    How far the bend turned about the shaft since the last step is compared with the proximal
    roll commanded over the last `window` rolling steps; once the commanded roll adds up to
    `min_rad`, a mean response below -`flip` (or above +`flip`) sets the sign. A fixed sign
    spins a reversed tip away from the branch for the whole episode.
    """

    def __init__(self, sign: float, window: int, min_rad: float, flip: float) -> None:
        self.sign = float(np.sign(sign) or 1.0)
        self.min_rad, self.flip = min_rad, flip
        self._prev: np.ndarray | None = None
        self._log: deque[tuple[float, float]] = deque(maxlen=window)

    def update(self, shaft: np.ndarray, bend: np.ndarray, last_roll: float) -> bool:
        """Take this step's bend after a roll command of `last_roll` in [-1, 1]; True when the
        sign flipped."""
        prev, self._prev = self._prev, bend
        if prev is None or np.linalg.norm(bend) < 1e-3 or abs(last_roll) <= 0.3:
            return False
        prev = prev - shaft * (prev @ shaft)  # both about the current shaft: no fixed frame
        turned = float(np.arctan2(np.cross(prev, bend) @ shaft, prev @ bend))
        cmd = last_roll * ROLL_PER_STEP
        self._log.append((turned * np.sign(cmd), abs(cmd)))
        total = sum(c for _, c in self._log)
        if total < self.min_rad:
            return False
        ratio = sum(t for t, _ in self._log) / total
        if abs(ratio) > self.flip and np.sign(ratio) != self.sign:
            self.sign = float(np.sign(ratio))
            self._log.clear()
            return True
        return False
