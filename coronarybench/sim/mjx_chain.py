"""Forward kinematics of the guidewire chain in JAX, for MjxSim's wall placement and sensors.

The wire is seg0 (a slide and a hinge joint under the catheter body) followed by one ball
joint per segment; `chain_constants` reads that layout from the MuJoCo model once, and
`chain_frames` walks it with MJX's maths.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from coronarybench.errors import InputError


@dataclass(frozen=True)
class ChainConstants:
    """Model constants of the wire chain (host arrays, static under jit)."""

    rot_qpos: int
    insert_qpos: int
    body_pos: np.ndarray  # (n, 3) wire bodies in their parents' frames
    body_quat: np.ndarray  # (n, 4)
    ball_qpos: np.ndarray  # (n - 1, 4) qpos addresses of the ball joints of seg1..
    slide_axis: np.ndarray
    hinge_axis: np.ndarray
    qpos0: np.ndarray


def chain_constants(m, n_seg: int) -> ChainConstants:
    """The wire chain's constants of MuJoCo model `m` (checks the chain's layout)."""
    import mujoco

    def joint_qpos(name: str) -> int:
        return int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)])

    jt = mujoco.mjtJoint
    bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"seg{i}") for i in range(n_seg)]
    joints = [list(range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])) for b in bodies]
    types = [[int(m.jnt_type[j]) for j in js] for js in joints]
    if types[0] != [jt.mjJNT_SLIDE, jt.mjJNT_HINGE] or any(t != [jt.mjJNT_BALL] for t in types[1:]):
        raise InputError("MjxSim", "expects seg0 with slide + hinge, then one ball joint each")
    if np.any(m.jnt_pos[sum(joints, [])] != 0.0):
        raise InputError("MjxSim", "expects the joints at the body origins")
    j0 = joints[0][0]
    return ChainConstants(
        rot_qpos=joint_qpos("rotate"),
        insert_qpos=joint_qpos("insert"),
        body_pos=m.body_pos[bodies].copy(),
        body_quat=m.body_quat[bodies].copy(),
        ball_qpos=m.jnt_qposadr[[js[0] for js in joints[1:]]][:, None] + np.arange(4),
        slide_axis=m.jnt_axis[j0].copy(),
        hinge_axis=m.jnt_axis[j0 + 1].copy(),
        qpos0=m.qpos0.copy(),
    )


def chain_frames(
    s: ChainConstants, qpos, base_pos, base_quat, unroll: int | bool = 1
) -> tuple[jax.Array, jax.Array]:
    """Proximal end (n, 3) and unit direction (n, 3) of every wire segment.

    The forward kinematics of MJX's `kinematics` (same maths, mjx._src.math) for the wire
    alone, as a `lax.scan` down the chain: MJX unrolls its tree pass per depth level, which
    for the 34-body wire took ~67 s to compile on CPU; this compiles in a few seconds.
    `base_pos`, `base_quat`: the catheter (wire base) pose; `unroll`: of the scan.
    """
    from mujoco.mjx._src import math as mm

    dt = qpos.dtype
    pos = base_pos + mm.rotate(jnp.asarray(s.body_pos[0], dt), base_quat)
    quat = mm.quat_mul(base_quat, jnp.asarray(s.body_quat[0], dt))
    ins, rot = s.insert_qpos, s.rot_qpos
    pos = pos + mm.rotate(jnp.asarray(s.slide_axis, dt), quat) * (qpos[ins] - s.qpos0[ins])
    hinge = mm.axis_angle_to_quat(jnp.asarray(s.hinge_axis, dt), qpos[rot] - s.qpos0[rot])
    quat = mm.quat_mul(quat, hinge)

    def link(carry, x):
        p, q = carry
        bpos, bquat, qloc = x
        p = p + mm.rotate(bpos, q)
        q = mm.quat_mul(mm.quat_mul(q, bquat), mm.normalize(qloc))
        return (p, q), (p, q)

    xs = (jnp.asarray(s.body_pos[1:], dt), jnp.asarray(s.body_quat[1:], dt), qpos[s.ball_qpos])
    _, (p, q) = jax.lax.scan(link, (pos, quat), xs, unroll=unroll)
    start = jnp.concatenate([pos[None], p])
    quats = jnp.concatenate([quat[None], q])
    return start, jax.vmap(mm.quat_to_mat)(quats)[:, :, 2]
