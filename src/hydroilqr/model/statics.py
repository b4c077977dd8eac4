"""Static balance of floating-base robots: the actuation that holds a configuration still.

With zero velocity and acceleration, Drake's equations of motion
``M(q) vdot + C(q, v) v = tau_g(q) + B u + sum_c J_c(q)^T f_c`` reduce to

    B u + J^T f = -tau_g(q),

where ``tau_g`` is ``plant.CalcGravityGeneralizedForces`` (the generalized force *exerted by*
gravity, so it appears with a minus sign on the side of the unknowns), ``B`` the actuation matrix
and ``J`` the stacked translational Jacobians of the contact points. The rows of a floating base
have no actuation, so they alone decide which contact forces are possible (the total force and
moment must cancel gravity's); the actuated rows then give the torques for those forces.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, JacobianWrtVariable
from pydrake.systems.framework import Context

from hydroilqr.core.errors import InputError, as_array

#: Relative residual of the balance above which the contacts are declared unable to hold the pose.
BALANCE_TOLERANCE = 1e-8


def gravity_compensation_input(plant: MultibodyPlant, x: np.ndarray) -> np.ndarray:
    """(nu,) actuation B' (-tau_g(q)) at state ``x``: the holding torque of a fixed-base arm
    (a floating base needs contact forces too, see :func:`holding_torques`)."""
    context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(context, x)
    tau = -plant.CalcGravityGeneralizedForces(context)
    return plant.MakeActuationMatrix().T @ tau


def _resolve_frames(plant: MultibodyPlant, frames: Sequence[Frame | str]) -> list[Frame]:
    resolved = []
    for frame in frames:
        if isinstance(frame, str):
            try:
                frame = plant.GetFrameByName(frame)
            except RuntimeError as exc:
                raise InputError(f"contact frame {frame!r} not found (or not unique)") from exc
        resolved.append(frame)
    return resolved


def holding_torques(
    plant: MultibodyPlant,
    context: Context,
    contact_frames: Sequence[Frame | str],
    contact_points: np.ndarray | Sequence[Sequence[float]] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Actuation and contact forces that hold the configuration in ``context`` static.

    The contact forces are the minimum-norm forces that balance gravity on the unactuated
    (floating-base) rows; the torques then follow exactly from the actuated rows. Minimum-norm
    forces share the load evenly between contacts, which is also roughly what compliant contact
    does when all contacts penetrate about equally, and they do not depend on how the actuators
    are scaled. (A least-squares fit over [u; f] with a small weight on u would pick another
    member of the same family of solutions, biased towards large forces that ease the joints.)
    The forces are not constrained to be unilateral or inside a friction cone: check the returned
    forces if the contacts are unusual. Only gravity is balanced; other force elements (springs)
    and the velocities in ``context`` are ignored.

    Args:
        plant: Finalized plant (double) with at least one floating base body.
        context: The plant's context holding the configuration q.
        contact_frames: Frames (or unique frame names) of the contacts, e.g. the feet.
        contact_points: Optional (n_contacts, 3) contact point positions, each expressed in its
            frame; default the frame origins.

    Returns:
        ``(u, f)``: actuation (num_actuators,) in actuator-index order, and contact forces
        (n_contacts, 3) applied to the robot at the contact points, expressed in the world frame.

    Raises:
        InputError: No floating base, no contact frames, bad ``contact_points``, or contacts that
            cannot balance gravity in this configuration (e.g. a single foot off the vertical
            through the centre of mass).
    """
    if not plant.GetFloatingBaseBodies():
        raise InputError("holding torques need a plant with a floating base")
    frames = _resolve_frames(plant, contact_frames)
    n_contacts = len(frames)
    if n_contacts == 0:
        raise InputError("holding torques need at least one contact frame")
    if contact_points is None:
        points = np.zeros((n_contacts, 3))
    else:
        points = as_array("contact_points", contact_points, (n_contacts, 3))

    world = plant.world_frame()
    J = np.vstack(
        [
            plant.CalcJacobianTranslationalVelocity(
                context, JacobianWrtVariable.kV, frame, point.reshape(3, 1), world, world
            )
            for frame, point in zip(frames, points, strict=True)
        ]
    )
    B = plant.MakeActuationMatrix()
    rhs = -plant.CalcGravityGeneralizedForces(context)
    unactuated = ~np.any(B != 0.0, axis=1)
    scale = max(1.0, float(np.linalg.norm(rhs)))

    JT_u, rhs_u = J.T[unactuated], rhs[unactuated]
    f = np.linalg.lstsq(JT_u, rhs_u, rcond=None)[0]
    residual = float(np.linalg.norm(JT_u @ f - rhs_u))
    if residual > BALANCE_TOLERANCE * scale:
        raise InputError(
            f"the {n_contacts} contact(s) cannot balance gravity here (residual {residual:.3g})"
        )

    B_a, rhs_a = B[~unactuated], rhs[~unactuated] - J.T[~unactuated] @ f
    u = np.linalg.lstsq(B_a, rhs_a, rcond=None)[0]
    residual = float(np.linalg.norm(B_a @ u - rhs_a))
    if residual > BALANCE_TOLERANCE * scale:
        raise InputError(f"the actuators cannot hold this configuration (residual {residual:.3g})")
    return u, f.reshape(n_contacts, 3)


