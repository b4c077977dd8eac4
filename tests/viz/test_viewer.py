"""Viewers: offline HTML with animated contact surfaces, live playback, PNG snapshots."""

from __future__ import annotations

import base64
import io
import os
import re
import struct

import matplotlib.image
import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams, kHasRenderEngineVtk

from hydroilqr.core.errors import InputError
from hydroilqr.tasks.cart_pole_wall import make_problem
from hydroilqr.viz import snapshots
from hydroilqr.viz.camera import (
    CAMERA_FOV_Y,
    FRAME_FILL,
    HTML_ASPECT,
    MESHCAT_FOV_Y,
    CameraView,
    _following_frame,
    _frame,
    _look_at,
    _project,
    _scene_spheres,
)
from hydroilqr.viz.contact_surfaces import (
    PRESSURE_COLORMAP,
    PRESSURE_STEP,
    _contact_meshes,
    _ContactMesh,
    _srgb_to_linear,
    pressure_colours,
    pressure_peak,
    refine_for_colour,
)
from hydroilqr.viz.html_page import record_html
from hydroilqr.viz.live import play_live
from hydroilqr.viz.scene import SKY_RGB, _build_scene
from hydroilqr.viz.snapshots import snapshot_images, snapshot_pngs

STEPS = 40  # the falling pole touches the wall at knots 29-35


@pytest.fixture(scope="module")
def cart_pole():
    """The cart-pole falling against the wall under zero input: (dynamics, xs, us)."""
    problem = make_problem()
    us = np.zeros((STEPS, problem.nu))
    return problem.dynamics, problem.dynamics.rollout(problem.x0, us), us


@pytest.fixture(scope="module")
def touching_html(cart_pole):
    dynamics, xs, _ = cart_pole
    return record_html(dynamics, xs, dynamics.time_step, title="pole <wall>")


def plant_contact_knots(dynamics, xs, us) -> list[int]:
    """Knots whose step the plant itself resolves with hydroelastic contact."""
    return [k for k in range(len(us)) if dynamics.contact_pairs(xs[k], us[k])]


# -- reading the page: Meshcat embeds each scene command as base64 msgpack ------------------------
def commands(page: str) -> list[dict]:
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", page)
    assert blobs, "no embedded Meshcat commands"
    return [_unpack(base64.b64decode(blob), 0)[0] for blob in blobs]


def _unpack(b: bytes, i: int):
    """Just enough of msgpack to read Meshcat's commands (binary payloads are left opaque)."""
    t = b[i]
    if t <= 0x7F or t >= 0xE0:
        return (t if t <= 0x7F else t - 0x100), i + 1
    if 0x80 <= t <= 0x9F:
        return _items(b, i + 1, t & 0x0F, t <= 0x8F)
    if 0xA0 <= t <= 0xBF:
        return b[i + 1 : i + 1 + (t & 0x1F)].decode(), i + 1 + (t & 0x1F)
    if t in (0xC0, 0xC2, 0xC3):
        return {0xC0: None, 0xC2: False, 0xC3: True}[t], i + 1
    fixed = {0xCA: ">f", 0xCB: ">d", 0xCC: ">B", 0xCD: ">H", 0xCE: ">I", 0xCF: ">Q"}
    fixed |= {0xD0: ">b", 0xD1: ">h", 0xD2: ">i", 0xD3: ">q"}
    if t in fixed:
        size = struct.calcsize(fixed[t])
        return struct.unpack(fixed[t], b[i + 1 : i + 1 + size])[0], i + 1 + size
    if 0xD4 <= t <= 0xD8:  # fixext
        return None, i + 2 + (1 << (t - 0xD4))
    sized = {0xC4: 1, 0xC5: 2, 0xC6: 4, 0xC7: 1, 0xC8: 2, 0xC9: 4, 0xD9: 1, 0xDA: 2, 0xDB: 4}
    if t in sized:
        s = sized[t]
        n = int.from_bytes(b[i + 1 : i + 1 + s], "big")
        start = i + 1 + s + (1 if 0xC7 <= t <= 0xC9 else 0)
        raw = b[start : start + n]
        return (raw.decode() if t >= 0xD9 else raw), start + n
    if t in (0xDC, 0xDD, 0xDE, 0xDF):
        s = 2 if t in (0xDC, 0xDE) else 4
        return _items(b, i + 1 + s, int.from_bytes(b[i + 1 : i + 1 + s], "big"), t >= 0xDE)
    raise ValueError(f"unexpected msgpack byte {t:#x}")


