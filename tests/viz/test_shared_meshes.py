"""view.html stores each mesh once: a mesh file drawn by several bodies is in the page once, the
page grows with knots by poses, and it draws the same picture as the page with every copy."""

from __future__ import annotations

import base64
import re
from dataclasses import dataclass

import numpy as np
import pytest
from pydrake.geometry import Mesh
from pydrake.math import RigidTransform
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    PrismaticJoint,
    SpatialInertia,
    UnitInertia,
)

from hydroilqr.model.dynamics import DrakeDynamics, DynamicsConfig
from hydroilqr.viz import html_page
from hydroilqr.viz.html_page import record_html

MARKER = "# hydroilqr shared-mesh test marker"


def ball_obj(path) -> None:
    """A ~40 KB OBJ (an icosphere, r = 5 cm) that starts with :data:`MARKER`."""
    trimesh = pytest.importorskip("trimesh")
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    text = trimesh.exchange.obj.export_obj(sphere, include_normals=True)
    path.write_text(f"{MARKER}\n{text}")


@dataclass(frozen=True)
class ThreeBalls:
    """Three bodies sliding along x on rails 0.3 m apart, each drawn with the same OBJ."""

    mesh: str

    def __call__(self, plant, scene_graph) -> None:
        for i in range(3):
            body = plant.AddRigidBody(f"ball{i}", SpatialInertia(
                1.0, np.zeros(3), UnitInertia.SolidSphere(0.05)))
            plant.RegisterVisualGeometry(body, RigidTransform(), Mesh(self.mesh), f"v{i}",
                                         [0.2, 0.4, 0.8, 1.0])
            rail = plant.AddFrame(FixedOffsetFrame(f"rail{i}", plant.world_frame(),
                                                   RigidTransform([0.0, 0.3 * i, 0.0])))
            joint = plant.AddJoint(PrismaticJoint(f"slide{i}", rail, body.body_frame(),
                                                  [1.0, 0.0, 0.0]))
            plant.AddJointActuator(f"a{i}", joint)


@pytest.fixture(scope="module")
def balls(tmp_path_factory):
    folder = tmp_path_factory.mktemp("balls")
    ball_obj(folder / "ball.obj")
    dynamics = DrakeDynamics(ThreeBalls(str(folder / "ball.obj")), DynamicsConfig(0.01))
    xs = dynamics.rollout(dynamics.default_state(), np.ones((40, dynamics.nu)))
    return dynamics, xs


def decoded_commands(page: str) -> list[bytes]:
    return [base64.b64decode(b) for b in
            re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", page)]


def test_a_mesh_drawn_three_times_is_stored_once(balls, monkeypatch):
    dynamics, xs = balls
    page = record_html(dynamics, xs[:2], dynamics.time_step, show_contact=False)
    in_commands = sum(raw.count(MARKER.encode()) for raw in decoded_commands(page))
    assert in_commands + page.count(MARKER) == 1
    # Without sharing, Meshcat's page holds one copy per body.
    monkeypatch.setattr(html_page, "share_repeated_meshes", lambda page: page)
    plain = record_html(dynamics, xs[:2], dynamics.time_step, show_contact=False)
    assert sum(raw.count(MARKER.encode()) for raw in decoded_commands(plain)) == 3
    assert len(page) < len(plain) - 2 * 30_000


def test_the_page_grows_with_knots_by_poses(balls):
    dynamics, xs = balls
    sizes = [len(record_html(dynamics, xs[:n], dynamics.time_step, show_contact=False))
             for n in (2, 41)]
    # 39 more knots of three bodies' poses: a few hundred bytes each, no mesh.
    assert sizes[1] - sizes[0] < 39 * 3 * 400


def test_the_shared_page_draws_what_the_plain_page_draws(balls, monkeypatch, tmp_path):
    import browser

    if browser.chromium() is None:
        pytest.skip("headless Chromium is not installed (make test apt-installs Debian's "
                    "chromium where apt is usable)")
    dynamics, xs = balls
    shared = record_html(dynamics, xs, dynamics.time_step, show_contact=False)
    monkeypatch.setattr(html_page, "share_repeated_meshes", lambda page: page)
    plain = record_html(dynamics, xs, dynamics.time_step, show_contact=False)
    a = browser.screenshot(browser.still_page(shared), tmp_path)
    b = browser.screenshot(browser.still_page(plain), tmp_path)
    empty = browser.screenshot(browser.still_page(plain, hide=browser.body_paths(plain)),
                               tmp_path)
    assert browser.changed(b, empty).sum() > 1000  # the balls are drawn
    assert browser.changed(a, b).sum() == 0
