"""MuJoCo's smooth rigid-body dynamics for a small kinematic tree, with dense tree matrices.

The same quantities as MJX's ``smooth.com_pos``, ``crb``, ``com_vel``, ``rne`` (without the
inertial term) and ``support.xfrc_accumulate`` -- the composite-rigid-body mass matrix, the
Coriolis/centrifugal/gravity bias and the generalised force of ``xfrc_applied`` -- computed with
the same formulas (MuJoCo's com-based spatial algebra: motion [angular; linear] about the root's
subtree centre of mass), but with each walk over the tree written as one product with a constant
0/1 matrix of the tree's ancestry instead of a gather/scatter per tree level. For the vehicle's
11 bodies and 21 dofs these products are a few hundred multiply-adds, and they vectorise over a
batch where the level-by-level scatters of MJX do not (docs/results/bench: the change and its
speed-up). Also here: the kinematics as one fused pass over the bodies (``kinematics``), the
implicit-damping Euler step (``euler``) and its solve of (M + h D) qacc = f by blocks for a free
root with serial chains (``solve_arrow``). Nothing of the physics changes:
``tests/test_dynamics.py`` checks every field against MJX's own functions and the whole step
against C MuJoCo.

Supports trees of free and hinge joints (the vehicle: a free trunk and 15 hinges); ``check_model``
refuses anything else. Pure functions; the caller jits and vmaps. The ancestry matrices are
NumPy constants computed at trace time from the model's static index arrays.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx
from mujoco.mjx._src import forward, passive, smooth, support
from mujoco.mjx._src import math as mm

_FREE, _HINGE = int(mujoco.mjtJoint.mjJNT_FREE), int(mujoco.mjtJoint.mjJNT_HINGE)
# cinert layout (MJX): [Ixx, Iyy, Izz, Ixy, Ixz, Iyz, m c_x, m c_y, m c_z, m]
_TRIU = ((0, 1, 2, 0, 0, 1), (0, 1, 2, 1, 2, 2))
_SYM = ((0, 3, 4), (3, 1, 5), (4, 5, 2))


def check_model(m) -> None:
    """Raise ValueError unless the model is a tree of free and hinge joints this module supports."""
    bad = [int(t) for t in np.asarray(m.jnt_type) if int(t) not in (_FREE, _HINGE)]
    if bad:
        raise ValueError(
            f"dynamics.py supports free and hinge joints only; the model has joint types {bad}"
        )
    if m.ntendon or m.nflex:
        raise ValueError("dynamics.py does not support tendons or flexes")


@functools.lru_cache(maxsize=16)
def _tree(parent: tuple, dof_body: tuple, dof_jnt: tuple, jnt_type: tuple, jnt_dofadr: tuple):
    nb, nv = len(parent), len(dof_body)
    sub = np.zeros((nb, nb), np.float32)  # sub[i, b] = 1 if body b is in the subtree of body i
    for b in range(nb):
        i = b
        while True:
            sub[i, b] = 1.0
            if i == 0:
                break
            i = parent[i]
    # chain[b, j] = 1 if dof j moves body b (dof j's body is b or an ancestor of b)
    chain = sub[np.asarray(dof_body, int), :].T.copy() if nv else np.zeros((nb, 0), np.float32)
    # before[j, i] = 1 if dof i adds to the velocity that dof j's cdof_dot is taken against
    # (MuJoCo mj_comVel: ancestors' dofs, earlier joints of the same body, and for a free joint's
    # rotational dofs its translational ones).
    before = np.zeros((nv, nv), np.float32)
    free_trans = np.zeros(nv, bool)
    for j in range(nv):
        jj = dof_jnt[j]
        if jnt_type[jj] == _FREE and j - jnt_dofadr[jj] < 3:
            free_trans[j] = True
        for i in range(nv):
            if not sub[dof_body[i], dof_body[j]]:
                continue
            if dof_body[i] != dof_body[j]:
                before[j, i] = 1.0
            elif dof_jnt[i] < dof_jnt[j]:
                before[j, i] = 1.0
            elif dof_jnt[i] == dof_jnt[j] and jnt_type[jj] == _FREE:
                before[j, i] = float(i - jnt_dofadr[jj] < 3 <= j - jnt_dofadr[jj])
    return sub, chain, before, free_trans


def tree_matrices(m):
    """(sub (nbody, nbody), chain (nbody, nv), before (nv, nv), free_trans (nv,)), NumPy."""
    return _tree(
        tuple(int(x) for x in m.body_parentid),
        tuple(int(x) for x in m.dof_bodyid),
        tuple(int(x) for x in m.dof_jntid),
        tuple(int(x) for x in m.jnt_type),
        tuple(int(x) for x in m.jnt_dofadr),
    )


def _motion_cross(u, v):
    # MuJoCo mju_crossMotion, [ang; lin], batched over the leading axes.
    ang = jnp.cross(u[..., :3], v[..., :3])
    lin = jnp.cross(u[..., 3:], v[..., :3]) + jnp.cross(u[..., :3], v[..., 3:])
    return jnp.concatenate([ang, lin], axis=-1)


def _motion_cross_force(v, f):
    ang = jnp.cross(v[..., :3], f[..., :3]) + jnp.cross(v[..., 3:], f[..., 3:])
    lin = jnp.cross(v[..., :3], f[..., 3:])
    return jnp.concatenate([ang, lin], axis=-1)


def _inert_mul(cinert, v):
    # MuJoCo mju_mulInertVec: spatial inertia (10,) times motion (6,) -> force (6,).
    c = [cinert[..., k] for k in range(6)]
    inr = jnp.stack([jnp.stack([c[a] for a in row], -1) for row in _SYM], -2)
    pos, mass = cinert[..., 6:9], cinert[..., 9:10]
    ang = jnp.einsum("...ij,...j->...i", inr, v[..., :3]) + jnp.cross(pos, v[..., 3:])
    lin = mass * v[..., 3:] - jnp.cross(pos, v[..., :3])
    return jnp.concatenate([ang, lin], axis=-1)


def kinematics(m, d):
    """Global frames of bodies, joints and sites (as MJX ``smooth.kinematics``, without geoms,
    cameras and lights, which no physics term reads): ``xpos, xquat, xmat, xanchor, xaxis,
    xipos, ximat, site_xpos, site_xmat``, and qpos with its free-joint quaternion normalised.

    One pass over the bodies in index order (parents come first in MuJoCo), each a few
    quaternion products on static slices of qpos, so that XLA fuses the whole pass.
    """
    qpos = d.qpos
    jnt_type, jnt_adr = np.asarray(m.jnt_type), np.asarray(m.jnt_qposadr)
    parent = np.asarray(m.body_parentid)
    jnt_of_body = [[] for _ in range(m.nbody)]
    for j, b in enumerate(np.asarray(m.jnt_bodyid)):
        jnt_of_body[b].append(j)
    pos_l, quat_l = [m.body_pos[0]], [m.body_quat[0]]
    anchors, axes = [None] * m.njnt, [None] * m.njnt
    for b in range(1, m.nbody):
        pos = pos_l[parent[b]] + mm.rotate(m.body_pos[b], quat_l[parent[b]])
        quat = mm.quat_mul(quat_l[parent[b]], m.body_quat[b])
        for j in jnt_of_body[b]:
            a = int(jnt_adr[j])
            if jnt_type[j] == _FREE:
                anchors[j], axes[j] = qpos[a : a + 3], jnp.array([0.0, 0.0, 1.0], qpos.dtype)
                pos, quat = qpos[a : a + 3], mm.normalize(qpos[a + 3 : a + 7])
                qpos = qpos.at[a + 3 : a + 7].set(quat)
            else:
                anchors[j] = mm.rotate(m.jnt_pos[j], quat) + pos
                axes[j] = mm.rotate(m.jnt_axis[j], quat)
                quat = mm.quat_mul(quat, mm.axis_angle_to_quat(m.jnt_axis[j], qpos[a] - m.qpos0[a]))
                pos = anchors[j] - mm.rotate(m.jnt_pos[j], quat)
        # Materialise each body's frame: without the barrier XLA fuses the whole chain into every
        # consumer and recomputes it per element (measured 25x slower).
        pos, quat = jax.lax.optimization_barrier((pos, quat))
        pos_l.append(pos)
        quat_l.append(quat)
    xpos, xquat = jnp.stack(pos_l).astype(qpos.dtype), jnp.stack(quat_l).astype(qpos.dtype)
    xmat = jax.vmap(mm.quat_to_mat)(xquat)
    l2g = jax.vmap(support.local_to_global)
    xipos, ximat = l2g(xpos, xquat, m.body_ipos, m.body_iquat)
    sb = [int(b) for b in np.asarray(m.site_bodyid)]
    site_xpos, site_xmat = l2g(
        jnp.stack([pos_l[b] for b in sb]).astype(qpos.dtype),
        jnp.stack([quat_l[b] for b in sb]).astype(qpos.dtype),
        m.site_pos,
        m.site_quat,
    )
    return d.replace(
        qpos=qpos,
        xanchor=jnp.stack(anchors),
        xaxis=jnp.stack(axes),
        xpos=xpos,
        xquat=xquat,
        xmat=xmat,
        xipos=xipos,
        ximat=ximat,
        site_xpos=site_xpos,
        site_xmat=site_xmat,
    )


def com_pos(m, d):
    """``subtree_com``, ``cinert``, ``cdof`` (as MJX ``smooth.com_pos``), after kinematics."""
    sub, _, _, _ = tree_matrices(m)
    mass = jnp.asarray(m.body_mass)
    sub_mass = sub @ mass
    sub_pos = sub @ (d.xipos * mass[:, None])
    com = sub_pos / jnp.maximum(sub_mass, mujoco.mjMINVAL)[:, None]
    com = jnp.where((sub_mass < mujoco.mjMINVAL)[:, None], d.xipos, com)

    root_com = com[np.asarray(m.body_rootid)]
    off = d.xipos - root_com  # (nbody, 3)
    # inertia about the body's com in the world frame, shifted to root_com (parallel axes)
    rot = jnp.einsum("bij,bj,bkj->bik", d.ximat, jnp.asarray(m.body_inertia), d.ximat)
    eye = jnp.eye(3, dtype=off.dtype)
    shift = jnp.sum(off * off, -1)[:, None, None] * eye - off[:, :, None] * off[:, None, :]
    inert = rot + shift * mass[:, None, None]
    cinert = jnp.concatenate(
        [
            jnp.stack([inert[:, a, b] for a, b in zip(*_TRIU)], -1),
            off * mass[:, None],
            mass[:, None],
        ],
        axis=-1,
    )

    # motion dofs about the root's subtree com: [axis; axis x (root_com - anchor)]
    jnt_body = np.asarray(m.jnt_bodyid)
    cdofs = []
    for j, typ in enumerate(np.asarray(m.jnt_type)):
        o = root_com[jnt_body[j]] - d.xanchor[j]
        if typ == _FREE:
            axes = d.xmat[jnt_body[j]].T  # rows: body axes in the world frame
            cdofs.append(jnp.eye(3, 6, 3, dtype=off.dtype))
            cdofs.append(jnp.concatenate([axes, jnp.cross(axes, o)], axis=-1))
        else:
            a = d.xaxis[j]
            cdofs.append(jnp.concatenate([a, jnp.cross(a, o)])[None])
    cdof = jnp.concatenate(cdofs, axis=0)
    return d.tree_replace({"subtree_com": com, "_impl.cinert": cinert, "cdof": cdof})


def crb(m, d):
    """Composite rigid-body inertias and the (sparse) joint-space mass matrix, as MJX ``crb``."""
    sub, _, _, _ = tree_matrices(m)
    crb_body = (sub @ d._impl.cinert).at[0].set(0.0)
    crb_cdof = _inert_mul(crb_body[np.asarray(m.dof_bodyid)], d.cdof)
    return d.tree_replace({"_impl.crb": crb_body, "_impl.M": make_m(m, crb_cdof, d.cdof)})


def make_m(m, a: jax.Array, b: jax.Array) -> jax.Array:
    """MuJoCo's sparse M (``M_rowadr/M_rownnz/M_colind`` layout): a_i . b_j + armature on the
    diagonal, as MJX ``support.make_m``, from one dense (nv, nv) product and a static take."""
    flat, diag = _m_layout(m)
    return jnp.take((a @ b.T).reshape(-1), flat) + diag @ m.dof_armature


def _m_layout(m):
    """Flat (row-major dense) index of each sparse M entry, and the (nnz, nv) 0/1 matrix that
    places a per-dof vector on M's diagonal (model values may be traced: no host scatter)."""
    rows = np.repeat(np.arange(m.nv), np.asarray(m.M_rownnz))
    flat = (rows * m.nv + np.asarray(m.M_colind)).astype(np.int32)
    diag = np.zeros((len(rows), m.nv), np.float32)
    diag[np.asarray(m.M_rowadr) + np.asarray(m.M_rownnz) - 1, np.arange(m.nv)] = 1.0
    return flat, diag