def _items(b: bytes, i: int, n: int, is_map: bool):
    out: dict | list = {} if is_map else []
    for _ in range(n):
        if is_map:
            key, i = _unpack(b, i)
            out[key], i = _unpack(b, i)
        else:
            value, i = _unpack(b, i)
            out.append(value)
    return out, i


def contact_objects(cmds: list[dict]) -> dict[int, dict]:
    return {
        int(c["path"].rsplit("/k", 1)[1]): c
        for c in cmds
        if c["type"] == "set_object" and c["path"].startswith("/drake/contact/")
    }


def visibility_tracks(cmds: list[dict]) -> dict[int, list[tuple[int, bool]]]:
    (animation,) = [c for c in cmds if c["type"] == "set_animation"]
    tracks = {}
    for entry in animation["animations"]:
        if entry["path"].startswith("/drake/contact/k"):
            (track,) = entry["clip"]["tracks"]
            assert track["name"] == ".visible"
            key = int(entry["path"].rsplit("/k", 1)[1])
            tracks[key] = [(int(kf["time"]), kf["value"]) for kf in track["keys"]]
    return tracks


# -- record_html --------------------------------------------------------------------------------
def test_html_draws_each_contact_knot_and_shows_it_only_on_its_frame(cart_pole, touching_html):
    dynamics, xs, us = cart_pole
    cmds = commands(touching_html)
    drawn = sorted(contact_objects(cmds))
    expected = plant_contact_knots(dynamics, xs, us)
    assert expected, "the test trajectory must touch the wall"
    assert drawn == expected
    (animation,) = [c for c in cmds if c["type"] == "set_animation"]
    fps = animation["animations"][0]["clip"]["fps"]
    assert fps == pytest.approx(1.0 / dynamics.time_step)  # one frame per knot
    # The bodies are animated at every knot ...
    body_tracks = [a for a in animation["animations"] if "/visualizer/" in a["path"]]
    assert body_tracks
    times = {int(kf["time"]) for kf in body_tracks[0]["clip"]["tracks"][0]["keys"]}
    assert times == set(range(len(xs)))
    # ... and knot k's surface is on exactly from frame k to frame k + 1.
    tracks = visibility_tracks(cmds)
    assert sorted(tracks) == drawn
    for k in drawn:
        assert tracks[k] == [(0, False), (k, True), (k + 1, False)]
    types = [c["type"] for c in cmds]
    # The animation comes after every object it animates (the camera may follow it).
    assert types.index("set_animation") > max(i for i, t in enumerate(types) if t == "set_object")


def test_html_still_scene_shows_the_last_knots_surface(cart_pole):
    dynamics, xs, us = cart_pole
    last = plant_contact_knots(dynamics, xs, us)[1]
    cmds = commands(record_html(dynamics, xs[: last + 1], dynamics.time_step))
    visible = {
        c["path"]: c["value"]
        for c in cmds
        if c["type"] == "set_property" and c["property"] == "visible" and "/contact/" in c["path"]
    }
    assert visible.pop(f"/drake/contact/k{last}") is True
    assert visible and not any(visible.values())
    assert visibility_tracks(cmds)[last] == [(0, False), (last, True)]


