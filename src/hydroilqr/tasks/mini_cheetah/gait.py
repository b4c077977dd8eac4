"""What a Mini Cheetah run did: foot forces, contacts and slip, body clearance, footfall metrics
(pair correlations, stride frequency, flight, the trot criterion), base velocity tracking and
recovery from a push, and the summary ``mpc`` reports."""

from __future__ import annotations

from typing import Literal

import numpy as np

from hydroilqr.core.errors import InputError, check_choice
from hydroilqr.model.dynamics import DrakeDynamics
from hydroilqr.models.mini_cheetah import BASE_BODY, FOOT_FRAMES, FOOT_RADIUS, LEGS
from hydroilqr.tasks import footfall
from hydroilqr.tasks.footfall import (
    TROT_CRITERION,
    TROT_DUTY_RANGE,
    TROT_MARGIN,
    TROT_MIN_DIAGONAL,
    _contact_array,
    gait_metrics,
    longest_flight,
    pair_correlations,
    stride_frequency,
    trot_like,
)
from hydroilqr.tasks.mini_cheetah.task import MiniCheetahTask

__all__ = [  # the footfall metrics are re-exported: their home is hydroilqr.tasks.footfall
    "TROT_CRITERION", "TROT_DUTY_RANGE", "TROT_MARGIN", "TROT_MIN_DIAGONAL", "base_metrics",
    "body_clearance", "contact_point_velocity", "foot_contacts", "foot_forces", "foot_slip",
    "gait_metrics", "gait_summary", "longest_flight", "pair_correlations", "push_metrics",
    "roll_pitch", "stride_frequency", "trot_like",
]

FOOT_BODIES: dict[str, str] = {leg: f"shank_{leg}" for leg in LEGS}


def foot_forces(dynamics: DrakeDynamics, xs: np.ndarray, us: np.ndarray) -> np.ndarray:
    """(len(us), 4) vertical ground force (N) on each foot (fl, fr, hl, hr) at each step."""
    return footfall.foot_forces(dynamics, xs, us, list(FOOT_BODIES.values()))


def foot_contacts(dynamics: DrakeDynamics, xs: np.ndarray, us: np.ndarray,
                  threshold: float = 2.0) -> np.ndarray:
    """(len(us), 4) booleans: each foot carries more than ``threshold`` N at that step.

    A force threshold, not mere geometric overlap: a compliant ground reports a contact surface
    for a foot that only grazes it.
    """
    return foot_forces(dynamics, xs, us) > threshold


def foot_slip(dynamics: DrakeDynamics, xs: np.ndarray, contacts: np.ndarray,
              at: Literal["contact", "centre"] = "contact") -> dict[str, float]:
    """Mean horizontal speed (m/s) of each foot's contact point while it carries load.

    The contact point is the foot sphere's lowest point (centre - r z_W), the material point
    at the centre of a shallow contact patch: a foot that rolls without slipping has zero
    speed there although its centre moves (see :func:`contact_point_velocity`). 0 = no slip.

    Args:
        dynamics: The Mini Cheetah system. xs: (>= len(contacts), nx) states.
        contacts: (n, 4) booleans of :func:`foot_contacts` for the first n states.
        at: ``contact`` (the lowest point) or ``centre`` (the sphere centre, which overstates
            slip when the foot rolls).
    """
    check_choice("slip point", at, ("contact", "centre"))
    radius = FOOT_RADIUS if at == "contact" else 0.0
    plant = dynamics.plant
    context = plant.CreateDefaultContext()
    frames = [plant.GetFrameByName(frame) for frame in FOOT_FRAMES]
    speed = np.zeros(contacts.shape)
    for k in range(len(contacts)):
        plant.SetPositionsAndVelocities(context, xs[k])
        for j, frame in enumerate(frames):
            V = frame.CalcSpatialVelocityInWorld(context)
            v = contact_point_velocity(V.translational(), V.rotational(), radius)
            speed[k, j] = np.linalg.norm(v[:2])
    return {leg: float(speed[contacts[:, j], j].mean()) if contacts[:, j].any() else 0.0
            for j, leg in enumerate(LEGS)}