def com_vel(m, d):
    """Body spatial velocities ``cvel`` and ``cdof_dot`` (as MJX ``smooth.com_vel``)."""
    _, chain, before, free_trans = tree_matrices(m)
    cdof_qvel = d.cdof * d.qvel[:, None]
    cvel = chain @ cdof_qvel  # (nbody, 6)
    v_before = before @ cdof_qvel  # (nv, 6)
    cdof_dot = _motion_cross(v_before, d.cdof)
    cdof_dot = jnp.where(jnp.asarray(free_trans)[:, None], 0.0, cdof_dot)
    return d.replace(cvel=cvel, cdof_dot=cdof_dot)


def rne(m, d):
    """Bias force ``qfrc_bias`` = C(q, qdot) + g(q) (as MJX ``smooth.rne`` with flg_acc False)."""
    sub, chain, _, _ = tree_matrices(m)
    grav = jnp.concatenate([jnp.zeros(3), -jnp.asarray(m.opt.gravity)]).astype(d.cdof.dtype)
    if m.opt.disableflags & mjx.DisableBit.GRAVITY:
        grav = jnp.zeros_like(grav)
    cacc = grav + chain @ (d.cdof_dot * d.qvel[:, None])  # (nbody, 6)
    cinert = d._impl.cinert
    loc = _inert_mul(cinert, cacc) + _motion_cross_force(d.cvel, _inert_mul(cinert, d.cvel))
    cfrc = sub @ loc
    qfrc_bias = jnp.sum(d.cdof * cfrc[np.asarray(m.dof_bodyid)], axis=-1)
    return d.replace(qfrc_bias=qfrc_bias)