def test_html_colours_contact_by_pressure(touching_html):
    cmds = commands(touching_html)
    objects = contact_objects(cmds)
    colours = []
    for cmd in objects.values():
        attrs = cmd["object"]["geometries"][0]["data"]["attributes"]
        colours.append(np.frombuffer(attrs["color"]["array"], dtype=np.float32).reshape(-1, 3))
    colours = np.vstack(colours)
    # A colormap, not a flat colour: the pressure varies over each surface and the trajectory.
    assert len(np.unique(colours.round(3), axis=0)) > 5


def test_html_is_offline(touching_html):
    page = touching_html
    for tag in re.findall(r"<(?:script|link|img|iframe)\b[^>]*>", page, flags=re.IGNORECASE):
        assert not re.search(r"(?:src|href)\s*=", tag, flags=re.IGNORECASE), tag
    assert not re.search(r"""url\(\s*['"]?https?:""", page)
    assert not re.search(r"""\bimport\s[^;]*?from\s*['"]https?:""", page)
    fetched = re.findall(r"""fetch\(\s*['"]([a-z]+):""", page)
    assert fetched and set(fetched) == {"data"}
    assert "<title>pole &lt;wall&gt;</title>" in page


def test_html_without_contact_has_no_surfaces(cart_pole):
    dynamics, xs, us = cart_pole
    first = plant_contact_knots(dynamics, xs, us)[0]
    page = record_html(dynamics, xs[:first], dynamics.time_step)
    cmds = commands(page)
    assert not contact_objects(cmds)
    assert not visibility_tracks(cmds)
    assert b"/drake/contact" not in b"".join(
        base64.b64decode(b) for b in re.findall(r"base64,([A-Za-z0-9+/=]+)", page)
    )
    # Switching contact off on a touching trajectory draws nothing either.
    hidden = commands(record_html(dynamics, xs, dynamics.time_step, show_contact=False))
    assert not contact_objects(hidden)


# -- play_live ----------------------------------------------------------------------------------
def test_play_live_draws_into_the_given_meshcat(cart_pole):
    dynamics, xs, us = cart_pole
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    url = play_live(dynamics, xs, dynamics.time_step, meshcat=meshcat, realtime_rate=50.0)
    assert url == meshcat.web_url()
    first = plant_contact_knots(dynamics, xs, us)[0]
    assert meshcat.HasPath(f"contact/k{first}")
    assert not meshcat.HasPath("contact/k0")
    assert meshcat.HasPath("visualizer")


# -- snapshot_pngs ------------------------------------------------------------------------------
def png_size(png: bytes) -> tuple[int, int]:
    width, height = struct.unpack(">II", png[16:24])
    return width, height


@pytest.mark.skipif(not kHasRenderEngineVtk, reason="Drake built without VTK")
def test_snapshots_are_pngs_of_the_knots(cart_pole):
    dynamics, xs, _ = cart_pole
    pngs = snapshot_pngs(dynamics, xs, [0, 32], width=160, height=120)
    assert len(pngs) == 2
    images = []
    for png in pngs:
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        assert png_size(png) == (160, 120)
        image = matplotlib.image.imread(io.BytesIO(png))
        assert image.shape[:2] == (120, 160)
        assert image.std() > 0.05  # not a blank frame
        images.append(image)
    # The pole has swung into the wall between the two knots.
    assert np.mean(np.abs(images[0] - images[1]) > 0.05) > 0.002
    moved = snapshot_pngs(
        dynamics, xs, [0], width=160, height=120, camera=((0.0, -3.0, 0.5), (0.0, 0.0, 0.0))
    )[0]
    assert np.abs(matplotlib.image.imread(io.BytesIO(moved)) - images[0]).max() > 0.1


def test_snapshots_report_missing_vtk(cart_pole, monkeypatch):
    dynamics, xs, _ = cart_pole
    monkeypatch.setattr(snapshots, "kHasRenderEngineVtk", False)
    with pytest.raises(InputError, match="VTK"):
        snapshot_pngs(dynamics, xs, [0])