def body_clearance(dynamics: DrakeDynamics, xs: np.ndarray) -> float:
    """Lowest height (m) of the body box's corners above the ground's top (z = 0) over ``xs``.

    Positive: the compliant body box never reached the ground, so its modulus had no effect
    on the run.
    """
    plant, inspector = dynamics.plant, dynamics.scene_graph.model_inspector()
    body = plant.GetBodyByName(BASE_BODY)
    (geometry,) = plant.GetCollisionGeometriesForBody(body)
    half = np.array(inspector.GetShape(geometry).size()) / 2
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners_B = inspector.GetPoseInFrame(geometry).multiply((signs * half).T)  # (3, 8)
    context = plant.CreateDefaultContext()
    lowest = np.inf
    for x in xs:
        plant.SetPositionsAndVelocities(context, x)
        X_WB = plant.EvalBodyPoseInWorld(context, body)
        lowest = min(lowest, float(X_WB.multiply(corners_B)[2].min()))
    return lowest


def contact_point_velocity(v_center: np.ndarray, omega: np.ndarray,
                           radius: float) -> np.ndarray:
    """Velocity (..., 3) of a sphere's lowest point: v_C = v_centre + omega x (-r z_W).

    Args:
        v_center: (..., 3) world velocity of the sphere's centre, m/s.
        omega: (..., 3) world angular velocity of the sphere's body, rad/s.
        radius: Sphere radius r, m.
    """
    offset = np.array([0.0, 0.0, -radius])
    return np.asarray(v_center, float) + np.cross(np.asarray(omega, float), offset)


#: Velocity tracking tolerance: the mean forward velocity over the last second within this
#: fraction of v_des (issue 13).
VELOCITY_TOLERANCE = 0.15


def base_metrics(task: MiniCheetahTask, xs: np.ndarray, last_seconds: float = 1.0,
                 start_seconds: float = 0.5) -> dict:
    """Velocity tracking over the last ``last_seconds``, the start-up, height and uprightness.

    ``velocity_error_last_s`` is |mean forward velocity - v_des| / |v_des| (the absolute
    error if v_des = 0); ``velocity_tracked`` says it is within :data:`VELOCITY_TOLERANCE`.
    ``max_vertical_velocity_start`` is the largest upward base velocity (m/s) in the first
    ``start_seconds`` (a leap shows up there).
    """
    nq = task.dynamics.state_space.nq
    dt = task.params.time_step
    v_des = task.params.v_des
    tail = xs[-round(last_seconds / dt) - 1 :]
    mean_v = float(np.mean(tail[:, nq + 3]))
    error = abs(mean_v - v_des) / abs(v_des) if v_des != 0 else abs(mean_v)
    quat = xs[:, :4]
    # Body z axis in world: third column of R(q); its z component is 1 - 2 (qx^2 + qy^2).
    up = 1.0 - 2.0 * (quat[:, 1] ** 2 + quat[:, 2] ** 2)
    return {
        "mean_forward_velocity_last_s": mean_v,
        "v_des": v_des,
        "velocity_error_last_s": float(error),
        "velocity_tracked": bool(error <= VELOCITY_TOLERANCE),
        "distance": float(xs[-1, 4] - xs[0, 4]),
        "max_vertical_velocity_start": float(
            np.max(xs[: round(start_seconds / dt) + 1, nq + 5])),
        "min_base_height": float(np.min(xs[:, 6])),
        "min_body_up_z": float(np.min(up)),
        "upright": bool(np.min(up) > 0.7 and np.min(xs[:, 6]) > 0.12),
    }


#: After a push: the last ``PUSH_TAIL`` s are where the gait must have resumed, the lateral
#: velocity decayed below ``PUSH_LATERAL_DECAY`` of the push and the forward velocity be back
#: within :data:`VELOCITY_TOLERANCE` of v_des.
PUSH_TAIL = 0.3
PUSH_LATERAL_DECAY = 0.2
PUSH_CRITERION = (
    f"after the push the body stays upright (body z axis's world z > 0.7, base above 0.12 m); "
    f"over the last {PUSH_TAIL} s every foot is both loaded and unloaded, |mean lateral "
    f"velocity| <= {PUSH_LATERAL_DECAY} |push| and the mean forward velocity is within "
    f"{VELOCITY_TOLERANCE:.0%} of v_des"
)