def xfrc_accumulate(m, d) -> jax.Array:
    """Generalised force (nv,) of ``xfrc_applied`` (force and torque at each body's com):
    sum_b J_b^T [f_b; tau_b], as MJX ``support.xfrc_accumulate``."""
    sub, _, _, _ = tree_matrices(m)
    f, tau = d.xfrc_applied[:, :3], d.xfrc_applied[:, 3:]
    r = d.xipos - d.subtree_com[np.asarray(m.body_rootid)]
    wrench = jnp.concatenate([tau + jnp.cross(r, f), f], axis=-1)  # [torque; force] about com
    total = sub @ wrench
    return jnp.sum(d.cdof * total[np.asarray(m.dof_bodyid)], axis=-1)


def velocity(m, d):
    """Velocity-dependent terms (MJX ``fwd_velocity`` for this tree): actuator velocities,
    ``cvel``/``cdof_dot``, passive (joint damping) and bias forces."""
    d = d.tree_replace({"_impl.actuator_velocity": d._impl.actuator_moment @ d.qvel})
    d = com_vel(m, d)
    d = passive.passive(m, d)
    return rne(m, d)


def position(m, d):
    """Position-dependent terms (MJX ``fwd_position`` for this tree, without its factorisation of
    M, which the implicit Euler step does not use): kinematics, ``subtree_com/cinert/cdof``, the
    mass matrix M and the actuator moments."""
    d = kinematics(m, d)
    d = com_pos(m, d)
    d = crb(m, d)
    return smooth.transmission(m, d)