# -- bad input ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "call",
    [
        lambda d, xs: record_html(d, xs, 0.01),
        lambda d, xs: play_live(d, xs, 0.01, realtime_rate=1e6),
        lambda d, xs: snapshot_pngs(d, xs, [0]),
    ],
    ids=["record_html", "play_live", "snapshot_pngs"],
)
def test_bad_trajectories_are_input_errors(cart_pole, call):
    dynamics, xs, _ = cart_pole
    with pytest.raises(InputError, match="shape"):
        call(dynamics, xs[:, :3])
    with pytest.raises(InputError, match="shape"):
        call(dynamics, xs[0])
    nan = xs.copy()
    nan[5, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        call(dynamics, nan)
    with pytest.raises(InputError, match="DrakeDynamics"):
        call(object(), xs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"knots": [0, STEPS + 1]}, "out of range"),
        ({"knots": [-1]}, "out of range"),
        ({"knots": [1.5]}, "integers"),
        ({"knots": 3}, "sequence"),
        ({"knots": [0], "width": 0}, "width"),
        ({"knots": [0], "camera": ((1, 1, 1), (1, 1, 1))}, "differ"),
        ({"knots": [0], "camera": ((1, 1), (0, 0, 0))}, "3-vectors"),
    ],
)
def test_bad_snapshot_arguments_are_input_errors(cart_pole, kwargs, message):
    dynamics, xs, _ = cart_pole
    with pytest.raises(InputError, match=message):
        snapshot_pngs(dynamics, xs, **kwargs)


def test_bad_playback_arguments_are_input_errors(cart_pole):
    dynamics, xs, _ = cart_pole
    with pytest.raises(InputError, match="time_step"):
        record_html(dynamics, xs, 0.0)
    with pytest.raises(InputError, match="time_step"):
        play_live(dynamics, xs, float("nan"))
    with pytest.raises(InputError, match="realtime_rate"):
        play_live(dynamics, xs, dynamics.time_step, realtime_rate=-1.0)
    with pytest.raises(InputError, match="loops"):
        play_live(dynamics, xs, dynamics.time_step, loops=0)


# -- true colours, colour bar, target, camera (issue 14) ------------------------------------------
def contact_properties(cmds: list[dict], key: int) -> dict[str, object]:
    return {c["property"]: c["value"] for c in cmds
            if c["type"] == "set_property" and c["path"] == f"/drake/contact/k{key}/<object>"}


def test_html_contact_is_unlit_in_the_colormaps_colours(cart_pole, touching_html):
    dynamics, xs, _ = cart_pole
    cmds = commands(touching_html)
    objects = contact_objects(cmds)
    k = min(objects)
    (material,) = objects[k]["object"]["materials"]
    # Unlit and not tone-mapped: the screen shows the colours given, not lit or remapped ones.
    assert material["type"] == "MeshBasicMaterial" and material["vertexColors"]
    props = contact_properties(cmds, k)
    assert props["color"] == [1.0, 1.0, 1.0, 1.0]  # Drake's grey tint removed
    assert props["material.toneMapped"] is False and props["material.depthTest"] is False
    # Drawn in the transparent pass after the (translucent) bodies.
    assert props["material.transparent"] is True and props["renderOrder"] > 0
    # The vertex colours are the colormap's at the vertex pressures (linear, as three.js reads
    # them), on a scale whose top is the trajectory's peak.
    scene = _build_scene(dynamics)
    meshes = _contact_meshes(scene, xs)
    peak = pressure_peak(meshes)
    attrs = objects[k]["object"]["geometries"][0]["data"]["attributes"]
    colours = np.frombuffer(attrs["color"]["array"], dtype=np.float32).reshape(-1, 3)
    fine = refine_for_colour(meshes[k], peak)
    expected = _srgb_to_linear(pressure_colours(fine.pressure, peak))
    np.testing.assert_allclose(colours, expected, atol=1e-6)


