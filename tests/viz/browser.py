"""Headless Chromium screenshots of view.html pages, and what they show.

Used by tests/test_viewer.py; also a measuring tool:

    .venv/bin/python tests/browser.py RESULT/view.html    # JSON: coverage, contact colour error

Coverage is measured by difference on the still scene (the last knot; the animation is left
out): the page is shot as written and with the bodies hidden (commands appended to a copy hide
every model instance, not the world's own geometry); the pixels that change are the robot's.
The contact patch is found the same way (surfaces hidden), and its colour error is each patch
pixel's distance (0-255 RGB) to the nearest colour of the pressure colormap.
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

CHROMIUM_CANDIDATES = ("chromium", "chromium-browser", "google-chrome")
WINDOW = (1280, 800)
# Flags that render WebGL here (SwiftShader through ANGLE is Chromium's software fallback).
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--enable-unsafe-swiftshader", "--hide-scrollbars")
# Milliseconds the page runs before the shot: loading, the (short) animation, a render. (Real
# time: Chromium's --virtual-time-budget hangs now and then here.)
BUDGET_MS = 10000

BLOB = re.compile(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)')


def _pack(value) -> bytes:
    """Just enough msgpack for a Meshcat command: str keys/values, bools, and maps of them."""
    if isinstance(value, bool):
        return b"\xc3" if value else b"\xc2"
    if isinstance(value, str):
        raw = value.encode()
        return (bytes([0xA0 | len(raw)]) if len(raw) < 32 else b"\xd9" + bytes([len(raw)])) + raw
    if isinstance(value, dict):
        return bytes([0x80 | len(value)]) + b"".join(_pack(k) + _pack(v) for k, v in value.items())
    raise TypeError(type(value))


def still_page(page: str, hide: Sequence[str] = ()) -> str:
    """``page`` without its animation (it shows the still scene: the last knot), with the Meshcat
    paths ``hide`` made invisible by commands appended after the page's own."""
    def drop_animation(match: re.Match) -> str:
        raw = base64.b64decode(match.group(1))
        return "Promise.resolve(null)" if b"set_animation" in raw[:40] else match.group(0)

    page = BLOB.sub(drop_animation, page)
    extra = "".join(
        'fetch("data:application/octet-binary;base64,{}")\n    .then(res => res.arrayBuffer())\n'
        "    .then(buffer => viewer.handle_command_bytearray(new Uint8Array(buffer)));\n".format(
            base64.b64encode(_pack({"type": "set_property", "path": path,
                                    "property": "visible", "value": False})).decode())
        for path in hide
    )
    end = page.index("<style>", page.rindex("handle_command_bytearray"))
    last = page.rindex("</script>", 0, end)
    return page[:last] + extra + page[last:]


def body_paths(page: str) -> list[str]:
    """Meshcat paths of the model instances of drawn bodies (not the world's own geometry)."""
    names = set()
    for blob in BLOB.findall(page):
        raw = base64.b64decode(blob)
        names.update(m.decode() for m in re.findall(rb"/drake/visualizer/([\w-]+)/", raw))
    return [f"/drake/visualizer/{name}" for name in sorted(names)]


def chromium() -> str | None:
    """Path of a Chromium executable, or None."""
    for name in CHROMIUM_CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


def screenshot(page: str, workdir: Path) -> np.ndarray:
    """(H, W, 3) uint8 screenshot of the HTML text ``page``."""
    exe = chromium()
    if exe is None:
        raise RuntimeError("no Chromium found")
    workdir.mkdir(parents=True, exist_ok=True)
    html_file = Path(tempfile.mkstemp(suffix=".html", dir=workdir)[1])
    html_file.write_text(page)
    png = html_file.with_suffix(".png")
    with tempfile.TemporaryDirectory(dir=workdir) as profile:
        subprocess.run(
            [exe, *FLAGS, f"--user-data-dir={profile}", f"--screenshot={png}",
             f"--window-size={WINDOW[0]},{WINDOW[1]}", f"--timeout={BUDGET_MS}",
             html_file.as_uri()],
            check=True, capture_output=True, timeout=180,
        )
    import matplotlib.image

    image = matplotlib.image.imread(png)
    return np.round(image[:, :, :3] * 255).astype(np.uint8)


def changed(a: np.ndarray, b: np.ndarray, threshold: int = 12) -> np.ndarray:
    """(H, W) mask of pixels whose colour differs by more than ``threshold`` in any channel."""
    return np.abs(a.astype(int) - b.astype(int)).max(axis=2) > threshold


def colormap_distance(pixels: np.ndarray, colormap: str = "viridis") -> np.ndarray:
    """Distance (0-255 RGB) of each (n, 3) pixel to the nearest colour of ``colormap``."""
    import matplotlib

    lut = matplotlib.colormaps[colormap](np.linspace(0.0, 1.0, 256))[:, :3] * 255
    d = np.linalg.norm(pixels[:, None, :].astype(float) - lut[None], axis=2)
    return d.min(axis=1)


def measure(page: str, workdir: Path) -> dict:
    """Coverage of the moving bodies and the contact patch's colour error in ``page``."""
    full = screenshot(still_page(page), workdir)
    robot = changed(full, screenshot(still_page(page, body_paths(page)), workdir))
    patch = changed(full, screenshot(still_page(page, ["/drake/contact"]), workdir))
    rows, cols = np.nonzero(robot)
    out = {
        "window": list(WINDOW),
        "distinct_colours": len(np.unique(full.reshape(-1, 3), axis=0)),
        "robot_fraction": float(robot.mean()),
        "robot_bbox_height_fraction": float((np.ptp(rows) + 1) / full.shape[0]) if rows.size
        else 0.0,
        "robot_bbox_width_fraction": float((np.ptp(cols) + 1) / full.shape[1]) if cols.size
        else 0.0,
        "contact_pixels": int(patch.sum()),
    }
    if patch.any():
        error = colormap_distance(full[patch])
        out["contact_median_rgb"] = np.median(full[patch], axis=0).tolist()
        out["contact_colormap_error_median"] = float(np.median(error))
        out["contact_colormap_error_p90"] = float(np.percentile(error, 90))
    return out


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        for arg in sys.argv[1:]:
            result = measure(Path(arg).read_text(), Path(tmp))
            print(json.dumps({"page": arg, **result}))
