"""Task-space cost terms: a frame point's world position and a frame's orientation.

    position:     l_k = 0.5 sum_a w_a r_a^2,   r = p_WP(q_k) - p_target[k]
    orientation:  l_k = 0.5 w ||r||^2,         r = log(R_target[k]' R_WF(q_k))   (a rotation vector)

P is a point fixed in frame F (``point``, in F's coordinates). Both are :class:`CostTerm` s, in a
:class:`~hydroilqr.costs.CostSum` (running) or :class:`~hydroilqr.costs.TerminalCostSum`. The
residual's Jacobian comes from Drake's kinematics, d r / d dq = J (Drake's Jacobian with respect to
v, which is the tangent dq of :mod:`hydroilqr.core.state` for revolute, prismatic and quaternion
joints; for other joints with respect to q-dot, times the tangent basis), and

    l_x = J' W r,   l_xx = J' W J   (Gauss-Newton: the residual's curvature dropped)

in the q block of dx; the velocity block is zero. For the orientation, with the world-frame angular
Jacobian J_w, J = J_l^{-1}(r) R_target' J_w (J_l the SO(3) left Jacobian).

A term is bound to a :class:`~hydroilqr.DrakeDynamics` and evaluates on a plant context of its own
(one SetPositions per knot). It pickles as its dynamics' recipe plus the frame's name, so a worker
process finds (or rebuilds) the same system and looks the frame up again.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.multibody.tree import FrameIndex, JacobianWrtVariable

from hydroilqr.core.errors import MAX_WEIGHT, InputError, as_array, real_array
from hydroilqr.core.state import (
    TANGENT_IS_V,
    _quat_conj,
    _quat_mul,
    quat_log,
    so3_left_jacobian_inverse,
)
from hydroilqr.costs.base import CostTerm, TermExpansion
from hydroilqr.model.dynamics import DrakeDynamics


def frame_names(plant) -> list[str]:
    """Names of the plant's body and model frames (scoped ``model::frame`` where a name is in
    several models); the offset frames Drake adds for joints are left out, though accepted."""
    joint_frames = set()
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        for f in (joint.frame_on_parent(), joint.frame_on_child()):
            if not f.is_body_frame():
                joint_frames.add(f.index())
    frames = [plant.get_frame(FrameIndex(i)) for i in range(plant.num_frames())]
    frames = [f for f in frames if f.index() not in joint_frames and not f.name().startswith("__")]
    plain = [f.name() for f in frames]
    return sorted({f.name() if plain.count(f.name()) == 1 else f.scoped_name().get_full()
                   for f in frames})


def find_frame(plant, name: str):
    """The plant's frame called ``name`` (or ``model::frame``); a one-line error lists the names."""
    frames = [plant.get_frame(FrameIndex(i)) for i in range(plant.num_frames())]
    matches = [f for f in frames if name in (f.name(), f.scoped_name().get_full())]
    if len(matches) == 1:
        return matches[0]
    if matches:
        scoped = ", ".join(sorted(f.scoped_name().get_full() for f in matches))
        raise InputError(f"frame {name!r} is in several models; name one of: {scoped}")
    raise InputError(f"unknown frame {name!r}; frames: {', '.join(frame_names(plant))}")


