"""Scene builder: VesselTree + guidewire spec + motion spec -> MJCF (string) / MjModel.

Body tree (depth 1 + n_segments, kept short for MJX):

    world ─ catheter (mocap: ostium pose, follows d(0, t)) ─ seg0 (slide + hinge along the
    inlet axis, velocity actuators) ─ seg1 (ball joint, k = EI/l) ─ ... ─ seg{n-1} (J-tip)
    world ─ wall pieces (mocap): `local` half-spaces paired with one segment each, or the
            `full` box rings of every centerline segment (and the catheter).

The wire starts straight in the guide catheter with its tip `start_depth_mm` past the ostium.
In `local` mode the compiled model does not depend on the case: a case only sets mocap poses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from xml.sax.saxutils import quoteattr

import numpy as np

from coronarybench.errors import InputError
from coronarybench.sim.config import SimConfig
from coronarybench.sim.full_walls import BoxSet, full_decomposition
from coronarybench.sim.guidewire import GuidewireSpec, WireChain, discretize
from coronarybench.sim.motion import MotionBasis, MotionSpec
from coronarybench.sim.neighbours import geodesic_neighbours
from coronarybench.sim.walls import (
    Catheter,
    LocalPool,
    local_pool,
    lumen_signed_distance,
    quat_z_to,
)
from coronarybench.vessels.tree import VesselTree


@dataclass(frozen=True, eq=False)
class Case:
    """A vessel case as arrays at t = 0 plus its motion: what the simulator needs per case."""

    tree: VesselTree
    motion: MotionSpec
    catheter: Catheter
    centers: np.ndarray  # (N, 3) ball centres (tree nodes), mm
    radii: np.ndarray  # (N,)
    tangents: np.ndarray  # (N, 3)
    arclength: np.ndarray  # (N,)
    neighbours: np.ndarray | None = None  # (N, L) geodesic neighbourhoods (sim/neighbours.py)

    @cached_property
    def basis(self) -> MotionBasis:
        return MotionBasis(self.arclength, self.motion)

    def centers_at(self, t: float, index: np.ndarray | None = None) -> np.ndarray:
        """Displaced ball centres at time t (all, or those at `index`)."""
        c = self.centers if index is None else self.centers[index]
        if self.motion.is_static:
            return c
        return c + self.basis(t, index)

    @cached_property
    def _ostium_basis(self) -> MotionBasis:
        return MotionBasis(np.zeros(1), self.motion)

    def catheter_at(self, t: float) -> Catheter:
        """The catheter moves rigidly with the ostium (s = 0)."""
        o = np.asarray(self.catheter.origin) + self._ostium_basis(t)[0]
        return Catheter(
            tuple(map(float, o)), self.catheter.axis, self.catheter.radius, self.catheter.length
        )

    def signed_distance(self, points: np.ndarray, t: float) -> np.ndarray:
        """Signed distance (mm) to the moving lumen ∪ catheter at time t."""
        return lumen_signed_distance(points, self.centers_at(t), self.radii, self.catheter_at(t))


def inlet_axis(tree: VesselTree, length_mm: float = 2.0) -> np.ndarray:
    """Unit inlet direction: from the ostium to the first node >= length_mm along the tree."""
    node = 0
    while True:
        kids = np.flatnonzero(tree.parent == node)
        if len(kids) == 0:
            break
        node = int(kids[np.argmax(tree.radii[kids])])
        if tree.arclength[node] >= length_mm:
            break
    v = tree.points[node] - tree.points[0]
    return v / np.linalg.norm(v)


def geodesic_reach(tree: VesselTree, config: SimConfig) -> float:
    """Reach (mm along the tree) of the wall candidates: config.geodesic_reach_mm, at least
    2 r_max + 2 mm. A piece's middle sample lies within r of its anchor's centre and its other
    samples within 1.5 mm of it, so in wide vessels (r up to 5 mm in the phantom-xra case) the
    balls containing them can lie farther along the tree than 8 mm."""
    return max(config.geodesic_reach_mm, 2.0 * float(np.max(tree.radii)) + 2.0)


def make_case(tree: VesselTree, motion: MotionSpec, config: SimConfig) -> Case:
    """Arrays of `tree` for the simulator; the catheter runs back from the ostium."""
    axis = inlet_axis(tree)
    cath = Catheter(
        origin=tuple(map(float, tree.points[0])),
        axis=tuple(map(float, axis)),
        radius=float(min(config.catheter_radius_mm, tree.radii[0])),
        length=config.wire_length_mm + 20.0,
    )
    return Case(
        tree,
        motion,
        cath,
        np.asarray(tree.points),
        np.asarray(tree.radii),
        np.asarray(tree.tangent),
        np.asarray(tree.arclength),
        geodesic_neighbours(
            tree.parent, tree.points, geodesic_reach(tree, config), config.geodesic_count
        )
        if config.geodesic_reach_mm > 0.0
        else None,
    )


@dataclass(frozen=True, eq=False)
class Scene:
    """An MJCF scene and what the runner needs to drive it."""

    xml: str
    config: SimConfig
    wire: GuidewireSpec
    chain: WireChain
    case: Case | None
    pool: LocalPool | None = None  # local mode
    boxes: BoxSet | None = None  # full mode
    box_groups: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def model(self):
        """Compile the MJCF (mujoco.MjModel)."""
        import mujoco

        return mujoco.MjModel.from_xml_string(self.xml)


def _f(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.atleast_1d(v))


def distal_inertia(chain: WireChain, mass_scale: float) -> np.ndarray:
    """(n,) moment of inertia (g·mm²) of the straight chain distal of each segment's base.

    Joint damping is set critical for armature + this inertia, so the mass-dominated bending
    modes of the (mass-scaled) wire are damped too, not only the armature's.
    """
    edges = np.concatenate([[0.0], np.cumsum(chain.length)])
    mass = chain.mass_per_mm * chain.length * mass_scale
    centre = 0.5 * (edges[:-1] + edges[1:])
    out = np.empty(chain.n_segments)
    for j in range(chain.n_segments):
        out[j] = np.sum(mass[j:] * ((centre[j:] - edges[j]) ** 2 + chain.length[j:] ** 2 / 12))
    return out


def _wire_bodies(
    chain: WireChain,
    config: SimConfig,
    friction: float,
    clamp: bool,
    pool: LocalPool | None = None,
) -> list[str]:
    """Nested <body> XML of the chain (as lines); clamp=True fixes seg0 (cantilever tests).

    With a local `pool` every segment carries one capsule per wall piece (geom `wirep{p}`,
    the part [f0, f1] of the segment): a piece's half-space then acts only on the part of the
    wire it was placed for. One capsule per segment let a plane placed for one end of a segment
    act on the other end too; where the wire crosses a narrow lumen diagonally, the planes of
    two neighbouring segments met at their shared joint facing each other (a pinch no motion
    can resolve: measured 7e8 g·mm/s² contact forces at 0.06 mm depth, then NaN, synthetic
    test/1 control step 35).
    """
    dt = config.timestep
    r = chain.radius
    lines: list[str] = []
    k_base = float(chain.joint_k[0]) if chain.n_segments > 1 else chain.base_k
    k_floor = config.armature_floor * float(max(chain.joint_k.max(initial=0.0), chain.base_k))
    distal = distal_inertia(chain, config.mass_scale)
    behind_tip = float(np.sum(chain.length)) - np.concatenate([[0.0], np.cumsum(chain.length)])
    shaft_ratio = config.damping_ratio
    if config.shaft_damping_ratio is not None:
        shaft_ratio = config.shaft_damping_ratio
    for i, length in enumerate(chain.length):
        if i == 0:
            pos = f"0 0 {-(config.wire_length_mm - config.start_depth_mm):.9g}"
            lines.append(f'<body name="seg0" pos="{pos}">')
            if not clamp:
                s_max = config.wire_length_mm - config.start_depth_mm - float(length)
                lines.append(
                    f'<joint name="insert" type="slide" axis="0 0 1" range="0 {s_max:.9g}" '
                    f'armature="{config.slide_armature_g:.9g}"/>'
                )
                arm = config.armature_factor * max(k_base, k_floor) * dt**2
                lines.append(
                    f'<joint name="rotate" type="hinge" axis="0 0 1" armature="{arm:.9g}"/>'
                )
        else:
            k = float(chain.joint_k[i - 1])
            arm = config.armature_factor * max(k, k_floor) * dt**2
            ratio = config.damping_ratio if behind_tip[i] <= config.damping_tip_mm else shaft_ratio
            damp = 2.0 * ratio * math.sqrt(k * (arm + distal[i]))
            half = 0.5 * float(chain.rest_angle[i - 1])
            quat = f"{math.cos(half):.12g} {math.sin(half):.12g} 0 0"
            lines.append(f'<body name="seg{i}" pos="0 0 {chain.length[i - 1]:.9g}" quat="{quat}">')
            lines.append(
                f'<joint name="bend{i}" type="ball" stiffness="{k:.9g}" armature="{arm:.9g}" '
                f'damping="{damp:.9g}"/>'
            )
        if pool is None:
            parts = [(f"wire{i}", 0.0, 1.0)]
        else:
            sel = np.flatnonzero(pool.segment == i)
            parts = [(f"wirep{p}", float(pool.f0[p]), float(pool.f1[p])) for p in sel]
        for gname, f0, f1 in parts:
            mass = chain.mass_per_mm * float(length) * (f1 - f0) * config.mass_scale
            lines.append(
                f'<geom name="{gname}" type="capsule" '
                f'fromto="0 0 {f0 * length:.9g} 0 0 {f1 * length:.9g}" '
                f'size="{r:.9g}" mass="{mass:.9g}" friction="{friction:.6g} 0.005 0.0001" '
                f'contype="{1 if config.wall_mode == "full" else 0}" conaffinity="0" '
                f'rgba="0.85 0.85 0.2 1"/>'
            )
    lines += ["</body>"] * chain.n_segments
    return lines


def _option_xml(config: SimConfig) -> str:
    grav = "0 0 -9810" if config.gravity else "0 0 0"
    return (
        f'<option timestep="{config.timestep:.12g}" integrator="{config.integrator}" '
        f'solver="{config.solver}" iterations="{config.iterations}" '
        f'ls_iterations="{config.ls_iterations}" tolerance="{config.tolerance:.3g}" '
        f'cone="{config.cone}" gravity="{grav}"/>'
    )


def _contact_attrs(config: SimConfig, friction: float, pair: bool = True) -> str:
    tc = config.contact_timeconst_s
    mu = (
        f"{friction:.6g} {friction:.6g} 0.005 0.0001 0.0001"
        if pair
        else f"{friction:.6g} 0.005 0.0001"
    )
    return (
        f'condim="3" friction="{mu}" '
        f'solref="{tc:.6g} {config.contact_dampratio:.6g}" solimp="{_f(config.contact_solimp)}" '
        f'margin="{config.contact_margin_mm:.6g}"'
    )


def build_scene(
    tree: VesselTree | None,
    wire: GuidewireSpec,
    motion: MotionSpec | None = None,
    config: SimConfig | None = None,
    name: str | None = None,
) -> Scene:
    """MJCF scene for `tree` (None: the case-independent `local` model, catheter at the origin).

    `full` mode needs a tree and writes its walls at t = 0.
    """
    config = config or SimConfig()
    motion = motion or MotionSpec()
    chain = discretize(
        wire,
        config.wire_length_mm,
        config.segment_min_mm,
        config.segment_max_mm,
        config.segment_growth,
        fine_mm=config.segment_fine_mm,
        fine_length_mm=config.segment_fine_length_mm,
    )
    case = make_case(tree, motion, config) if tree is not None else None
    if config.wall_mode == "full" and case is None:
        raise InputError("scene", "full wall mode needs a vessel tree")
    if case is not None:
        cath_pos = np.asarray(case.catheter.origin)
        cath_quat = quat_z_to(np.asarray(case.catheter.axis))
    else:
        cath_pos, cath_quat = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
    title = name or (tree.name if tree is not None else "coronarybench-local")
    pool = local_pool(chain.length, config.piece_mm) if config.wall_mode == "local" else None
    body = [
        f'<body name="catheter" mocap="true" pos="{_f(cath_pos)}" quat="{_f(cath_quat)}">',
        *_wire_bodies(chain, config, wire.friction, clamp=False, pool=pool),
        "</body>",
    ]
    contact: list[str] = []
    boxes = None
    groups = np.zeros(0, dtype=np.int64)
    attrs = _contact_attrs(config, wire.friction)
    geom_attrs = _contact_attrs(config, wire.friction, pair=False)
    if config.wall_mode == "local":
        for p in range(pool.n_pieces):
            body.append(
                f'<body name="wall{p}" mocap="true" pos="0 0 {-1000.0 - p:.6g}">'
                f'<geom name="wall{p}" type="plane" size="2 2 0.1" contype="0" conaffinity="0" '
                f'rgba="0.8 0.3 0.3 0.3"/></body>'
            )
            contact.append(f'<pair geom1="wall{p}" geom2="wirep{p}" {attrs}/>')
    else:
        boxes = full_decomposition(
            case.centers, case.radii, case.tree.parent, case.catheter, n_around=config.n_around
        )
        groups = np.unique(boxes.group)
        for g in groups:
            sel = np.flatnonzero(boxes.group == g)
            ref = boxes.center[sel].mean(axis=0)
            body.append(f'<body name="wallgroup{g}" mocap="true" pos="{_f(ref)}">')
            for b in sel:
                body.append(
                    f'<geom type="box" pos="{_f(boxes.center[b] - ref)}" '
                    f'quat="{_f(boxes.quat[b])}" size="{_f(boxes.half[b])}" contype="0" '
                    f'conaffinity="1" priority="1" {geom_attrs} rgba="0.8 0.3 0.3 0.25"/>'
                )
            body.append("</body>")
    xml = "\n".join(
        [
            f"<mujoco model={quoteattr(title)}>",
            '<compiler angle="radian" autolimits="true"/>',
            _option_xml(config),
            '<visual><global offwidth="1280" offheight="960"/></visual>',
            "<worldbody>",
            '<light pos="0 0 200" dir="0 0 -1" directional="true"/>',
            *body,
            "</worldbody>",
            "<contact>",
            *contact,
            "</contact>",
            "<actuator>",
            f'<velocity name="insert" joint="insert" kv="{config.insertion_kv:.9g}" '
            f'ctrlrange="{-config.max_insertion_mm_s:.9g} {config.max_insertion_mm_s:.9g}"/>',
            f'<velocity name="rotate" joint="rotate" kv="{config.rotation_kv:.9g}" '
            f'ctrlrange="{-config.max_rotation_rad_s:.9g} {config.max_rotation_rad_s:.9g}"/>',
            "</actuator>",
            "</mujoco>",
        ]
    )
    return Scene(xml, config, wire, chain, case, pool, boxes, groups)


def cantilever_xml(chain: WireChain, config: SimConfig | None = None) -> str:
    """The chain alone, clamped at a base ball joint (k = base_k) with no walls (EI tests).

    seg0 hangs from a fixed body through a ball joint standing for the beam [0, mid_0], so the
    static tip deflection is the discrete cantilever of `guidewire.cantilever_deflection`.
    """
    config = config or SimConfig()
    lines = _wire_bodies(chain, config, 0.0, clamp=True)
    dt = config.timestep
    arm = config.armature_factor * chain.base_k * dt**2
    damp = (
        2.0
        * config.damping_ratio
        * math.sqrt(chain.base_k * (arm + distal_inertia(chain, config.mass_scale)[0]))
    )
    lines.insert(
        1,
        f'<joint name="base" type="ball" stiffness="{chain.base_k:.9g}" armature="{arm:.9g}" '
        f'damping="{damp:.9g}"/>',
    )
    lines[0] = '<body name="seg0" pos="0 0 0">'
    return "\n".join(
        ["<mujoco>", _option_xml(config), "<worldbody>", *lines, "</worldbody>", "</mujoco>"]
    )


def wire_geom_segments(scene: Scene, model) -> np.ndarray:
    """(ngeom,) the wire segment each geom of `model` belongs to, -1 for non-wire geoms.

    Full mode names one capsule per segment `wire{i}`; local mode one per pool piece
    `wirep{p}` on segment `pool.segment[p]` (scene._wire_bodies).
    """
    import mujoco

    names = (
        [(f"wire{i}", i) for i in range(scene.chain.n_segments)]
        if scene.pool is None
        else [(f"wirep{p}", int(s)) for p, s in enumerate(scene.pool.segment)]
    )
    seg = np.full(model.ngeom, -1, dtype=np.int64)
    for name, i in names:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if gid < 0:
            raise ValueError(f"scene has no wire geom {name!r}")
        seg[gid] = i
    return seg