def triangle_areas(mesh) -> np.ndarray:
    a, b, c = (mesh.vertices.T[mesh.faces.T][:, i] for i in range(3))
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def test_contact_meshes_are_refined_until_colours_lie_on_the_colormap(cart_pole):
    dynamics, xs, us = cart_pole
    meshes = _contact_meshes(_build_scene(dynamics), xs)
    peak = pressure_peak(meshes)
    mesh = meshes[max(plant_contact_knots(dynamics, xs, us))]
    fine = refine_for_colour(mesh, peak)
    assert fine.faces.shape[1] > 4 * mesh.faces.shape[1]  # it needed splitting
    # The same surface (area) and pressure range, with small steps across every edge.
    assert triangle_areas(fine).sum() == pytest.approx(triangle_areas(mesh).sum(), rel=1e-9)
    assert fine.pressure.min() >= mesh.pressure.min() - 1e-9
    assert fine.pressure.max() <= mesh.pressure.max() + 1e-9
    p = fine.pressure[fine.faces.T]
    assert np.max(np.abs(p - np.roll(p, 1, axis=1))) <= PRESSURE_STEP * peak * 1.001
    # A flat field needs no splitting.
    flat = _ContactMesh(mesh.vertices, mesh.faces, np.full_like(mesh.pressure, 5.0))
    assert refine_for_colour(flat, peak) is flat


def test_html_shows_a_pressure_colour_bar_and_the_target(cart_pole):
    dynamics, xs, _ = cart_pole
    page = record_html(dynamics, xs, dynamics.time_step, target=(-0.4, 0.0, 0.3))
    assert 'id="hydroilqr-colorbar"' in page and "[kPa]" in page
    cmds = commands(page)
    marker = [c for c in cmds
              if c["type"] == "set_object" and c["path"].startswith("/drake/target")]
    assert len(marker) == 4  # a ball and a three-axis cross
    (pose,) = [c for c in cmds if c["type"] == "set_transform" and c["path"] == "/drake/target"]
    assert np.allclose(pose["matrix"][12:15], (-0.4, 0.0, 0.3))
    # No contact, no colour bar; no target, no marker.
    first = plant_contact_knots(*cart_pole)[0]
    free = record_html(dynamics, xs[:first], dynamics.time_step)
    assert "hydroilqr-colorbar" not in free
    assert not any(c["path"].startswith("/drake/target") for c in commands(free)
                   if c["type"] == "set_object")


def camera_pose(page: str) -> tuple[np.ndarray, np.ndarray]:
    """(eye, target) in Drake's world frame from the page's camera commands."""
    cmds = commands(page)
    (position,) = [c["value"] for c in cmds if c["type"] == "set_property"
                   and c["path"] == "/Cameras/default/rotated/<object>"
                   and c["property"] == "position"]
    (target,) = [c["value"] for c in cmds if c["type"] == "set_target"]
    # three.js is y-up: (x, y, z)_three = (x, z, -y)_world.
    return (np.array([position[0], -position[2], position[1]]),
            np.array([target[0], -target[2], target[1]]))


def test_html_camera_frames_the_scene_from_the_chosen_side(cart_pole):
    dynamics, xs, _ = cart_pole
    side = record_html(dynamics, xs, dynamics.time_step, camera="side")
    eye, target = camera_pose(side)
    direction = (eye - target) / np.linalg.norm(eye - target)
    np.testing.assert_allclose(direction, CameraView.parse("side").direction(), atol=1e-6)
    # Framed: every corner of the moving geometry lies inside the (shrunk) field of view.
    scene = _build_scene(dynamics)
    corners = _scene_spheres(scene, xs)[:, :3]
    R = _look_at(eye, target).rotation().matrix()
    p_C = (corners - eye) @ R
    assert np.all(p_C[:, 2] > 0)
    tan_y = np.tan(0.5 * MESHCAT_FOV_Y)
    assert np.max(np.abs(p_C[:, 1] / p_C[:, 2])) <= FRAME_FILL * tan_y + 1e-9
    assert np.max(np.abs(p_C[:, 0] / p_C[:, 2])) <= FRAME_FILL * tan_y * HTML_ASPECT
    # ... and tightly: some corner reaches the frame's edge.
    extent = max(np.max(np.abs(p_C[:, 1] / p_C[:, 2])) / tan_y,
                 np.max(np.abs(p_C[:, 0] / p_C[:, 2])) / (tan_y * HTML_ASPECT))
    assert extent > 0.8 * FRAME_FILL
    top = record_html(dynamics, xs, dynamics.time_step, camera="0,60,5")
    eye, target = camera_pose(top)
    assert np.linalg.norm(eye - target) == pytest.approx(5.0)
    assert (eye - target)[2] == pytest.approx(5.0 * np.sin(np.deg2rad(60.0)))