def euler(m, d, solve: str = "arrow"):
    """Sum the smooth forces and take MuJoCo's Euler step (after ``fwd_actuation``).

    qfrc_smooth = qfrc_passive - qfrc_bias + qfrc_actuator + qfrc_applied + J^T xfrc_applied.
    With joint damping D and the integrator's implicit damping on (MuJoCo's default), the
    acceleration integrated is (M + h D)^-1 qfrc_smooth, exactly as in MJX/MuJoCo ``euler``;
    it is what ``qacc`` and ``qacc_smooth`` hold here (MuJoCo's explicit M^-1 qfrc_smooth, which
    the step does not use, is not computed). The solve is ``solve_arrow`` for a free root with
    serial chains (the vehicle), MJX's sparse LDL otherwise or with ``solve="ldl"``
    (``mjcf.Physics.solve``). Needs no constraint rows.
    """
    qfrc = d.qfrc_passive - d.qfrc_bias + d.qfrc_actuator + d.qfrc_applied + xfrc_accumulate(m, d)
    M = d._impl.M
    if not m.opt.disableflags & mjx.DisableBit.EULERDAMP:
        M = M + _m_layout(m)[1] @ (m.opt.timestep * m.dof_damping)
    if solve == "arrow" and arrow_layout(m) is not None:
        qacc = solve_arrow(m, M, qfrc)
    else:
        qacc = smooth.solve_m(m, smooth.factor_m(m, d.tree_replace({"_impl.M": M})), qfrc)
    d = d.replace(qfrc_smooth=qfrc, qacc_smooth=qacc, qacc=qacc)
    return forward._advance(m, d, d.act_dot, qacc)


