"""Viewers: offline HTML with animated contact surfaces, live playback, PNG snapshots."""

from __future__ import annotations

import base64
import io
import re
import struct

import matplotlib.image
import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams, kHasRenderEngineVtk

from hydroilqr import viewer
from hydroilqr.errors import InputError
from hydroilqr.examples.cart_pole_wall import make_problem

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
    return viewer.record_html(dynamics, xs, dynamics.time_step, title="pole <wall>")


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
    cmds = commands(viewer.record_html(dynamics, xs[: last + 1], dynamics.time_step))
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
    page = viewer.record_html(dynamics, xs[:first], dynamics.time_step)
    cmds = commands(page)
    assert not contact_objects(cmds)
    assert not visibility_tracks(cmds)
    assert b"/drake/contact" not in b"".join(
        base64.b64decode(b) for b in re.findall(r"base64,([A-Za-z0-9+/=]+)", page)
    )
    # Switching contact off on a touching trajectory draws nothing either.
    hidden = commands(viewer.record_html(dynamics, xs, dynamics.time_step, show_contact=False))
    assert not contact_objects(hidden)


# -- play_live ----------------------------------------------------------------------------------
def test_play_live_draws_into_the_given_meshcat(cart_pole):
    dynamics, xs, us = cart_pole
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    url = viewer.play_live(dynamics, xs, dynamics.time_step, meshcat=meshcat, realtime_rate=50.0)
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
    pngs = viewer.snapshot_pngs(dynamics, xs, [0, 32], width=160, height=120)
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
    moved = viewer.snapshot_pngs(
        dynamics, xs, [0], width=160, height=120, camera=((0.0, -3.0, 0.5), (0.0, 0.0, 0.0))
    )[0]
    assert np.abs(matplotlib.image.imread(io.BytesIO(moved)) - images[0]).max() > 0.1


def test_snapshots_report_missing_vtk(cart_pole, monkeypatch):
    dynamics, xs, _ = cart_pole
    monkeypatch.setattr(viewer, "kHasRenderEngineVtk", False)
    with pytest.raises(InputError, match="VTK"):
        viewer.snapshot_pngs(dynamics, xs, [0])


# -- bad input ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "call",
    [
        lambda d, xs: viewer.record_html(d, xs, 0.01),
        lambda d, xs: viewer.play_live(d, xs, 0.01, realtime_rate=1e6),
        lambda d, xs: viewer.snapshot_pngs(d, xs, [0]),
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
        viewer.snapshot_pngs(dynamics, xs, **kwargs)


def test_bad_playback_arguments_are_input_errors(cart_pole):
    dynamics, xs, _ = cart_pole
    with pytest.raises(InputError, match="time_step"):
        viewer.record_html(dynamics, xs, 0.0)
    with pytest.raises(InputError, match="time_step"):
        viewer.play_live(dynamics, xs, float("nan"))
    with pytest.raises(InputError, match="realtime_rate"):
        viewer.play_live(dynamics, xs, dynamics.time_step, realtime_rate=-1.0)
    with pytest.raises(InputError, match="loops"):
        viewer.play_live(dynamics, xs, dynamics.time_step, loops=0)
