"""The state manifold x = [q; v] and its tangent space.

Drake orders the state of a floating body as q = [qw, qx, qy, qz, x, y, z] (a unit quaternion) and
v = [w_W, v_W] (angular and linear velocity, both in the world frame). A unit quaternion has three
degrees of freedom, so hydroilqr works in the tangent space: a state perturbation is
``dx = [dq; dv]`` of size ``ndx = 2 * nv``, where the three rotational entries of ``dq`` for a
floating body are a world-frame rotation vector. For systems without quaternions the tangent space
is the state space itself (``ndx == nx``) and ``diff``/``integrate`` are plain subtraction and
addition.

    integrate(x, dx):   q_quat <- exp(dtheta) * q_quat,  every other entry  <- entry + dx
    diff(x, x_ref):     the dx with integrate(x_ref, dx) == x
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions stored (w, x, y, z) along the last axis."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def _quat_conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_exp(theta: np.ndarray) -> np.ndarray:
    """Unit quaternion of the rotation vector ``theta`` (..., 3)."""
    angle = np.linalg.norm(theta, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half)/angle -> 1/2 as angle -> 0; the series keeps it exact near zero.
    small = angle < 1e-8
    scale = np.where(small, 0.5 - angle**2 / 48.0, np.sin(half) / np.where(small, 1.0, angle))
    return np.concatenate([np.cos(half), scale * theta], axis=-1)


def quat_log(q: np.ndarray) -> np.ndarray:
    """Rotation vector (..., 3) of the unit quaternion ``q``, choosing the shorter rotation."""
    q = np.where(q[..., :1] < 0.0, -q, q)
    w = np.clip(q[..., :1], -1.0, 1.0)
    vec = q[..., 1:]
    s = np.linalg.norm(vec, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, w)
    small = s < 1e-8
    # A zero quaternion (not a rotation) gives NaN here, without numpy's warnings.
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(small, 2.0 / np.where(small, w, 1.0), angle / np.where(small, 1.0, s))
        return scale * vec


def so3_left_jacobian_inverse(phi: np.ndarray) -> np.ndarray:
    """J_l^{-1}(phi): d log(exp(d) exp(phi)) / d d at d = 0, for rotation vectors ``phi`` (..., 3).

    Returns (..., 3, 3).
    """
    phi = np.asarray(phi, dtype=float)
    angle = np.linalg.norm(phi, axis=-1)[..., None, None]
    x, y, z = phi[..., 0], phi[..., 1], phi[..., 2]
    zero = np.zeros_like(x)
    hat = np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1),
                    np.stack([-y, x, zero], -1)], -2)
    small = angle < 1e-6
    safe = np.where(small, 1.0, angle)
    coef = np.where(small, 1.0 / 12.0,
                    1.0 / safe**2 - (1.0 + np.cos(safe)) / (2.0 * safe * np.sin(safe)))
    return np.eye(3) - 0.5 * hat + coef * (hat @ hat)


#: Drake joint types whose velocities v are the tangent dq (q-dot = v, or a quaternion joint's
#: world-frame angular and linear velocity): a Jacobian with respect to v is one with respect to
#: dq. Others (roll-pitch-yaw floating, ball) need q-dot times :meth:`StateSpace.tangent_basis`.
TANGENT_IS_V = frozenset({"revolute", "prismatic", "weld", "quaternion_floating"})


@dataclass(frozen=True)
class StateSpace:
    """Sizes of x = [q; v] and the location of every unit quaternion in it.

    Attributes:
        nq: Number of generalized positions.
        nv: Number of generalized velocities.
        quaternion_starts: Index in q of each floating body's quaternion (qw first).
        rotation_starts: Index in v (and in the tangent dq) of each matching angular velocity.
    """

    nq: int
    nv: int
    quaternion_starts: tuple[int, ...] = ()
    rotation_starts: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if len(self.quaternion_starts) != len(self.rotation_starts):
            raise ValueError("quaternion_starts and rotation_starts must pair up")
        if self.nq - self.nv != len(self.quaternion_starts):
            raise ValueError("each quaternion adds exactly one position coordinate")

    @property
    def nx(self) -> int:
        """Size of the state vector x."""
        return self.nq + self.nv

    @property
    def ndx(self) -> int:
        """Size of a tangent vector dx."""
        return 2 * self.nv

    @property
    def is_euclidean(self) -> bool:
        """True when the state holds no quaternion (so ``diff`` is subtraction)."""
        return not self.quaternion_starts

    def euclidean_indices(self) -> tuple[np.ndarray, np.ndarray]:
        """Index arrays (positions in x, positions in dx) of all non-quaternion entries."""
        return self._euclidean_indices

    @cached_property
    def _euclidean_indices(self) -> tuple[np.ndarray, np.ndarray]:
        x_idx, dx_idx = [], []
        quat = dict(zip(self.quaternion_starts, self.rotation_starts, strict=True))
        iq = iv = 0
        while iq < self.nq:
            if iq in quat:
                iq += 4
                iv += 3
            else:
                x_idx.append(iq)
                dx_idx.append(iv)
                iq += 1
                iv += 1
        x_idx.extend(range(self.nq, self.nx))
        dx_idx.extend(range(self.nv, self.ndx))
        return np.array(x_idx, dtype=int), np.array(dx_idx, dtype=int)

    def normalize(self, x: np.ndarray) -> np.ndarray:
        """Returns ``x`` (..., nx) with every quaternion scaled to unit length."""
        if self.is_euclidean:
            return x
        x = np.array(x, dtype=float, copy=True)
        for s in self.quaternion_starts:
            x[..., s : s + 4] /= np.linalg.norm(x[..., s : s + 4], axis=-1, keepdims=True)
        return x

    def integrate(self, x: np.ndarray, dx: np.ndarray) -> np.ndarray:
        """x (+) dx for x (..., nx) and dx (..., ndx)."""
        if self.is_euclidean:
            return x + dx
        xi, di = self.euclidean_indices()
        out = np.array(x, dtype=float, copy=True)
        out[..., xi] += dx[..., di]
        for s, r in zip(self.quaternion_starts, self.rotation_starts, strict=True):
            out[..., s : s + 4] = _quat_mul(quat_exp(dx[..., r : r + 3]), x[..., s : s + 4])
        return out

    def diff(self, x: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
        """x (-) x_ref: the tangent dx (..., ndx) with integrate(x_ref, dx) == x."""
        if self.is_euclidean:
            return x - x_ref
        xi, di = self.euclidean_indices()
        shape = (*np.broadcast_shapes(np.shape(x), np.shape(x_ref))[:-1], self.ndx)
        out = np.zeros(shape)
        out[..., di] = x[..., xi] - x_ref[..., xi]
        for s, r in zip(self.quaternion_starts, self.rotation_starts, strict=True):
            rel = _quat_mul(x[..., s : s + 4], _quat_conj(x_ref[..., s : s + 4]))
            out[..., r : r + 3] = quat_log(rel)
        return out

    def diff_jacobian(self, x: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
        """d diff(x (+) d, x_ref) / d d at d = 0, an (ndx, ndx) matrix (identity if Euclidean)."""
        jac = np.eye(self.ndx)
        for r, block in self.diff_jacobian_blocks(x, x_ref):
            jac[r : r + 3, r : r + 3] = block
        return jac

    def diff_jacobian_blocks(self, x: np.ndarray, x_ref: np.ndarray
                             ) -> list[tuple[int, np.ndarray]]:
        """The non-identity part of :meth:`diff_jacobian` for states ``x`` (..., nx): one
        (rotation start, (..., 3, 3) block) per quaternion; the rest is the identity."""
        out = []
        for s, r in zip(self.quaternion_starts, self.rotation_starts, strict=True):
            rel = _quat_mul(x[..., s : s + 4], _quat_conj(x_ref[..., s : s + 4]))
            out.append((r, so3_left_jacobian_inverse(quat_log(rel))))
        return out

    def tangent_basis(self, x: np.ndarray) -> np.ndarray:
        """d integrate(x, d) / d d at d = 0, an (nx, ndx) matrix."""
        xi, di = self.euclidean_indices()
        basis = np.zeros((self.nx, self.ndx))
        basis[xi, di] = 1.0
        for s, r in zip(self.quaternion_starts, self.rotation_starts, strict=True):
            qw, qx, qy, qz = x[s : s + 4]
            # d(exp(t) * q)/dt = 0.5 [0, t] * q: columns are the products with unit axes.
            basis[s : s + 4, r : r + 3] = 0.5 * np.array(
                [[-qx, -qy, -qz], [qw, qz, -qy], [-qz, qw, qx], [qy, -qx, qw]]
            )
        return basis

    def tangent_projection(self, x_raw: np.ndarray) -> np.ndarray:
        """d diff(normalize(y), normalize(x_raw)) / d y at y = x_raw, an (ndx, nx) matrix.

        ``x_raw`` may hold quaternions that are not exactly unit (as Drake's step returns them);
        the projection includes the derivative of the normalization.
        """
        xi, di = self.euclidean_indices()
        proj = np.zeros((self.ndx, self.nx))
        proj[di, xi] = 1.0
        for s, r in zip(self.quaternion_starts, self.rotation_starts, strict=True):
            q = x_raw[s : s + 4]
            norm = float(np.linalg.norm(q))
            qw, qx, qy, qz = q / norm
            # 2 * vec(dq * conj(q)) for unit q; it annihilates the radial direction, so the
            # normalization contributes only the 1/|q| factor.
            proj[r : r + 3, s : s + 4] = (2.0 / norm) * np.array(
                [[-qx, qw, -qz, qy], [-qy, qz, qw, -qx], [-qz, -qy, qx, qw]]
            )
        return proj

    def to_dict(self) -> dict:
        """JSON-serializable description, enough to rebuild this object."""
        return {
            "nq": self.nq,
            "nv": self.nv,
            "quaternion_starts": list(self.quaternion_starts),
            "rotation_starts": list(self.rotation_starts),
        }

    @classmethod
    def from_dict(cls, data: dict) -> StateSpace:
        """Inverse of :meth:`to_dict`."""
        return cls(
            int(data["nq"]),
            int(data["nv"]),
            tuple(int(i) for i in data["quaternion_starts"]),
            tuple(int(i) for i in data["rotation_starts"]),
        )