@pytest.mark.parametrize("spec", ["diagonal", "10", "1,2,3,4", "0,90", "0,10,-1", "a,b"])
def test_bad_camera_views_are_input_errors(spec):
    with pytest.raises(InputError, match="camera"):
        CameraView.parse(spec)


def test_free_spheres_carry_rings(kinova_still):
    dynamics, xs = kinova_still
    cmds = commands(record_html(dynamics, xs, dynamics.time_step))
    rings = [c["path"] for c in cmds if c["type"] == "set_object" and "_ring" in c["path"]]
    assert len(rings) == 3 and all("/ball/" in path for path in rings)


@pytest.fixture(scope="module")
def kinova_still():
    """The Kinova forward scene held at one state for a few knots: (dynamics, xs)."""
    from hydroilqr.tasks.kinova_ball import PUSH_POSE, state_of
    from hydroilqr.tasks.kinova_ball import make_problem as make_kinova

    problem = make_kinova()
    # The ball pressed 1 cm into the ground: a ball-ground contact patch a few cm across.
    x = state_of(problem.dynamics, PUSH_POSE, (0.6, 0.0, 0.09))
    return problem.dynamics, np.repeat(x[None], 5, axis=0)


# -- snapshots: contact, target, time, horizon -----------------------------------------------------
def colormap_pixels(image: np.ndarray, tolerance: float = 4.0) -> np.ndarray:
    lut = (matplotlib.colormaps[PRESSURE_COLORMAP](np.linspace(0, 1, 256))[:, :3] * 255)
    d = np.linalg.norm(image.reshape(-1, 1, 3).astype(float) - lut[None], axis=2).min(axis=1)
    return (d < tolerance).reshape(image.shape[:2])


@pytest.mark.skipif(not kHasRenderEngineVtk, reason="Drake built without VTK")
def test_snapshots_show_contact_target_time_and_horizon(cart_pole):
    dynamics, xs, us = cart_pole
    touching = plant_contact_knots(dynamics, xs, us)[2]
    # Obliquely: seen side-on, the surface on the wall's face would be an edge.
    images = snapshot_images(dynamics, xs, [0, touching], width=480, height=360,
                             camera="-60,15", time_step=dynamics.time_step,
                             target=(-0.3, 0.0, 0.45))
    free, contact = images
    bar = np.s_[:, :420]  # leave out the colour bar on the right
    assert colormap_pixels(contact[bar]).sum() > colormap_pixels(free[bar]).sum() + 10
    red = (free[..., 0] > 180) & (free[..., 1] < 60) & (free[..., 2] < 60)
    assert red.sum() > 20  # the target marker
    sky = np.all(np.abs(free[40:50, 300:380].astype(int) - np.array(SKY_RGB) * 255) < 8,
                 axis=-1)
    assert sky.mean() > 0.9  # a sky above the horizon at the top ...
    assert not np.all(np.abs(free[-10:].astype(int) - np.array(SKY_RGB) * 255) < 8)
    assert np.abs(free[:24, :70].astype(int) - contact[:24, :70]).max() > 50  # time labels differ


