"""Your own robot from the command line: a URDF/SDF scene, a quadratic cost and a start state in a
TOML problem file (``hydroilqr solve model --spec problem.toml``).

The full format, with every key, type and default, is in ``docs/own_robot.md``. Contact is strict
hydroelastic (an unsupported pair is an error, never a silent point contact): geometries the model
files leave without hydroelastic properties get them from ``[contact]``.
``hydroilqr solve model --spec F --describe`` prints the state and input layout to fill the
arrays in. Paths are relative to the spec file::

    [model]
    files = ["arm.urdf"]                 # parsed in order into one plant (or package:// URLs)
    package_paths = { my_arm = "arm" }   # package:// names -> directories (or a list of dirs, or
                                         # { distribution = "pip-name", path = "sub/dir" })
    srdf = ["arm.srdf"]                  # optional: <disable_collisions> pairs never touch
    welds = [{ frame = "base_link" }]    # optional: frames welded to the world (xyz, rpy in m/rad)
    time_step = 0.01
    gravity = [0, 0, -9.81]
    ground = { shape = "box", z = 0.0, modulus = 5e6, dissipation = 0.0, mu_dynamic = 0.5,
               mu_static = 0.6 }
    [[model.bodies]]                     # extra primitives: no mass = welded, mass = free
    name = "box"
    shape = "box"                        # box (x, y, z) | sphere (r) | cylinder (r, length)
    size = [0.1, 0.1, 0.1]
    xyz = [0.5, 0, 0.05]
    mass = 0.5
    contact = { compliance = "compliant", modulus = 1e5 }
    [[model.actuators]]                  # joints the files leave unactuated (a glob: "*")
    joint = "shoulder"
    effort = 20.0                        # default: the file's <limit effort>

    [contact]                            # geometries of the files without hydroelastic tags
    compliance = "rigid"
    [[contact.bodies]]                   # in order, later entries win; globs match
    body = "finger"
    compliance = "compliant"
    modulus = 1e6                        # or contact = false; or shape/size: a primitive proxy
    [[contact.exclude]]
    bodies = ["finger", "palm"]          # no contact between any two of these

    [problem]
    horizon = 50                          # steps; N + 1 knots
    x0 = [...]                            # nx = nq + nv, Drake's order (quaternions w first)
    x_nom = [...]                         # default x0
    Q = [...]                             # ndx diagonal (or ndx x ndx); running terms times dt
    R = 0.01                              # scalar, nu diagonal or nu x nu; times dt
    Qf = [...]                            # ndx diagonal (or matrix)
    u_nom = "gravity"                     # optional: "zero" (default), "gravity" or nu values
    initial_guess = "gravity"             # "zero" (default), "gravity", nu values held, or N x nu
    torque_limits = true                  # the model's effort limits as input bounds

    [[cost.frame]]                        # optional, repeatable: task-space terms on a frame
    frame = "end_effector_link"           # a frame (or body) name; "model::frame" if ambiguous
    point = [0.0, 0.0, 0.1]               # P in the frame (m), default the frame's origin
    target = [0.5, 0.2, 0.4]              # p_WP's target (m), or N + 1 of them (knots 0..N)
    weight = 10.0                         # running 0.5 w |p_WP - target|^2, times dt (default 0)
    terminal_weight = 1000.0              # the same at knot N (default 0)
    rotation_target = [0.0, 3.1416, 0.0]  # 3 numbers: roll-pitch-yaw (rad); 4: quaternion wxyz
    rotation_weight = 0.0                 # running 0.5 w |log(R_target' R_WF)|^2, times dt
    terminal_rotation_weight = 10.0       # the same at knot N
    name = "tool"                         # label in results (default the frame name)

    [mpc]                                 # optional: hydroilqr mpc model (see spec.mpc)
    base_velocity = [0.3, 0, 0]

``gravity`` is the actuation that holds x0: gravity compensation (B' times the gravity torque)
for a fixed base, the static balance on the contacts at x0 for a floating base
(:func:`hydroilqr.model.statics.static_balance_input`).

:mod:`~hydroilqr.tasks.spec.parse` reads the file and checks its keys and values,
:mod:`~hydroilqr.tasks.spec.builder` turns ``[model]`` and ``[contact]`` into the plant,
:mod:`~hydroilqr.tasks.spec.actuators` adds actuators by name or glob,
:mod:`~hydroilqr.tasks.spec.problem` adds the costs, start and initial guess,
:mod:`~hydroilqr.tasks.spec.mpc` the receding-horizon windows of ``[mpc]``,
:mod:`~hydroilqr.tasks.spec.estimate` what ``--describe`` says an iteration will cost, and
:mod:`~hydroilqr.tasks.spec.example` is the CLI adapter.
"""

from hydroilqr.tasks.spec.builder import ModelFileBuilder, add_packages, builder_from_spec
from hydroilqr.tasks.spec.estimate import cost_estimate
from hydroilqr.tasks.spec.example import EXAMPLE, ModelFileExample
from hydroilqr.tasks.spec.mpc import MpcSpec, SpecWindows, mpc_from_spec
from hydroilqr.tasks.spec.parse import (
    ActuatorSpec,
    BodySpec,
    ContactSpec,
    GroundSpec,
    Weld,
    contact_from_spec,
    read_spec,
)
from hydroilqr.tasks.spec.problem import (
    add_frame_terms,
    describe,
    dynamics_from_spec,
    problem_from_spec,
    terminal_errors,
)

__all__ = [
    "EXAMPLE",
    "ActuatorSpec",
    "BodySpec",
    "ContactSpec",
    "GroundSpec",
    "ModelFileBuilder",
    "ModelFileExample",
    "MpcSpec",
    "SpecWindows",
    "Weld",
    "add_frame_terms",
    "add_packages",
    "builder_from_spec",
    "contact_from_spec",
    "cost_estimate",
    "describe",
    "dynamics_from_spec",
    "mpc_from_spec",
    "problem_from_spec",
    "read_spec",
    "terminal_errors",
]
