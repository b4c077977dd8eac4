"""Discrete-time multibody dynamics x_{k+1} = f(x_k, u_k) from Drake, with hydroelastic contact.

A :class:`DrakeDynamics` owns a Drake diagram (MultibodyPlant + SceneGraph) built by a
user-supplied *builder*: a picklable callable ``builder(plant, scene_graph)`` that adds models,
geometry and welds to a not-yet-finalized plant. Because only the builder and the
:class:`DynamicsConfig` are needed to rebuild the system, a ``DrakeDynamics`` pickles as that pair
and another process can reconstruct an identical copy (pydrake objects themselves do not pickle).

State is x = [q; v] in Drake's order; input is the plant's actuation vector (one entry per joint
actuator, in actuator-index order).
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.systems.framework import DiagramBuilder

from hydroilqr.core.errors import (
    DynamicsError,
    InputError,
    as_vector,
    one_line,
)
from hydroilqr.core.state import TANGENT_IS_V, StateSpace
from hydroilqr.model.contact import check_hydroelastic, drake_failure
from hydroilqr.model.dynamics_config import (  # noqa: F401 (re-exported)
    CONTACT_APPROXIMATIONS,
    CONTACT_MODELS,
    MAX_TIME_STEP,
    ContactApproximation,
    ContactModel,
    DynamicsConfig,
)
from hydroilqr.model.recipes import register_system, system_from_recipe


def _first_bad(values: np.ndarray) -> str:
    index = int(np.flatnonzero(~np.isfinite(values))[0])
    return f"first at index {index}: {values[index]}"


def _finite_vector(kind: str, value, size: int) -> np.ndarray:
    """``value`` as a float vector (size,): InputError if not numeric or misshapen, DynamicsError
    if it holds NaN or inf (Drake would abort on it)."""
    try:
        value = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"the {kind} must be a numeric vector ({one_line(exc)})") from exc
    if value.shape != (size,):
        raise InputError(f"the {kind} must have shape ({size},), got {value.shape}")
    if not np.isfinite(value).all():
        raise DynamicsError(f"the {kind} has NaN or inf entries ({_first_bad(value)})")
    return value


@dataclass(frozen=True)
class PairDistance:
    """Signed distance between two collision geometries at one state.

    Attributes:
        body_a, body_b: Names of the bodies the geometries belong to; geometry on the world
            body is named ``world/<geometry name>`` (e.g. ``world/wall``).
        distance: Signed distance in m (negative: the geometries overlap).
        gradient: (ndx,) d distance / d dx, zero in the velocity part (None unless asked for).
    """

    body_a: str
    body_b: str
    distance: float
    gradient: np.ndarray | None = None


class SystemBuilder(Protocol):
    """Adds models to a plant. Must be picklable (a module-level function or dataclass)."""

    def __call__(self, plant: MultibodyPlant, scene_graph: SceneGraph) -> None:
        """Populates ``plant`` (not finalized) and registers its geometry with ``scene_graph``."""


def _state_space_of(plant: MultibodyPlant) -> StateSpace:
    quats, rots = [], []
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        if joint.num_positions() != joint.num_velocities():
            if joint.type_name() != "quaternion_floating":
                raise InputError(f"unsupported joint type {joint.type_name()!r} ({joint.name()})")
            quats.append(joint.position_start())
            rots.append(joint.velocity_start())
    order = np.argsort(quats)
    return StateSpace(
        plant.num_positions(),
        plant.num_velocities(),
        tuple(int(quats[i]) for i in order),
        tuple(int(rots[i]) for i in order),
    )


def build_plant(builder: SystemBuilder, config: DynamicsConfig, diagram_builder: DiagramBuilder,
                before_models=None) -> tuple[MultibodyPlant, SceneGraph]:
    """Adds a discrete plant for ``config`` to ``diagram_builder``, populated and finalized.

    Args:
        builder: Adds the models.
        config: Time step and contact settings.
        diagram_builder: Receives the plant and its SceneGraph.
        before_models: Optional ``f(plant, scene_graph)`` run before the builder (e.g. to add a
            renderer, which must exist before geometry is registered).

    Raises:
        InputError: The builder failed (e.g. a missing or unparsable model file), or, with
            strict hydroelastic contact, a geometry that can collide has no hydroelastic
            properties (named, with the fix).
    """
    plant_config = MultibodyPlantConfig(
        time_step=config.time_step,
        contact_model=config.contact_model,
        discrete_contact_approximation=config.contact_approximation,
        # With sampled output ports the discrete update cannot be evaluated on demand.
        use_sampled_output_ports=False,
    )
    plant, scene_graph = AddMultibodyPlant(plant_config, diagram_builder)
    if before_models is not None:
        before_models(plant, scene_graph)
    try:
        builder(plant, scene_graph)
    except InputError:
        raise
    except RuntimeError as exc:
        raise InputError(f"building the system failed: {one_line(exc)}") from exc
    if not plant.is_finalized():
        plant.Finalize()
    if config.contact_model == "hydroelastic":
        # Here, not at the first contact: a trajectory that never touches would "converge".
        check_hydroelastic(plant, scene_graph)
    return plant, scene_graph


def _lifting_effort_limits(builder: SystemBuilder, model_limits: list[float]) -> SystemBuilder:
    """``builder`` followed by lifting every actuator's effort limit (recorded in order)."""

    def build(plant: MultibodyPlant, scene_graph: SceneGraph) -> None:
        builder(plant, scene_graph)
        for index in plant.GetJointActuatorIndices():
            actuator = plant.get_joint_actuator(index)
            model_limits.append(actuator.effort_limit())
            # Before Finalize where the builder leaves it to us, so the autodiff copy made by
            # scalar conversion inherits the lifted limit too.
            actuator.set_effort_limit(np.inf)

    return build