@pytest.mark.skipif(not kHasRenderEngineVtk, reason="Drake built without VTK")
def test_filmstrip_and_gif(cart_pole):
    from PIL import Image

    from hydroilqr.viz.plots import filmstrip, video_bytes

    dynamics, xs, _ = cart_pole
    images = snapshot_images(dynamics, xs, [0, 10, 20], width=160, height=120,
                             camera="side", time_step=dynamics.time_step)
    strip = matplotlib.image.imread(io.BytesIO(filmstrip(images, title="cart-pole")))
    assert strip.shape[1] > 2.5 * strip.shape[0]  # three panels side by side
    gif = video_bytes(images, fps=10.0, suffix=".gif")
    with Image.open(io.BytesIO(gif)) as video:
        assert video.format == "GIF" and video.n_frames == 3 and video.size == (160, 120)
    with pytest.raises(InputError, match=r"gif or \.mp4"):
        video_bytes(images, fps=10.0, suffix=".avi")


def test_mp4_without_imageio_names_the_extra(monkeypatch):
    import builtins

    from hydroilqr.viz.plots import video_bytes

    real_import = builtins.__import__

    def no_imageio(name, *args, **kwargs):
        if name.startswith("imageio"):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_imageio)
    with pytest.raises(InputError, match=r"hydroilqr\[video\]"):
        video_bytes([np.zeros((8, 8, 3), np.uint8)], fps=10.0, suffix=".mp4")


# -- the page in a real browser ---------------------------------------------------------------
def test_view_html_in_headless_chromium(kinova_still, tmp_path):
    """view.html is drawn and framed: the arm and ball fill a good part of the window, and
    the ball-ground contact patch shows the colormap's colours (not tinted by the ball)."""
    import browser

    if browser.chromium() is None:
        pytest.skip("headless Chromium is not installed (make test apt-installs Debian's "
                    "chromium where apt is usable)")
    dynamics, xs = kinova_still
    page = record_html(dynamics, xs, dynamics.time_step, title="kinova-ball forward",
                       target=(0.8, 0.0, 0.1))
    seen = browser.measure(page, tmp_path)
    assert seen["distinct_colours"] > 500  # a rendered scene, not a blank page
    assert seen["robot_bbox_height_fraction"] > 0.5
    assert seen["robot_fraction"] > 0.05
    assert seen["contact_pixels"] > 100
    assert seen["contact_colormap_error_median"] < 8.0


# -- figures ----------------------------------------------------------------------------------
def test_figures_are_150_dpi_png_or_vector(monkeypatch):
    from hydroilqr.viz import plots

    samples = {"a": [0.2, 0.3, 0.25], "b": [0.4, 0.5, 0.45]}
    png = plots.iteration_time_boxplot_png(samples)
    width, _ = png_size(png)
    assert width == pytest.approx(max(4.0, 1.4 * 2) * plots.DPI, abs=2)
    assert plots.iteration_time_boxplot_png(samples, fmt="svg").lstrip().startswith(b"<?xml")
    assert plots.iteration_time_boxplot_png(samples, fmt="pdf")[:5] == b"%PDF-"
    with pytest.raises(InputError, match="format"):
        plots.iteration_time_boxplot_png(samples, fmt="bmp")
    # A range inside one decade still has labelled ticks inside it.
    figures = []
    monkeypatch.setattr(plots, "_save", lambda fig, fmt="png": figures.append(fig) or b"")
    plots.iteration_time_boxplot_png(samples)
    (ax,) = figures[0].axes
    lo, hi = ax.get_ylim()
    inside = [t for t in ax.get_yticks() if lo <= t <= hi]
    assert len(inside) >= 2
    figures[0].canvas.draw()
    labels = [t.get_text() for t in ax.get_yticklabels() if lo <= t.get_position()[1] <= hi]
    assert all(labels) and len(labels) >= 2
    assert figures[0].get_layout_engine() is not None  # constrained layout