def ground_contacts(dynamics, x: np.ndarray, touch: float = 1e-3
                    ) -> list[tuple[Frame, np.ndarray]]:
    """(body frame, contact point in it) of every moving body touching a static one at ``x``.

    A hydroelastic contact surface gives its centroid; a pair without one (touching, not
    pressed in) within ``touch`` m gives the moving geometry's closest point. Contacts between
    two moving bodies are left out (neither holds the other up).

    Args:
        dynamics: A :class:`~hydroilqr.model.dynamics.DrakeDynamics`.
        x: (nx,) state.
        touch: Largest gap (m) still counted as a contact.
    """
    plant, scene_graph = dynamics.plant, dynamics.scene_graph
    inspector = scene_graph.model_inspector()
    root = dynamics.diagram.CreateDefaultContext()
    context = plant.GetMyMutableContextFromRoot(root)
    plant.SetPositionsAndVelocities(context, x)

    def moving(geometry) -> Frame | None:
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(geometry))
        return None if body is None or body.index() == plant.world_body().index() or (
            plant.IsAnchored(body)) else body.body_frame()

    found: dict[str, tuple[Frame, np.ndarray]] = {}
    results = dynamics.contact_results(x, np.zeros(dynamics.nu))
    for i in range(results.num_hydroelastic_contacts()):
        surface = results.hydroelastic_contact_info(i).contact_surface()
        frames = [moving(g) for g in (surface.id_M(), surface.id_N())]
        if (frames[0] is None) == (frames[1] is None):
            continue
        frame = frames[0] or frames[1]
        X_WB = frame.CalcPoseInWorld(context)
        found.setdefault(f"{frame.name()}:{i}", (frame, X_WB.inverse() @ surface.centroid()))
    touched = {key.split(":")[0] for key in found}
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(root))
    for a, b in inspector.GetCollisionCandidates():
        frames = [moving(a), moving(b)]
        if (frames[0] is None) == (frames[1] is None):
            continue
        side = 0 if frames[0] is not None else 1
        if frames[side].name() in touched:
            continue
        try:
            pair = query.ComputeSignedDistancePairClosestPoints(a, b)
        except RuntimeError:
            continue  # a pair Drake has no distance for
        if pair.distance > touch:
            continue
        geometry, p_GC = (a, pair.p_ACa) if side == 0 else (b, pair.p_BCb)
        found[frames[side].name()] = (frames[side], inspector.GetPoseInFrame(geometry) @ p_GC)
    return list(found.values())


def static_balance_input(dynamics, x: np.ndarray) -> np.ndarray:
    """(nu,) actuation holding state ``x`` still: gravity compensation without a floating base;
    with one, :func:`holding_torques` with the contacts of :func:`ground_contacts` loaded.

    Raises:
        InputError: A floating base with no contact at ``x``, or contacts that cannot balance
            it.
    """
    plant = dynamics.plant
    if not plant.GetFloatingBaseBodies():
        return gravity_compensation_input(plant, x)
    contacts = ground_contacts(dynamics, x)
    if not contacts:
        raise InputError("'gravity' on a floating base balances it on its contacts, but nothing "
                         "touches the ground at x0: lower the base until the feet touch")
    context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(context, x)
    frames = [frame for frame, _ in contacts]
    points = np.array([point for _, point in contacts])
    try:
        u, _ = holding_torques(plant, context, frames, points)
    except InputError as exc:
        names = ", ".join(sorted({f.body().name() for f in frames}))
        raise InputError(f"'gravity' at x0: {exc} (contacts on {names})") from exc
    return u
