"""Simulation settings (mm, g, s): timestep, solver, wire discretisation, contacts, drive.

The defaults were chosen by measurement; the comments say what each choice fixed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from coronarybench.errors import InputError

WALL_MODES = ("local", "full")
SOLVERS = ("Newton", "CG")
WALL_VELOCITY_MODES = ("off", "both", "approach", "recede")


@dataclass(frozen=True)
class SimConfig:
    """Simulation settings (mm, g, s); the defaults were chosen by measurement (see report)."""

    wall_mode: str = "local"
    control_hz: float = 7.5
    substeps: int = 67  # physics steps per control step; timestep = 1 / (control_hz · substeps)
    # 45 (1.5x cheaper) kept the expert (84/120 against 85) but put the 10,000-step
    # containment at 0.199 mm, the bound itself; 34 reached 0.38 mm (benchmarks.md session 24).
    integrator: str = "implicitfast"  # actuator and joint damping integrated implicitly
    solver: str = "Newton"
    # Newton needs > 30 iterations in rare jammed states (many contacts on a mass-scaled chain);
    # capped at 30 it returned an unconverged force that blew the wire up (measured: synthetic
    # test/0 control step 164 needed 32 from the same state, NaN two substeps later at 30).
    # Most substeps converge in < 25, so the higher cap costs little on average.
    iterations: int = 100
    ls_iterations: int = 50
    tolerance: float = 1e-8
    # MJX's solver (MjxSim; "" = solver and tolerance above). The same constraint problem,
    # another method. With pyramidal cones Newton diverged in float32 at the first wall
    # contacts where CG held longer (the cone, below, was the cause); with elliptic cones both
    # kept 5 random episodes finite and inside (benchmarks/mjx_episodes.py). The float64
    # parity test uses "" (the same solver on both backends).
    mjx_solver: str = "CG"
    mjx_tolerance: float = 1e-6
    # MJX's iteration caps (0: iterations / ls_iterations above; ignored when mjx_solver is "").
    # Under vmap MJX runs every env to the batch's slowest one, and its line search is a scan
    # of lax.cond that becomes a select, so each CG iteration costs all ls_iterations.
    mjx_iterations: int = 0
    mjx_ls_iterations: int = 0
    # "while": MJX's line search traced as a while loop that stops at the batch's slowest
    # search, "scan": MJX's own scan of all ls_iterations steps (sim/mjx_line_search.py).
    # Same values; in float32 contact states a search takes 1.0 steps on average and 5 at
    # most, against the scan's 50 under vmap: 2.9x per batched mjx.step on CPU (8 states),
    # 157 vs 127 control steps/s over whole episodes at 4,096 envs on an H200 (two seeds)
    # (benchmarks/mjx_solver_iterations.py, mjx_stability.py; benchmarks.md session 16).
    mjx_line_search: str = "while"
    # Elliptic friction cones. Pyramidal ones at the wire's mu = 0.05 scale each pyramid row's
    # diagA by 2 mu^2, which made the normal ~400x stiffer than solimp asks (cond(M + J'DJ)
    # ~5e8): MJX float32 went non-finite or out of the lumen in 5 of 5 random episodes, and the
    # CPU wire reached 1.8 mm out. Elliptic (with the wire below): 0 of 5 in MJX, 0.43 mm worst
    # on CPU (benchmarks.md, sessions 8-9: solver_conditioning.py --rows, mjx_episodes.py,
    # sim_cpu.py).
    cone: str = "elliptic"
    # Wire discretisation (guidewire.segment_lengths).
    wire_length_mm: float = 180.0
    segment_min_mm: float = 1.0
    # 39 bodies: segments <= 4 mm within 70 mm of the tip, <= 6 mm beyond. A straight segment
    # of length l fits a bend of radius R only if its sagitta l² / 8R is below the free width
    # 2r - d: in synthetic distal bends (r 0.7 mm, R 4-5 mm) 6 mm segments do not (1.13 mm at
    # R = 4), 4 mm ones do (0.5 mm). With 6 mm the expert had 5 "wall force" errors on test/0-6
    # where the fine zone had none (benchmarks.md session 9; session 10 traced such 70-300 N
    # loads to wall planes pinching a segment, plane_at_clearance below). 4 mm over
    # the whole wire is 48 bodies (MJX compile time grows with depth); the 6 mm shaft fits
    # R > 2.7 mm where r >= 1 mm. 12 mm (21 bodies) did worse in bends still.
    segment_max_mm: float = 6.0
    segment_fine_mm: float = 4.0
    segment_fine_length_mm: float = 70.0
    segment_growth: float = 1.35
    # Quasi-static wire: joint armature = armature_factor · k · dt² makes every bending mode
    # slower than the step (ω dt = 1/sqrt(factor)); damping at damping_ratio of critical.
    armature_factor: float = 8.0
    # The armature uses max(k, armature_floor · max k): with armature ∝ k alone the soft tip
    # is ~100x lighter than the shaft, Newton stalls on contacts and the tip is kicked
    # (measured: a 20 mm jump in one step). A heavier tip stays quasi-static: sqrt(I / k) is
    # 86 ms at the tip joint at floor 1, 160 ms at the slowest (the soft section's 4 mm
    # segments), against a 133 ms control step (benchmarks/bend_time_constants.py). A floor
    # of 0.3 (47 / 87 ms) cut the random policy's wall-force errors (1 in 2,592 CPU steps
    # against 3 in 1,964) but cost the expert 4 of 120 episodes, 0 won (benchmarks.md,
    # session 23): not the default.
    armature_floor: float = 1.0
    damping_ratio: float = 1.0
    # Bend damping (x critical) of the joints more than damping_tip_mm behind the tip (None:
    # damping_ratio). A bent wire that rolls in place turns every bent joint about a bending
    # axis, so this damping takes the drive's roll before it reaches the tip (tip / hub roll
    # 0.01 at 117 mm in, test/8: benchmarks.md, session 25); the tip's own joints keep theirs.
    shaft_damping_ratio: float | None = None
    damping_tip_mm: float = 40.0
    # Opt-in (CPU MuJoCo only, 0: off): a drag on each segment's velocity across its own axis,
    # mass / lateral_drag_s per segment. Joint damping also resists wire that rolls in place or
    # slides along a bent shape that stays put (both change joint angles); this drag does not.
    # A what-if for a lower damping_ratio (benchmarks.md, session 26), explicit, so >> timestep.
    lateral_drag_s: float = 0.0
    # Segment masses x mass_scale (0.12 g -> 350 g of wire). Joint armature alone leaves a
    # point 100 mm down the chain with I / L² ~ 0.02 g of effective mass: contact reactions
    # swung the shaft 2.7 mm across the catheter in one step (measured). Real mass scaling
    # gives every point inertia; statics are unchanged (gravity is off).
    mass_scale: float = 3000.0
    slide_armature_g: float = 1.0
    # Proximal drive (stEVE coronary limits) through velocity actuators. No forcerange: a
    # clipped force breaks the implicit integrator's linearisation (measured: the slide rang at
    # 600 mm/s); the gain itself bounds the stall force to kv·u_max.
    max_insertion_mm_s: float = 25.0
    max_rotation_rad_s: float = math.pi
    # A 0.2 N stall force (kv 8e3) kept synthetic test/0-5 within 0.17 mm over 400 random steps
    # (0.72 mm at 0.5 N) but not held-out test/6-9 over 2,500 (up to 2.2 mm), and it jammed the
    # expert's wire at ~65 mm both ways; 0.5 N it is (benchmarks.md, "Drive stall force").
    # 1.5 N (6e4) helped the expert on 48 paired test episodes (7 wins, 0 losses) but sent it
    # into the wrong branch of a Y bifurcation (tests/agents/test_expert.py): not the default.
    insertion_kv: float = 2.0e4  # g/s: stall force 2e4 · 25 mm/s = 5e5 g·mm/s² = 0.5 N
    rotation_kv: float = 3.0e5  # g·mm²/s: stall torque 3e5 · π ≈ 1e6 g·mm²/s² = 1e-3 N·m
    # Guide catheter and start pose.
    catheter_radius_mm: float = 0.9  # 6F guide, 1.8 mm lumen (clipped to the inlet radius)
    start_depth_mm: float = 3.0
    # Contacts (wall pieces dominate: pair / priority parameters).
    contact_timeconst: float = 0.0  # s; 0 -> 2 timestep (the smallest MuJoCo accepts)
    contact_dampratio: float = 1.0
    # Impedance 0.99 -> 0.999 within 0.02 mm (static penetration ∝ (1 - d) / d²). With
    # elliptic cones the contact is as stiff as solimp asks, and (0.98, 0.995) let synthetic
    # test/2 sit 0.5 mm deep for 15 % of its steps (0.16 mm at 0.99 -> 0.999). (With pyramidal
    # cones (0.99, 0.999) had kicked the wire unstable on a Y bifurcation.)
    contact_solimp: tuple[float, float, float, float, float] = (0.99, 0.999, 0.02, 0.5, 2.0)
    # Contact skin: the wall planes act this far inside the lumen (MuJoCo's pair margin: the
    # constraint holds dist >= margin). Over 400 random steps 8 of 10 synthetic test cases
    # peaked 0.14-0.16 mm outside the lumen (soft contacts under the policy's dynamic loads;
    # a quasi-static push gives 0.02 mm), within 0.03 mm with 0.15. Opt-in: the worst steps
    # are pinches the skin does not fix (0.34 mm), it narrows the free lumen by 2 x margin,
    # and the expert lost 6 / won 2 of the 120 issue-6 episodes with one wall-force error
    # (benchmarks.md, session 13).
    contact_margin_mm: float = 0.0
    # Local pool: the planes carry their wall's velocity into the contact law
    # (walls.moving_wall_shift): "off", "both", "approach" (walls moving into the lumen only)
    # or "recede". MuJoCo's contact damps the wire's own velocity, as if a mocap wall stood
    # still: a wall pushing the wire sank (b/k - dt)·u into it (0.12 mm at 20 mm/s), one moving
    # away repelled a wire that followed it. With the pushing walls shifted, 10,000 random
    # control steps on synthetic test/0-9 stay within 0.144 mm of the lumen (0.216 mm before,
    # p99 0.05-0.09 mm against 0.12-0.15). "both" also removes the repulsion (the squeeze on
    # a wedged wire: 2.27 -> 0.36 N on one random-policy wall-force error, 1.07 N with
    # "approach"), but a plane shifted outward engages late: 0.208 mm on synthetic test/1
    # (benchmarks.md, session 22).
    wall_velocity: str = "approach"
    piece_mm: float = 4.0  # local pool: pieces per segment = max(2, ceil(l / piece_mm))
    piece_sample_mm: float = 0.5  # local pool: wire samples per piece at most this far apart
    park_gap_mm: float = 0.5
    # Local pool: an end-facing piece (its worst sample a segment end, the wall ahead of it)
    # blends from the segment-parallel plane to the true wall normal over |n·z| in this range.
    # Parallel planes let the tip slide into a wall ahead at a shallow angle (0.5-0.7 mm out
    # at n·z 0.2-0.4 on synthetic test/5 with (0.3, 0.8)); true normals at small n·z let the
    # J-tip out in narrow distal bends (1.5 mm on test/1 with (0, 0.3)).
    end_fade: tuple[float, float] = (0.3, 0.8)
    # Local pool: each projected plane at its worst sample's true clearance, not through the
    # wall point (which lies D·sqrt(1 - (n·z)²) from the sample), and the shallower of two
    # opposed neighbour planes that pinch the wire parked (walls.place_local_pieces). Where a
    # segment crosses a side branch's ostium or a bifurcation's crotch, the nearest ball's
    # normal runs along the segment or flips between neighbours: the planes squeezed the wire
    # with 200-300 N while it was at most 0.1 mm outside (the scripted expert's wall-force
    # errors, expert_diagnose.py --contacts). Both on: random steps on synthetic test/0-5 stay
    # within 0.24 mm (0.43 mm before; held-out test/6: 0.59 mm, where one piece touches both
    # walls) and the 120 expert episodes of benchmarks.md session 10 have no sim error.
    plane_at_clearance: bool = True
    pinch_guard: bool = True
    # Local pool: each piece takes its wall from the balls within this distance along the tree
    # of an anchor ball found by walking the wire from the ostium (sim/neighbours.py), at most
    # `geodesic_count` of them; 0 = the `candidates` nearest balls in space. With the nearest
    # in space, a wire pushed against the septum between two daughter vessels past a
    # bifurcation met one plane from each; the pinch guard parked one and the wire went
    # through (synthetic test/6: 0.59 mm out, 0.41 mm with the walk).
    geodesic_reach_mm: float = 8.0
    # How the anchors are found: "path", all pieces together (path_anchors), or "greedy",
    # piece by piece from the ostium (walk_anchor). Past a side branch's take-off the greedy
    # walk can follow the branch while the wire runs on: over 10,000 random steps one step of
    # synthetic test/3 went 4.2 mm out so; with "path" the worst of 10,000 was 0.22-0.23 mm, and
    # the expert's 120 issue-6 episodes kept their SR (69.2 %) with 0 sim errors; a refresh
    # costs 15 ms against 3 ms on CPU (benchmarks.md, sessions 16-17).
    geodesic_walk: str = "path"
    # Local pool: wall normals blended over the balls within about this much signed distance
    # of the nearest (walls.lumen_wall_source); 0 = the nearest ball's normal. With 0 the
    # nearest ball flipped between the two sides of a crease (a side branch's lip) from one
    # substep to the next and the planes took turns: over 400 random steps synthetic test/5
    # and test/6 reached 0.24 and 0.41 mm outside; with 0.1 all of test/0-9 stay within
    # 0.19 mm, with peak contact forces of 3-72 N (benchmarks.md, session 14). It costs 1.24x
    # per placement on CPU (benchmarks/placement_cost.py).
    wall_blend_mm: float = 0.1
    geodesic_count: int = 64
    # Contact-force metrics: substep forces are capped here before the control-step mean
    # (contact_load.control_step_load: mass-scaled inertial transients are not loads). Above
    # the tasks' wall-force error limit (2 N), so a sustained load over the limit still counts.
    force_cap_n: float = 5.0
    n_around: int = 8  # full mode: boxes per ring
    gravity: bool = False  # off: the wire is light next to its stiffness (and mass-scaled)

    def __post_init__(self) -> None:
        if self.wall_mode not in WALL_MODES:
            raise InputError("sim config", f"wall_mode must be one of {WALL_MODES}")
        if self.substeps < 1:
            raise InputError("sim config", "substeps must be >= 1")
        if self.geodesic_walk not in ("greedy", "path"):
            raise InputError("sim config", "geodesic_walk must be 'greedy' or 'path'")
        if self.wall_velocity not in WALL_VELOCITY_MODES:
            raise InputError("sim config", f"wall_velocity must be one of {WALL_VELOCITY_MODES}")
        if self.damping_ratio < 0 or (self.shaft_damping_ratio or 0.0) < 0:
            raise InputError("sim config", "damping ratios must be >= 0")
        if self.lateral_drag_s and self.lateral_drag_s < 5 * self.timestep:
            raise InputError("sim config", "lateral_drag_s must be 0 (off) or >= 5 timesteps")
        if self.mjx_line_search not in ("while", "scan"):
            raise InputError("sim config", "mjx_line_search must be 'while' or 'scan'")
        for field, name in (("solver", self.solver), ("mjx_solver", self.mjx_solver or "CG")):
            if name not in SOLVERS:
                raise InputError("sim config", f"{field} must be one of {SOLVERS}, got {name!r}")

    @property
    def mjx_solver_settings(self) -> tuple[str, float]:
        """(solver, tolerance) of the MJX backend."""
        if not self.mjx_solver:
            return self.solver, self.tolerance
        return self.mjx_solver, self.mjx_tolerance

    @property
    def mjx_iteration_caps(self) -> tuple[int, int]:
        """(iterations, ls_iterations) of the MJX backend."""
        if not self.mjx_solver:
            return self.iterations, self.ls_iterations
        return (
            self.mjx_iterations or self.iterations,
            self.mjx_ls_iterations or self.ls_iterations,
        )

    @property
    def contact_timeconst_s(self) -> float:
        """The contacts' solref time constant (0 in the config: 2 timesteps)."""
        return self.contact_timeconst if self.contact_timeconst > 0.0 else 2.0 * self.timestep

    @property
    def wall_velocity_lead(self) -> float:
        """Time (s) by which a plane moving with its wall is shifted (walls.moving_wall_shift):
        b / k of the contacts' reference acceleration -b v - k r (2 timeconst dampratio² at full
        impedance) less one timestep, as each substep's walls already stand where they will be
        at its end (never below 0)."""
        return max(0.0, 2.0 * self.contact_timeconst_s * self.contact_dampratio**2 - self.timestep)

    @property
    def timestep(self) -> float:
        return 1.0 / (self.control_hz * self.substeps)