def _weight(name: str, value, size: int | None) -> np.ndarray | float:
    arr = real_array(name, value)
    if arr.ndim == 0 or size is None:
        if arr.ndim != 0:
            raise InputError(f"{name} must be a number, got shape {arr.shape}")
    elif arr.shape != (size,):
        raise InputError(f"{name} must be a number or {size} numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise InputError(f"{name} must be finite and non-negative, got {arr.tolist()}")
    if np.any(arr > MAX_WEIGHT):  # the cap of Q and R: beyond it a cost overflows to inf
        raise InputError(f"{name} must be at most {MAX_WEIGHT:.0e}, got {np.max(arr):.3g}")
    return float(arr) if arr.ndim == 0 else arr


def _per_knot(name: str, value, width: int) -> np.ndarray:
    arr = real_array(name, value)
    if arr.ndim not in (1, 2) or arr.shape[-1] != width or (arr.ndim == 2 and len(arr) == 0):
        raise InputError(f"{name} must have shape ({width},) or (knots, {width}), got {arr.shape}")
    return as_array(name, arr, arr.shape)


def _quaternions(value) -> np.ndarray:
    """Unit quaternions (wxyz) (..., 4) of rotation targets given as quaternions or matrices."""
    if isinstance(value, RotationMatrix):
        value = value.matrix()
    arr = real_array("rotation_target", value)
    if arr.shape[-2:] == (3, 3):
        mats = as_array("rotation_target", arr, arr.shape).reshape(-1, 3, 3)
        # Drake checks orthonormality only in debug builds: a scaled or mirrored matrix would
        # give a quaternion of some other rotation.
        gram = np.swapaxes(mats, -1, -2) @ mats
        if not (np.allclose(gram, np.eye(3), atol=1e-6) and np.all(np.linalg.det(mats) > 0)):
            raise InputError("rotation_target matrices must be rotations (orthonormal, "
                             "determinant +1)")
        try:
            quats = [RotationMatrix(m).ToQuaternion().wxyz() for m in mats]
        except RuntimeError as exc:
            raise InputError("rotation_target matrices must be rotations") from exc
        return np.array(quats).reshape(*arr.shape[:-2], 4)
    arr = _per_knot("rotation_target", arr, 4)
    norm = np.linalg.norm(arr, axis=-1, keepdims=True)
    if np.any(norm < 1e-9):
        raise InputError("rotation_target quaternions must not be zero")
    return arr / norm


def rpy_quaternion(rpy) -> np.ndarray:
    """The unit quaternion (wxyz) of Drake's roll-pitch-yaw angles (rad; R = Rz(y) Ry(p) Rx(r))."""
    return RollPitchYaw(np.asarray(rpy, dtype=float)).ToQuaternion().wxyz()


_TANGENT_IS_V = TANGENT_IS_V  # see hydroilqr.core.state


class _FrameTerm(CostTerm):
    """Kinematics shared by the frame terms: poses and tangent Jacobians of a frame point."""

    def __init__(self, dynamics: DrakeDynamics, frame: str, point, name: str) -> None:
        if not isinstance(dynamics, DrakeDynamics):
            raise InputError("a frame cost needs the DrakeDynamics whose plant holds the frame")
        self.dynamics = dynamics
        self.frame = str(frame)
        find_frame(dynamics.plant, self.frame)  # fail now, not inside the solver
        self.point = as_array("point", point, (3,))
        self.name = name
        self.ndx, self.nu = dynamics.ndx, dynamics.nu
        self._drake = None  # (plant, frame, context, wrt), rebuilt on first use in every process

    def __getstate__(self) -> dict:
        # Drake objects do not pickle; the dynamics pickles as its recipe.
        return {**self.__dict__, "_drake": None}

    def _objects(self):
        if self._drake is None:
            plant = self.dynamics.plant
            # With respect to v where the tangent dq is v (measured ~2x faster); otherwise with
            # respect to q-dot, mapped through the tangent basis: exact for every joint type.
            simple = all(plant.get_joint(i).type_name() in _TANGENT_IS_V
                         for i in plant.GetJointIndices())
            wrt = JacobianWrtVariable.kV if simple else JacobianWrtVariable.kQDot
            self._drake = (plant, find_frame(plant, self.frame), plant.CreateDefaultContext(),
                           wrt)
        return self._drake

    def kinematics(self, xs: np.ndarray, jacobian: bool = False, orientation: bool = False):
        """The point's world position and optionally the frame's orientation and the Jacobian.

        Args:
            xs: (n, nx) states.
            jacobian: Also return the point's tangent Jacobian.
            orientation: Also return R_WF as quaternions.

        Returns:
            positions (n, 3) of p_WP, quaternions (n, 4) of R_WF (wxyz) or None, and J
            (n, 6, nv) or None: d [angle_W; p_WP] / d dq, angular rows first (world frame).
        """
        plant, frame, context, wrt = self._objects()
        world = plant.world_frame()
        space = self.dynamics.state_space
        nq, n = space.nq, xs.shape[0]
        poses = np.empty((n, 4, 4))
        quats = np.empty((n, 4)) if orientation else None
        J = np.empty((n, 6, nq if wrt == JacobianWrtVariable.kQDot else space.nv)) if (
            jacobian) else None
        for k in range(n):
            plant.SetPositions(context, xs[k, :nq])
            X = plant.CalcRelativeTransform(context, world, frame)
            poses[k] = X.GetAsMatrix4()  # measured ~15x cheaper than rotation().matrix()
            if orientation:
                quats[k] = X.rotation().ToQuaternion().wxyz()
            if jacobian:
                J[k] = plant.CalcJacobianSpatialVelocity(context, wrt, frame, self.point, world,
                                                         world)
        if jacobian and wrt == JacobianWrtVariable.kQDot and not space.is_euclidean:
            J = J @ np.stack([space.tangent_basis(x)[:nq, : space.nv] for x in xs])
        points = poses[:, :3, :3] @ self.point + poses[:, :3, 3]
        return points, quats, J

    def _batch(self, xs, knots):
        single = xs.ndim == 1
        self._check_knots(knots)
        knots = np.atleast_1d(np.asarray(0 if knots is None else knots, dtype=int))
        return single, np.atleast_2d(xs), knots

    def _expansion(self, single: bool, l, r, W, Jr) -> TermExpansion:
        """0.5 r'Wr, J'Wr and J'WJ placed in the q block of dx."""
        nv = self.dynamics.state_space.nv
        n = len(l)
        lx = np.zeros((n, self.ndx))
        lxx = np.zeros((n, self.ndx, self.ndx))
        WJ = W[..., :, None] * Jr  # W is a diagonal, (3,) or (n, 3)
        lx[:, :nv] = np.einsum("nai,na->ni", WJ, r)
        lxx[:, :nv, :nv] = np.einsum("nai,naj->nij", Jr, WJ)
        if single:
            return TermExpansion(l[0], lx[0], lxx[0])
        return TermExpansion(l, lx, lxx)


class FramePositionTerm(_FrameTerm):
    """l_k = 0.5 sum_a w_a (p_WP(q_k) - p_target[k])_a^2 for a point P fixed in a frame.

    Args:
        dynamics: The system whose plant holds the frame.
        frame: Frame name (a body's name is its body frame); ``model::frame`` if ambiguous.
        target: (3,) world position (m), or (M, 3) one per absolute knot 0..M-1.
        weight: w >= 0: a number, or (3,) per world axis (scale running weights by dt as Q is).
        point: (3,) P in frame F's coordinates (m); default F's origin.
        name: Label (default ``<frame>_position``).
    """

    def __init__(self, dynamics: DrakeDynamics, frame: str, target, weight=1.0,
                 point=(0.0, 0.0, 0.0), name: str | None = None) -> None:
        super().__init__(dynamics, frame, point, name or f"{frame}_position")
        self.target = _per_knot("target", target, 3)
        self.knots = len(self.target) if self.target.ndim == 2 else None
        self.weight = _weight("weight", weight, 3)

    def residuals(self, xs: np.ndarray, knots=None) -> np.ndarray:
        """r = p_WP - p_target, (n, 3) for states (n, nx) at absolute ``knots`` ((1, 3) for one
        state (nx,))."""
        _, xs2, knots2 = self._batch(xs, knots)
        return self._residuals(xs2, knots2, False)[0]

    def _residuals(self, xs, knots, jacobian):
        points, _, J = self.kinematics(xs, jacobian)
        target = self.target[knots] if self.target.ndim == 2 else self.target
        return points - target, (None if J is None else J[:, 3:])

    def values(self, xs, us, knots):
        single, xs2, knots2 = self._batch(xs, knots)
        r, _ = self._residuals(xs2, knots2, False)
        l = 0.5 * np.sum(self.weight * r * r, axis=-1)
        return l[0] if single else l

    def expand(self, xs, us, knots):
        single, xs2, knots2 = self._batch(xs, knots)
        r, Jr = self._residuals(xs2, knots2, True)
        W = np.broadcast_to(self.weight, r.shape)
        return self._expansion(single, 0.5 * np.sum(W * r * r, axis=-1), r, W, Jr)

    def describe(self):
        return {"type": type(self).__name__, "name": self.name, "frame": self.frame,
                "point": self.point.tolist(),
                "target": self.target.tolist() if self.target.ndim == 1 else "per-knot",
                "weight": np.asarray(self.weight).tolist()}


class FrameOrientationTerm(_FrameTerm):
    """l_k = 0.5 w ||log(R_target[k]' R_WF(q_k))||^2: the frame's rotation error (rad).

    Args:
        dynamics: The system whose plant holds the frame.
        frame: Frame name; ``model::frame`` if ambiguous.
        target: R_target: a unit quaternion (4,) wxyz (Drake's order), (M, 4) one per absolute
            knot, a (3, 3) rotation matrix or a pydrake ``RotationMatrix``.
        weight: w >= 0 (scale running weights by dt as Q is).
        name: Label (default ``<frame>_rotation``).
    """

    def __init__(self, dynamics: DrakeDynamics, frame: str, target, weight=1.0,
                 name: str | None = None) -> None:
        super().__init__(dynamics, frame, (0.0, 0.0, 0.0), name or f"{frame}_rotation")
        self.target = _quaternions(target)
        self.knots = len(self.target) if self.target.ndim == 2 else None
        self.weight = _weight("rotation weight", weight, None)
        self._target_rotation = np.array(
            [RotationMatrix(Quaternion(wxyz=q)).matrix() for q in self.target.reshape(-1, 4)]
        ).reshape(*self.target.shape[:-1], 3, 3)

    def residuals(self, xs: np.ndarray, knots=None) -> np.ndarray:
        """r = log(R_target' R_WF) (n, 3), a rotation vector in the target's frame ((1, 3) for
        one state (nx,))."""
        _, xs2, knots2 = self._batch(xs, knots)
        return self._residuals(xs2, knots2, False)[0]

    def _residuals(self, xs, knots, jacobian):
        _, quats, J = self.kinematics(xs, jacobian, orientation=True)
        per_knot = self.target.ndim == 2
        target = self.target[knots] if per_knot else self.target
        r = quat_log(_quat_mul(_quat_conj(target), quats))
        if J is None:
            return r, None
        R_t = self._target_rotation[knots] if per_knot else self._target_rotation
        # dr = J_l^{-1}(r) R_t' dtheta_W, dtheta_W = J_w dq.
        Jr = so3_left_jacobian_inverse(r) @ (np.swapaxes(R_t, -1, -2) @ J[:, :3])
        return r, Jr

    def values(self, xs, us, knots):
        single, xs2, knots2 = self._batch(xs, knots)
        r, _ = self._residuals(xs2, knots2, False)
        l = 0.5 * self.weight * np.sum(r * r, axis=-1)
        return l[0] if single else l

    def expand(self, xs, us, knots):
        single, xs2, knots2 = self._batch(xs, knots)
        r, Jr = self._residuals(xs2, knots2, True)
        W = np.full(r.shape, self.weight)
        return self._expansion(single, 0.5 * self.weight * np.sum(r * r, axis=-1), r, W, Jr)

    def describe(self):
        return {"type": type(self).__name__, "name": self.name, "frame": self.frame,
                "target_wxyz": self.target.tolist() if self.target.ndim == 1 else "per-knot",
                "weight": self.weight}

