"""A trajectory played in real time in a running Meshcat server: :func:`play_live`.

There the contact surfaces keep Drake's lit material, so their colours are shaded (the HTML
page of :mod:`hydroilqr.viz.html_page` shows them unlit).
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.geometry import Meshcat

from hydroilqr.core.errors import InputError, positive_int
from hydroilqr.model.dynamics import DrakeDynamics
from hydroilqr.viz.contact_surfaces import CONTACT_PATH, _contact_meshes, _draw_contact
from hydroilqr.viz.scene import _build_scene, _check_inputs

# Meshcat created by play_live when none is given; kept so that the returned URL stays served.
_live_meshcat: Meshcat | None = None


def play_live(
    dynamics: DrakeDynamics,
    xs,
    time_step: float,
    *,
    meshcat: Meshcat | None = None,
    realtime_rate: float = 1.0,
    loops: int = 1,
    show_contact: bool = True,
) -> str:
    """Plays the trajectory in a running Meshcat, sleeping between knots; blocks until done.

    Args:
        dynamics: The system that produced ``xs``.
        xs: (N+1, nx) states at a spacing of ``time_step``.
        time_step: Seconds between knots.
        meshcat: Where to draw; by default a Meshcat started (once per process) on the first
            free port from 7000, which keeps serving after this returns.
        realtime_rate: Playback speed relative to real time (> 0).
        loops: How many times to play the trajectory (>= 1).
        show_contact: Draw the current knot's hydroelastic contact surfaces.

    Returns:
        The Meshcat URL to open in a browser.
    """
    global _live_meshcat
    xs = _check_inputs(dynamics, xs, time_step)
    if not (
        isinstance(realtime_rate, int | float | np.floating | np.integer)
        and np.isfinite(realtime_rate)
        and realtime_rate > 0
    ):
        raise InputError(f"realtime_rate must be a positive number, got {realtime_rate!r}")
    loops = positive_int("loops", loops)
    if meshcat is None:
        if _live_meshcat is None:
            _live_meshcat = Meshcat()
        meshcat = _live_meshcat
    dt = float(time_step)
    scene = _build_scene(dynamics, meshcat=meshcat, publish_period=dt)
    if show_contact:
        paths = _draw_contact(meshcat, _contact_meshes(scene, xs))
    else:
        meshcat.Delete(CONTACT_PATH)
        paths = [None] * len(xs)
    # Drop bodies another system may have left under the same prefix.
    scene.visualizer.Delete()
    visible = None
    for _ in range(loops):
        start = time.perf_counter()
        for k, x in enumerate(xs):
            delay = start + k * dt / realtime_rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            scene.set_state(x, k * dt)
            scene.diagram.ForcedPublish(scene.context)
            if visible is not None and visible != paths[k]:
                meshcat.SetProperty(visible, "visible", False)
            if paths[k] is not None:
                meshcat.SetProperty(paths[k], "visible", True)
            visible = paths[k]
    return meshcat.web_url()