# ---------------------------------------------------------------------------------------------
# Block solve of M x = f for a free root with serial chains ("arrow" structure)
# ---------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=16)
def _arrow(dof_parent: tuple, rownnz: tuple, rowadr: tuple, colind: tuple, root_free: bool):
    nv = len(dof_parent)
    if not root_free or nv <= 6 or dof_parent[:6] != (-1, 0, 1, 2, 3, 4):
        return None
    children = [[] for _ in range(nv)]
    for j in range(6, nv):
        children[dof_parent[j]].append(j)
    if any(len(children[j]) > 1 for j in range(6, nv)):
        return None  # a chain branches: not an arrow
    chains = []
    for head in children[5]:
        chain = [head]
        while children[chain[-1]]:
            chain.append(children[chain[-1]][0])
        chains.append(chain)
    if sum(len(c) for c in chains) != nv - 6:
        return None
    nmax = max(len(c) for c in chains)
    # sparse address of M[i, j] (j an ancestor of i or i itself); nnz = a zero slot
    nnz = int(sum(rownnz))
    adr = {}
    for i in range(nv):
        for k in range(rownnz[i]):
            adr[(i, colind[rowadr[i] + k])] = rowadr[i] + k

    def at(i, j):  # M is symmetric and stored as its lower triangle
        return adr.get((max(i, j), min(i, j)), nnz)

    K = len(chains)
    idx = np.zeros((K, nmax), int)
    valid = np.zeros((K, nmax), bool)
    for k, c in enumerate(chains):
        idx[k, : len(c)], valid[k, : len(c)] = c, True
    a_adr = np.array([[at(i, j) for j in range(6)] for i in range(6)])
    c_adr = np.full((K, nmax, nmax), nnz)
    b_adr = np.full((K, nmax, 6), nnz)
    for k in range(K):
        for s in range(nmax):
            if not valid[k, s]:
                continue
            b_adr[k, s] = [at(idx[k, s], j) for j in range(6)]
            for t in range(nmax):
                if valid[k, t]:
                    c_adr[k, s, t] = at(idx[k, s], idx[k, t])
    pad_eye = ((~valid)[:, :, None] * np.eye(nmax)).astype(np.float32)  # 1 on padded rows
    f_adr = np.where(valid, idx, nv)  # nv = a zero slot of f
    order = np.zeros(nv, int)  # dof -> its place in [x_0 (6), x_1 .. x_K padded, flattened]
    order[:6] = np.arange(6)
    order[idx[valid]] = 6 + np.flatnonzero(valid.ravel())
    # int32 like MuJoCo's own index arrays: int64 NumPy indices are cached by JAX as int32 in
    # x32 mode and then clash with int64 sizes if x64 is switched on later in the process.
    i32 = lambda a: np.asarray(a, np.int32)  # noqa: E731
    return i32(a_adr), i32(c_adr), i32(b_adr), pad_eye, i32(f_adr), i32(order)