def test_playback_figure_shares_scale_and_shows_saturation(monkeypatch):
    from hydroilqr.viz import plots

    figures = []
    monkeypatch.setattr(plots, "_save", lambda fig, fmt="png": figures.append(fig) or b"")
    t = np.linspace(0.0, 1.0, 11)
    plan = np.column_stack([0.6 + 0.2 * t, 0.01 * t, np.full_like(t, 0.1)])
    run = (t, plan + 0.001)
    saturated = (t[:-1], np.arange(10) < 7)
    plots.tracked_paths_png(t, plan, {"pd": run}, title="kinova-ball forward",
                            saturation={"pd": saturated}, shared_scale=True)
    fig = figures[0]
    assert len(fig.axes) == 4 and fig._suptitle.get_text() == "kinova-ball forward"
    spans = [np.ptp(ax.get_ylim()) for ax in fig.axes[:3]]
    assert spans == pytest.approx([spans[0]] * 3)
    assert "saturated 70 %" in fig.axes[0].get_legend_handles_labels()[1][1]
    plots.tracked_paths_png(t, plan, {"pd": run})
    assert len(figures[1].axes) == 3
    spans = [np.ptp(ax.get_ylim()) for ax in figures[1].axes]
    assert max(spans) > 5 * min(spans)  # each panel on its own scale by default


# -- the view command ---------------------------------------------------------------------------
def run_cli(capsys, *argv):
    from hydroilqr.cli.app import main

    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.skipif(not kHasRenderEngineVtk, reason="Drake built without VTK")
def test_view_command_prints_every_path_it_wrote(tmp_path, capsys):
    import json

    result = tmp_path / "cp"
    code, _, _ = run_cli(capsys, "solve", "cart-pole-wall", "--horizon", "20",
                         "--max-iterations", "1", "-o", str(result))
    assert code == 0
    code, _, err = run_cli(capsys, "view", str(result), "--camera", "sideways")
    assert code == 2 and "camera" in err and len(err.strip().splitlines()) == 1
    assert not (result / "view.html").exists()
    video = tmp_path / "cp.gif"
    code, out, _ = run_cli(capsys, "view", str(result), "--snapshots", "0,5", "--camera", "iso",
                           "--filmstrip", "3", "--format", "svg", "--video", str(video))
    assert code == 0
    line = json.loads(out.strip().splitlines()[-1])
    written = [line["html"], *line["snapshots"], line["filmstrip"], line["video"]]
    assert line["snapshots"] == [str(result / "snapshot_0000.png"),
                                 str(result / "snapshot_0005.png")]
    assert line["filmstrip"].endswith("filmstrip.svg") and line["video"] == str(video)
    assert all(os.path.isfile(p) for p in written)
    assert "<title>cart-pole-wall</title>" in (result / "view.html").read_text()


def test_following_camera_keeps_a_travelling_robot_centred_and_large(cart_pole):
    dynamics, xs, _ = cart_pole
    far = xs[[0, 0]].copy()
    far[1, 0] += 3.0  # the same pose, the cart 3 m further along
    scene = _build_scene(dynamics)
    view = CameraView.parse("iso")
    eye, target, shifts = _following_frame(scene, far, [0, 1], view, 4 / 3)
    np.testing.assert_allclose(shifts[1] - shifts[0], [3.0, 0.0, 0.0], atol=1e-9)
    centre = [0.5 * (s[:, :3].min(axis=0) + s[:, :3].max(axis=0))
              for s in (_scene_spheres(scene, far[i : i + 1]) for i in range(2))]
    pixels = [_project(_look_at(eye + shift, target + shift), c[:, None], 480,
                       360)[0][0] for shift, c in zip(shifts, centre, strict=True)]
    np.testing.assert_allclose(pixels[0], pixels[1], atol=1e-6)
    # A fixed view framing both knots stands further back than the following one.
    fixed_eye, fixed_target = _frame(_scene_spheres(scene, far), view,
                                     CAMERA_FOV_Y, 4 / 3)
    assert np.linalg.norm(fixed_eye - fixed_target) > 1.5 * np.linalg.norm(eye - target)
    if kHasRenderEngineVtk:
        images = snapshot_images(dynamics, far, [0, 1], width=160, height=120,
                                 camera="iso", follow=True, show_contact=False)
        assert [image.shape for image in images] == [(120, 160, 3)] * 2
