"""CoronaryNav settings: every reward weight and threshold in one frozen dataclass."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from coronarybench.errors import InputError
from coronarybench.sim import SimConfig


@dataclass(frozen=True)
class NavConfig:
    """CoronaryNav task parameters (mm, s, N). `default_config()` gives the paper's values."""

    # Eq. 3 weights: R = w_tar r_tar + w_path r_path - w_err 1[error] - w_stuck r_stuck.
    w_tar: float = 5.0
    w_path: float = 0.1
    w_err: float = 1.0
    w_stuck: float = 0.1
    waypoint_spacing_mm: float = 10.0  # interim waypoints along the planned path
    success_mm: float = 2.0  # tip within this distance of the target (stEVE coronary)
    max_steps: int = 400
    # Stuck: |insertion change| and tip motion both below stuck_mm for stuck_steps steps in a row.
    stuck_mm: float = 0.2
    stuck_steps: int = 5
    # Simulation error: NaN / bad acceleration, wire surface this far outside the lumen, or a
    # wall contact force above the limit (the drive stalls at 0.5 N; more means a blow-up).
    max_penetration_mm: float = 1.0
    max_wall_force_n: float = 2.0
    tip_length_mm: float = 5.0  # distal part whose contacts count as tip force / tip contact
    # Observation: n_wire points along the wire from the tip every wire_spacing_mm, the
    # n_centerline centerline nodes nearest the tip, the target, and (optionally) the last action.
    n_wire: int = 16
    wire_spacing_mm: float = 2.0
    n_centerline: int = 24
    include_last_action: bool = True
    # Targets per case (tree.sample_targets) and their constraints.
    n_targets: int = 15
    target_min_distance_mm: float = 20.0
    target_min_radius_mm: float = 0.5
    # Vessel motion: "cardiac" (cardiac + respiratory displacement field) or "static".
    motion: str = "cardiac"
    motion_scale: float = 1.0
    guidewire: str = "workhorse"
    random_initial_rotation: bool = True  # trials differ by the J-tip's initial roll
    sim: SimConfig = field(default_factory=SimConfig)

    def __post_init__(self) -> None:
        if self.motion not in ("cardiac", "static"):
            raise InputError("task config", "motion must be 'cardiac' or 'static'")
        if self.max_steps < 1 or self.n_wire < 2 or self.n_centerline < 1:
            raise InputError("task config", "max_steps >= 1, n_wire >= 2, n_centerline >= 1")

    @property
    def control_hz(self) -> float:
        return self.sim.control_hz

    @property
    def weights(self) -> dict[str, float]:
        """Eq. 3 weights keyed as nav_math.eq3_reward expects."""
        return {"tar": self.w_tar, "path": self.w_path, "err": self.w_err, "stuck": self.w_stuck}

    @property
    def obs_size(self) -> int:
        return 3 * (self.n_wire + self.n_centerline + 1) + (2 if self.include_last_action else 0)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (for results files)."""
        return asdict(self)

    def override(self, **changes: Any) -> NavConfig:
        """A copy with some fields changed; `sim_<name>` keys change SimConfig fields."""
        names = {f.name for f in fields(self)}
        sim_names = {f.name for f in fields(SimConfig)}
        sim_changes = {}
        for key in list(changes):
            if key.startswith("sim_") and key[4:] in sim_names:
                sim_changes[key[4:]] = changes.pop(key)
        bad = [k for k in changes if k not in names]
        if bad:
            raise InputError("task config", f"unknown field(s): {', '.join(bad)}")
        out = replace(self, **changes)
        return replace(out, sim=replace(out.sim, **sim_changes)) if sim_changes else out


def default_config() -> NavConfig:
    """The CoronaryNav configuration of the paper (λ_tar 5, λ_path 0.1, λ_err 1, λ_stuck 0.1)."""
    cfg = NavConfig()
    assert math.isclose(cfg.control_hz, 7.5)
    return cfg