def arrow_layout(m):
    """Static layout of ``solve_arrow`` for this model, or None if M is not an arrow: the dofs of
    a free root joint (0-5) and serial chains hanging from it (each dof with at most one child)."""
    jt = np.asarray(m.jnt_type)
    return _arrow(
        tuple(int(x) for x in m.dof_parentid),
        tuple(int(x) for x in m.M_rownnz),
        tuple(int(x) for x in m.M_rowadr),
        tuple(int(x) for x in m.M_colind),
        bool(len(jt) and jt[0] == _FREE),
    )


def _cholesky(a):
    # Lower Cholesky factor of SPD (..., n, n), unrolled over the columns (no LAPACK call).
    n = a.shape[-1]
    cols = []
    for j in range(n):
        v = a[..., :, j]
        for p in range(j):
            v = v - cols[p] * cols[p][..., j : j + 1]
        cols.append(jnp.where(np.arange(n) >= j, v / jnp.sqrt(v[..., j : j + 1]), 0.0))
    return jnp.stack(cols, -1)


def _solve_lower(lo, b):
    # L y = b for L (..., n, n) lower and b (..., n, r), forward substitution.
    rows = []
    for i in range(lo.shape[-1]):
        r = b[..., i, :]
        for p in range(i):
            r = r - lo[..., i, p : p + 1] * rows[p]
        rows.append(r / lo[..., i, i : i + 1])
    return jnp.stack(rows, -2)


def _solve_upper(lo, y):
    # L^T x = y, backward substitution.
    n = lo.shape[-1]
    rows = [None] * n
    for i in range(n - 1, -1, -1):
        r = y[..., i, :]
        for p in range(i + 1, n):
            r = r - lo[..., p, i : i + 1] * rows[p]
        rows[i] = r / lo[..., i, i : i + 1]
    return jnp.stack(rows, -2)


def solve_arrow(m, M: jax.Array, f: jax.Array) -> jax.Array:
    """x = M^-1 f for MuJoCo's sparse M (``M_rowadr`` layout) of an arrow-structured tree.

    M = [[A, B^T], [B, C]] with A the 6x6 root (free joint) block and C = diag(C_1..C_K) the
    chains' dense blocks. Eliminating the chains first (the order of MuJoCo's own LDL, deepest
    dof first): C_k = L_k L_k^T, Y_k = L_k^-1 B_k, y_k = L_k^-1 f_k; the root solves
    (A - sum Y_k^T Y_k) x_0 = f_0 - sum Y_k^T y_k, then x_k = L_k^-T (y_k - Y_k x_0). Exact (the
    same x as MJX's factor_m + solve_m up to float rounding); chains padded to one length with
    identity rows so that all K Cholesky factorisations run as one batched computation.
    """
    a_adr, c_adr, b_adr, pad_eye, f_adr, order = arrow_layout(m)
    mz = jnp.concatenate([M, jnp.zeros(1, M.dtype)])
    fz = jnp.concatenate([f, jnp.zeros(1, f.dtype)])
    A, C, B, fk = mz[a_adr], mz[c_adr] + pad_eye, mz[b_adr], fz[f_adr]
    lo = _cholesky(C)
    yy = _solve_lower(lo, jnp.concatenate([B, fk[..., None]], -1))
    Y, y = yy[..., :6], yy[..., 6]
    S = A - jnp.einsum("kni,knj->ij", Y, Y)
    g = f[:6] - jnp.einsum("kni,kn->i", Y, y)
    ls = _cholesky(S)
    x0 = _solve_upper(ls, _solve_lower(ls, g[:, None]))[:, 0]
    xk = _solve_upper(lo, (y - jnp.einsum("kni,i->kn", Y, x0))[..., None])[..., 0]
    return jnp.concatenate([x0, xk.reshape(-1)])[order]