def roll_pitch(quaternions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch (rad) of (n, 4) unit quaternions (w, x, y, z), z-y-x Euler angles."""
    w, x, y, z = np.asarray(quaternions, float).T
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    return roll, pitch


def push_metrics(task: MiniCheetahTask, xs: np.ndarray, contacts: np.ndarray, push_time: float,
                 push_lateral: float) -> dict:
    """Recovery from a sideways push of ``push_lateral`` m/s at ``push_time`` s.

    Args:
        task: The gait run's task. xs: (n + 1, nx) executed states at the knots.
        contacts: (n, 4) foot contacts (:func:`foot_contacts`).
        push_time: When the push acted, s. push_lateral: The lateral velocity it added, m/s.

    Returns:
        Peak roll/pitch (deg) and the lowest base height after the push, the peak and final
        (last :data:`PUSH_TAIL` s mean) lateral velocity, the final forward velocity, the gait
        metrics of the last :data:`PUSH_TAIL` s and the verdicts of :data:`PUSH_CRITERION`
        (``recovered`` is all of them).
    """
    dt = task.params.time_step
    nq = task.dynamics.state_space.nq
    k = min(round(push_time / dt), len(xs) - 1)
    tail = round(PUSH_TAIL / dt)
    if len(xs) - 1 - k < tail:
        raise InputError(f"a push at {push_time} s leaves less than {PUSH_TAIL} s of the run "
                         f"({(len(xs) - 1) * dt:g} s) to recover in")
    after = xs[k:]
    roll, pitch = roll_pitch(after[:, :4])
    up = 1.0 - 2.0 * (after[:, 1] ** 2 + after[:, 2] ** 2)
    upright = bool(np.min(up) > 0.7 and np.min(after[:, 6]) > 0.12)
    vy, vx = xs[:, nq + 4], xs[:, nq + 3]
    lateral_end = float(np.mean(vy[-tail - 1 :]))
    forward_end = float(np.mean(vx[-tail - 1 :]))
    v_des = task.params.v_des
    forward_error = abs(forward_end - v_des) / abs(v_des) if v_des != 0 else abs(forward_end)
    last = _contact_array(contacts)[-tail:]
    resumed = bool(np.all(last.any(axis=0) & ~last.all(axis=0)))
    decayed = bool(abs(lateral_end) <= PUSH_LATERAL_DECAY * abs(push_lateral))
    forward = bool(forward_error <= VELOCITY_TOLERANCE)
    tail_gait = gait_metrics(last, dt)
    return {
        "push_time": push_time, "push_lateral_velocity": push_lateral,
        "max_roll_deg_after_push": float(np.degrees(np.max(np.abs(roll)))),
        "max_pitch_deg_after_push": float(np.degrees(np.max(np.abs(pitch)))),
        "min_base_height_after_push": float(np.min(after[:, 6])),
        "peak_lateral_velocity_after_push": float(vy[k:][np.argmax(np.abs(vy[k:]))]),
        "lateral_velocity_end": lateral_end,
        "lateral_drift_after_push": float(xs[-1, 5] - xs[k, 5]),
        "forward_velocity_end": forward_end,
        "forward_error_end": float(forward_error),
        "correlation_diagonal_end": tail_gait["correlation_diagonal"],
        "correlation_lateral_end": tail_gait["correlation_lateral"],
        "correlation_front_back_end": tail_gait["correlation_front_back"],
        "duty_factor_end": tail_gait["duty_factor"],
        "upright_after_push": upright, "gait_resumed": resumed, "lateral_decayed": decayed,
        "forward_recovered": forward, "recovered": upright and resumed and decayed and forward,
        "push_criterion": PUSH_CRITERION,
    }


def gait_summary(task: MiniCheetahTask, xs: np.ndarray, us: np.ndarray,
                 start_seconds: float = 0.5) -> dict:
    """Everything ``mpc`` reports of a gait: base, footfall and slip metrics, the contacts."""
    dt = task.params.time_step
    contacts = foot_contacts(task.dynamics, xs, us)
    return {**base_metrics(task, xs, start_seconds=start_seconds),
            **gait_metrics(contacts, dt),
            "longest_flight_start_s": longest_flight(contacts[: round(start_seconds / dt)], dt),
            "foot_slip_speed": foot_slip(task.dynamics, xs, contacts),
            "foot_centre_speed": foot_slip(task.dynamics, xs, contacts, at="centre"),
            "body_clearance_min_m": body_clearance(task.dynamics, xs),
            "contacts": contacts.astype(int).tolist()}