class DrakeDynamics:
    """x_{k+1} = f(x_k, u_k) for a discrete MultibodyPlant, with derivatives.

    Args:
        builder: Picklable ``builder(plant, scene_graph)`` that populates the plant.
        config: Time step and contact settings.

    Attributes:
        plant: The finalized double-valued MultibodyPlant.
        diagram: The diagram holding ``plant`` and its SceneGraph.
        state_space: Sizes of x and dx and where the quaternions are.
        nu: Number of actuation inputs.
        u_lower, u_upper: Effort limits of the actuators in the model (-inf/inf where none),
            shape (nu,), also when ``config.effort_limits`` is False and the plant ignores them.
    """

    def __init__(self, builder: SystemBuilder, config: DynamicsConfig) -> None:
        if not callable(builder):
            raise InputError("builder must be callable as builder(plant, scene_graph)")
        if not isinstance(config, DynamicsConfig):
            raise InputError(f"config must be a DynamicsConfig, got {type(config).__name__}")
        self.builder = builder
        self.config = config
        diagram_builder = DiagramBuilder()
        model_limits: list[float] = []
        plant, scene_graph = build_plant(
            builder if config.effort_limits else _lifting_effort_limits(builder, model_limits),
            config, diagram_builder)
        if plant.num_actuated_dofs() == 0:
            raise InputError("the system has no actuated joints")
        self.diagram = diagram_builder.Build()
        self.plant = plant
        self.scene_graph = scene_graph
        self.state_space = _state_space_of(plant)
        self.nu = plant.num_actuated_dofs()
        self._context = self.diagram.CreateDefaultContext()
        self._plant_context = plant.GetMyMutableContextFromRoot(self._context)
        # Fix the input once and write through the handle: a second FixValue would leave the
        # first handle dangling.
        self._input = plant.get_actuation_input_port().FixValue(
            self._plant_context, np.zeros(self.nu)
        )
        self._ad = None  # autodiff copies, built on first use
        self._recipe: bytes | None = None
        lower, upper = np.full(self.nu, -np.inf), np.full(self.nu, np.inf)
        for i, index in enumerate(plant.GetJointActuatorIndices()):
            limit = (model_limits[i] if model_limits else
                     plant.get_joint_actuator(index).effort_limit())
            if np.isfinite(limit) and limit > 0:
                lower[i], upper[i] = -limit, limit
        self.u_lower, self.u_upper = lower, upper

    # -- pickling: rebuild from the recipe, never from Drake objects ---------------------------
    @property
    def recipe(self) -> bytes:
        """Pickled (class, builder, config): all another process needs to rebuild this system."""
        if self._recipe is None:
            try:
                self._recipe = pickle.dumps((type(self), self.builder, self.config))
            except Exception as exc:
                raise InputError(
                    f"builder {self.builder!r} is not picklable ({one_line(exc)}); "
                    "use a module-level function or dataclass"
                ) from exc
            register_system(self._recipe, self)
        return self._recipe

    def __reduce__(self):
        return (system_from_recipe, (self.recipe,))

    def with_config(self, **changes) -> DrakeDynamics:
        """A new system from the same builder with some :class:`DynamicsConfig` fields changed."""
        return DrakeDynamics(self.builder, replace(self.config, **changes))

    # -- sizes ---------------------------------------------------------------------------------
    @property
    def nx(self) -> int:
        """Size of x = [q; v]."""
        return self.state_space.nx

    @property
    def ndx(self) -> int:
        """Size of a tangent vector (2 nv)."""
        return self.state_space.ndx

    @property
    def time_step(self) -> float:
        """dt in seconds."""
        return self.config.time_step

    @property
    def plant_context(self):
        """The plant context used by :meth:`step` (its state is the last stepped x)."""
        return self._plant_context

    def default_state(self) -> np.ndarray:
        """The plant's default state [q; v] (unit quaternions, zero velocity unless set)."""
        context = self.plant.CreateDefaultContext()
        return self.plant.GetPositionsAndVelocities(context).copy()

    # -- stepping ------------------------------------------------------------------------------
    def checked(self, x, u) -> tuple[np.ndarray, np.ndarray]:
        """x and u as float vectors of sizes (nx,) and (nu,), finite, fit to hand to Drake.

        Drake aborts the interpreter (``SystemExit``, which ``except Exception`` does not catch)
        on a NaN state or a wrongly sized one, so nothing reaches it unchecked.

        Raises:
            InputError: Not numeric or of the wrong size.
            DynamicsError: NaN or inf in x or u (e.g. a diverged rollout).
        """
        return self._checked_state(x), _finite_vector("input", u, self.nu)

    def _checked_state(self, x) -> np.ndarray:
        """x as a finite float vector of size (nx,) (the state half of :meth:`checked`)."""
        return _finite_vector("state", x, self.nx)

    def set_state_and_input(self, x: np.ndarray, u: np.ndarray) -> None:
        """Writes x and u into the internal plant context (checked: see :meth:`checked`)."""
        x, u = _finite_vector("state", x, self.nx), _finite_vector("input", u, self.nu)
        self._write_state(x)
        # In place (cheaper than a new vector); GetMutableData() marks the input as changed.
        self._input.GetMutableData().get_mutable_value().SetFromVector(u)

    def _set_state(self, x: np.ndarray) -> None:
        """Writes x into the internal plant context (checked as in :meth:`checked`)."""
        self._write_state(self._checked_state(x))

    def _write_state(self, x: np.ndarray) -> None:
        # One call for the whole state: writing q and v separately (to keep q-only cache
        # entries such as contact geometry) measured slower, since the contact solve dominates.
        self.plant.SetPositionsAndVelocities(self._plant_context, x)

    def step_raw(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Drake's next state, quaternions as Drake returns them (not renormalized)."""
        self.set_state_and_input(x, u)
        try:
            x_next = self.plant.EvalUniquePeriodicDiscreteUpdate(self._plant_context).value()
        except RuntimeError as exc:
            raise DynamicsError(drake_failure(self.plant, self.scene_graph, exc)) from exc
        if not np.isfinite(x_next).all():  # overflow: the next step would abort in Drake
            raise DynamicsError("the step produced NaN or inf (inputs or state far too large)")
        return x_next.copy()  # a view of Drake's cache, which the next step overwrites

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x_{k+1} = f(x_k, u_k) with unit quaternions. Raises DynamicsError if Drake fails."""
        x_next = self.step_raw(x, u)
        # Unit quaternions, in place on the fresh copy: StateSpace.normalize would copy again
        # (and keep a near-unit one as it is, which a fresh step's need not be).
        for s in self.state_space.quaternion_starts:
            x_next[s : s + 4] /= np.linalg.norm(x_next[s : s + 4], axis=-1, keepdims=True)
        return x_next

    def rollout(self, x0, us, step=None) -> np.ndarray:
        """Open-loop simulation: states (N+1, nx) for inputs ``us`` (N, nu).

        ``step(x, u)`` replaces :meth:`step` (e.g. one that takes steps remembered from an
        earlier rollout: :class:`~hydroilqr.derivatives.reuse.KnownSteps`)."""
        x0 = as_vector("x0", x0, self.nx)
        us = np.asarray(us, dtype=float)
        if us.ndim != 2 or us.shape[1] != self.nu:
            raise InputError(f"inputs must have shape (N, {self.nu}), got {us.shape}")
        step = self.step if step is None else step
        xs = np.empty((us.shape[0] + 1, self.nx))
        xs[0] = self.state_space.normalize(x0)
        for k, u in enumerate(us):
            xs[k + 1] = step(xs[k], u)
        return xs

    def step_autodiff(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Drake's raw next state and its gradient with respect to (dx, u), by autodiff.

        Returns:
            x_next_raw: (nx,) next state, quaternions not renormalized.
            gradient: (nx, ndx + nu) derivative of x_next_raw with respect to the tangent
                perturbation dx of x and to u.
        """
        if self._ad is None:
            diagram_ad = self.diagram.ToAutoDiffXd()
            plant_ad = diagram_ad.GetSubsystemByName(self.plant.get_name())
            context_ad = diagram_ad.CreateDefaultContext()
            plant_context_ad = plant_ad.GetMyMutableContextFromRoot(context_ad)
            fixed = plant_ad.get_actuation_input_port().FixValue(
                plant_context_ad, InitializeAutoDiff(np.zeros(self.nu))
            )
            self._ad = (diagram_ad, plant_ad, context_ad, plant_context_ad, fixed)
        _, plant_ad, _, plant_context_ad, fixed = self._ad
        x, u = self.checked(x, u)
        ndx, nu = self.ndx, self.nu
        if self.state_space.is_euclidean:
            seeded = InitializeAutoDiff(np.concatenate([x, u]))[:, 0]
            x_ad, u_ad = seeded[: self.nx], seeded[self.nx :]
        else:
            grad_x = np.zeros((self.nx, ndx + nu))
            grad_x[:, :ndx] = self.state_space.tangent_basis(x)
            grad_u = np.zeros((nu, ndx + nu))
            grad_u[:, ndx:] = np.eye(nu)
            x_ad = InitializeAutoDiff(x.reshape(-1, 1), grad_x)[:, 0]
            u_ad = InitializeAutoDiff(u.reshape(-1, 1), grad_u)[:, 0]
        plant_ad.SetPositionsAndVelocities(plant_context_ad, x_ad)
        fixed.GetMutableData().set_value(u_ad)
        try:
            out = plant_ad.EvalUniquePeriodicDiscreteUpdate(plant_context_ad).value()
        except RuntimeError as exc:
            raise DynamicsError(drake_failure(self.plant, self.scene_graph, exc)) from exc
        value = ExtractValue(out)[:, 0]
        if not np.isfinite(value).all():
            raise DynamicsError("the step produced NaN or inf (inputs or state far too large)")
        gradient = ExtractGradient(out)
        if gradient.shape[1] != ndx + nu:  # a constant output carries no derivatives
            gradient = np.zeros((self.nx, ndx + nu))
        return value, gradient

    # -- contact -------------------------------------------------------------------------------
    def contact_results(self, x: np.ndarray, u: np.ndarray):
        """Drake ContactResults of the step taken from (x, u)."""
        self.set_state_and_input(x, u)
        try:
            return self.plant.get_contact_results_output_port().Eval(self._plant_context)
        except RuntimeError as exc:
            raise DynamicsError(drake_failure(self.plant, self.scene_graph, exc)) from exc

    def contact_pairs(self, x: np.ndarray, u: np.ndarray) -> list[tuple[str, str, int]]:
        """(body, body, number of contact-surface faces) for each hydroelastic contact of a step."""
        return [(a, b, faces) for a, b, faces, _ in self.contact_forces(x, u)]

    def contact_forces(self, x: np.ndarray, u: np.ndarray
                       ) -> list[tuple[str, str, int, np.ndarray]]:
        """(body, body, faces, force (3,) in world) for each hydroelastic contact of a step."""
        results = self.contact_results(x, u)
        inspector = self.scene_graph.model_inspector()
        out = []
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            names = [
                self.plant.GetBodyFromFrameId(inspector.GetFrameId(gid)).name()
                for gid in (surface.id_M(), surface.id_N())
            ]
            force = np.array(info.F_Ac_W().translational())
            out.append((names[0], names[1], surface.num_faces(), force))
        return out

    # -- distances -----------------------------------------------------------------------------
    def _geometry_body_name(self, inspector, geometry_id) -> str:
        body = self.plant.GetBodyFromFrameId(inspector.GetFrameId(geometry_id))
        if body.index() == self.plant.world_body().index():
            return f"world/{inspector.GetName(geometry_id)}"
        return body.name()

    def signed_distances(self, x: np.ndarray, gradients: bool = False) -> list[PairDistance]:
        """Signed distance of every geometry pair that can collide, at state ``x`` (nx,).

        Pairs whose distance Drake cannot compute (e.g. half space vs box) are left out.
        ``gradients`` adds d distance / d dx from the closest points' translational Jacobians
        along the contact normal, in the tangent coordinates of :mod:`hydroilqr.core.state`:
        Drake's v where v is the tangent dq (:data:`TANGENT_IS_V`), else q-dot times the
        tangent basis (roll-pitch-yaw floating and ball joints, whose v is an angular velocity).
        """
        from pydrake.multibody.tree import JacobianWrtVariable

        x = as_vector("x", x, self.nx)
        simple = all(self.plant.get_joint(i).type_name() in TANGENT_IS_V
                     for i in self.plant.GetJointIndices())
        wrt = JacobianWrtVariable.kV if simple else JacobianWrtVariable.kQDot
        self._set_state(x)
        sg_context = self.scene_graph.GetMyContextFromRoot(self._context)
        query = self.scene_graph.get_query_output_port().Eval(sg_context)
        inspector = query.inspector()
        world = self.plant.world_frame()
        out = []
        for a, b in inspector.GetCollisionCandidates():
            try:
                pair = query.ComputeSignedDistancePairClosestPoints(a, b)
            except RuntimeError:
                continue  # a pair Drake has no distance for
            gradient = None
            if gradients:
                jacobians = []
                for gid, p_GC in ((a, pair.p_ACa), (b, pair.p_BCb)):
                    frame = self.plant.GetBodyFromFrameId(inspector.GetFrameId(gid)).body_frame()
                    p_FC = inspector.GetPoseInFrame(gid) @ p_GC
                    jacobians.append(self.plant.CalcJacobianTranslationalVelocity(
                        self._plant_context, wrt, frame, p_FC, world, world))
                # nhat_BA_W points from B to A: moving A's point along it grows the distance.
                row = pair.nhat_BA_W @ (jacobians[0] - jacobians[1])
                nq, nv = self.state_space.nq, self.state_space.nv
                gradient = np.zeros(self.ndx)
                gradient[:nv] = row if simple else row @ self.state_space.tangent_basis(x)[:nq, :nv]
            out.append(PairDistance(self._geometry_body_name(inspector, a),
                                    self._geometry_body_name(inspector, b),
                                    float(pair.distance), gradient))
        return out

    def describe(self) -> dict:
        """JSON-serializable summary for result metadata."""
        return {
            "builder": repr(self.builder),
            "time_step": self.config.time_step,
            "contact_approximation": self.config.contact_approximation,
            "contact_model": self.config.contact_model,
            "effort_limits": self.config.effort_limits,
            "state_space": self.state_space.to_dict(),
            "nu": self.nu,
            "position_names": list(self.plant.GetPositionNames(add_model_instance_prefix=False)),
            "velocity_names": list(self.plant.GetVelocityNames(add_model_instance_prefix=False)),
            "actuator_names": list(self.plant.GetActuatorNames(add_model_instance_prefix=False)),
        }
