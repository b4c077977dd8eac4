"""Where the viewers' cameras stand: named views, framing the moving bodies, projection.

A :class:`CameraView` is a direction about the scene's centre (and optionally a distance);
:func:`_frame` puts the eye as close as it can with every moving geometry in the image, and
:func:`_following_frame` does so about the bodies' position at each knot, for snapshots of a
robot that travels. Drake's camera convention is used throughout (:func:`_look_at`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Role
from pydrake.math import RigidTransform, RotationMatrix

from hydroilqr.core.errors import InputError
from hydroilqr.viz.scene import _Scene

#: Vertical field of view of the snapshot camera, rad.
CAMERA_FOV_Y = np.deg2rad(45.0)
#: Vertical field of view of Meshcat's default camera, rad.
MESHCAT_FOV_Y = np.deg2rad(75.0)
#: Aspect ratio the HTML camera frames for (a 1280 x 800 window; narrower ones crop the sides).
HTML_ASPECT = 1.6
#: Fraction of the image height/width the framed scene may fill.
FRAME_FILL = 0.9
#: Named views: (azimuth, elevation) in degrees, the eye's direction from the scene's centre
#: (azimuth about +z from +x toward +y). ``side`` looks along +y at the x-z plane.
CAMERA_VIEWS = {
    "side": (-90.0, 8.0),
    "front": (0.0, 12.0),
    "top": (-90.0, 89.0),
    "iso": (-45.0, 18.0),
}


@dataclass(frozen=True)
class CameraView:
    """A camera direction about the scene's centre and, optionally, a distance.

    Attributes:
        azimuth: Degrees; the eye's direction from the target in the ground plane, from +x
            toward +y (-90: the eye on -y, looking along +y).
        elevation: Degrees above the ground plane, in (-90, 90).
        distance: Eye-target distance in m; None frames the scene's extent.
    """

    azimuth: float = CAMERA_VIEWS["iso"][0]
    elevation: float = CAMERA_VIEWS["iso"][1]
    distance: float | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.azimuth) and -90.0 < self.elevation < 90.0):
            raise InputError(f"camera elevation must be in (-90, 90) degrees, got {self.elevation}")
        if self.distance is not None and not (np.isfinite(self.distance) and self.distance > 0):
            raise InputError(f"camera distance must be a positive number of m, got {self.distance}")

    @classmethod
    def parse(cls, spec: str | CameraView) -> CameraView:
        """A view from a name (side, front, top, iso) or ``azimuth,elevation[,distance]``."""
        if isinstance(spec, CameraView):
            return spec
        if not isinstance(spec, str):
            raise InputError(f"camera must be a view name or 'azimuth,elevation[,distance]', "
                             f"got {spec!r}")
        text = spec.strip().lower()
        if text in CAMERA_VIEWS:
            return cls(*CAMERA_VIEWS[text])
        try:
            numbers = [float(t) for t in text.split(",")]
        except ValueError:
            numbers = []
        if len(numbers) not in (2, 3) or not all(np.isfinite(numbers)):
            raise InputError(f"camera must be one of {', '.join(CAMERA_VIEWS)} or "
                             f"'azimuth,elevation[,distance]' (degrees, m), got {spec!r}")
        return cls(*numbers)

    def direction(self) -> np.ndarray:
        """Unit vector from the target toward the eye."""
        az, el = np.deg2rad(self.azimuth), np.deg2rad(self.elevation)
        return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def _check_camera(camera) -> tuple[np.ndarray, np.ndarray]:
    try:
        eye, target = (np.asarray(p, dtype=float) for p in camera)
    except (TypeError, ValueError) as exc:
        raise InputError("camera must be (eye_xyz, target_xyz)") from exc
    if eye.shape != (3,) or target.shape != (3,):
        raise InputError("camera must be (eye_xyz, target_xyz), two 3-vectors")
    if not (np.all(np.isfinite(eye)) and np.all(np.isfinite(target))):
        raise InputError("camera eye and target must be finite")
    if np.linalg.norm(target - eye) < 1e-6:
        raise InputError("camera eye and target must differ")
    return eye, target


def _scene_spheres(scene: _Scene, xs: np.ndarray, max_knots: int = 60) -> np.ndarray:
    """(n, 4) bounding spheres (centre xyz, radius) of the moving geometry over ``xs``.

    The corners (radius 0) of the oriented bounding boxes of every drawn geometry not fixed
    to the world frame (bodies welded to the world, such as an
    arm's base, count: they are part of the robot) at up to ``max_knots`` knots spread over xs.
    """
    query = scene.query()
    inspector = query.inspector()
    world = scene.scene_graph.world_frame_id()
    geometries = []
    for geometry in inspector.GetAllGeometryIds(Role.kIllustration):
        if inspector.GetFrameId(geometry) == world:
            continue
        try:
            obb = inspector.GetObbInGeometryFrame(geometry)
        except RuntimeError:  # a mesh Drake cannot read (a visual DAE): its frame's origin
            geometries.append((geometry, np.zeros((3, 1))))
            continue
        if obb is not None:
            signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
            corners = obb.pose().multiply((signs * obb.half_width()).T)  # (3, 8) in G
            geometries.append((geometry, corners))
    knots = np.unique(np.linspace(0, len(xs) - 1, min(len(xs), max_knots)).round().astype(int))
    spheres = []
    for k in knots:
        scene.set_state(xs[k])
        query = scene.query()
        for geometry, corners in geometries:
            spheres.extend(query.GetPoseInWorld(geometry).multiply(corners).T)
    spheres = np.array(spheres) if spheres else np.zeros((1, 3))
    return np.column_stack([spheres, np.zeros(len(spheres))])


def _following_frame(scene: _Scene, xs: np.ndarray, knots: Sequence[int], view: CameraView,
                     aspect: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eye and target framing the moving bodies about their horizontal centre at any one of
    ``knots``, and per knot the (len(knots), 3) shift (x, y of that centre, z 0) to add to both.
    """
    per_knot = [_scene_spheres(scene, xs[k : k + 1]) for k in knots]
    shifts = np.zeros((len(per_knot), 3))
    for i, spheres in enumerate(per_knot):
        shifts[i, :2] = 0.5 * (spheres[:, :2].min(axis=0) + spheres[:, :2].max(axis=0))
    relative = np.vstack([spheres - np.append(shift, 0.0)
                          for spheres, shift in zip(per_knot, shifts, strict=True)])
    eye, target = _frame(relative, view, CAMERA_FOV_Y, aspect)
    return eye, target, shifts


def _frame(spheres: np.ndarray, view: CameraView, fov_y: float, aspect: float,
           extra_points: Sequence[Sequence[float]] = ()) -> tuple[np.ndarray, np.ndarray]:
    """Eye and target looking from ``view`` so that every sphere fits in the image.

    The target is the centre of the spheres' bounding box; the eye is as close as possible with
    each sphere inside the frustum shrunk to ``FRAME_FILL`` of the image height and width.
    """
    if len(extra_points):
        points = np.asarray(extra_points, dtype=float).reshape(-1, 3)
        spheres = np.vstack([spheres, np.column_stack([points, np.full(len(points), 0.02)])])
    centres, radii = spheres[:, :3], spheres[:, 3]
    target = 0.5 * ((centres - radii[:, None]).min(axis=0) + (centres + radii[:, None]).max(axis=0))
    back = view.direction()
    if view.distance is not None:
        return target + view.distance * back, target
    R = _look_at(target + back, target).rotation().matrix()  # columns: right, down, forward
    rel = (centres - target) @ R  # camera-frame offsets at unit distance along -back
    distance = 0.0
    for half_angle, axis in ((0.5 * fov_y, 1),
                             (np.arctan(aspect * np.tan(0.5 * fov_y)), 0)):
        tan = FRAME_FILL * np.tan(half_angle)
        # |offset| + r / cos(half angle) <= tan * depth, depth = distance + forward offset.
        need = (np.abs(rel[:, axis]) + radii / np.cos(half_angle)) / tan - rel[:, 2]
        distance = max(distance, float(need.max()))
    distance = max(distance, float((radii - rel[:, 2]).max()) + 0.05)
    return target + distance * back, target


def _look_at(eye: np.ndarray, target: np.ndarray) -> RigidTransform:
    """Pose of a Drake camera (looks along +z, image x right, y down) at ``eye``, z up."""
    forward = (target - eye) / np.linalg.norm(target - eye)
    up = np.array([0.0, 0.0, 1.0])
    if abs(forward @ up) > 0.999:  # looking straight up or down: any horizontal "up" works
        up = np.array([0.0, 1.0, 0.0])
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    return RigidTransform(RotationMatrix(np.column_stack([right, down, forward])), eye)


def _project(X_WC: RigidTransform, points_W: np.ndarray, width: int, height: int):
    """Pixel coordinates (n, 2) and depths (n,) of world points (3, n) in a snapshot camera."""
    p_C = X_WC.inverse().multiply(points_W)
    focal = 0.5 * height / np.tan(0.5 * CAMERA_FOV_Y)
    depth = p_C[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.column_stack([0.5 * width + focal * p_C[0] / depth,
                              0.5 * height + focal * p_C[1] / depth])
    return uv, depth
