"""The studio in the headless browser: a slider move's latency and the 3D view's frame rate.

A ``Studio`` serves a ``size``² (default 2048, 1024 with --quick) 16-bit height map to chromium
(``normaltools.studio.browser``: the tests' browser and flags, WebGL 2 on SwiftShader) at a
1280×720 viewport. After two untimed moves, ``moves`` (20; 8 with --quick) strength moves are
made one at a time, each a slider ``input`` event; the page (``static/studio.js``) times each
from the event to the first animation frame after its map is drawn (``window.studioTimings``)
and splits it:

- **compute**: the library call on the server (``X-Compute-Ms``: ``height_to_normal_map``,
  RGBA8, OpenCL where there is a device);
- **server and request**: the rest of the time until the answer's headers arrive (the
  request, JSON, the HTTP server, the result document);
- **transfer**: the texels' body into an ``ArrayBuffer``: while a slider moves the server sends
  the map shrunk to the 2D view's size in device pixels (``?preview=W,H``: a whole factor, a
  texel per displayed pixel kept, ``api.reduce_for_display``); the whole map (size² × 4 bytes)
  replaces it once the slider rests, timed from the last move's event to its frame
  (``whole_map_after_last_move_ms``);
- **draw**: ``putImageData`` on the 2D view's canvas;
- **frame**: from the draw to the next animation frame.

The target is a median ≤ 100 ms. Where the server path misses it (or ``webgl=1``), the same
moves are timed computed in the page (``static/height_gl.js``: a WebGL 2 shader doing the
default Sobel 3×3, wrap, RGB8; the heights uploaded once), and its last map is compared, byte
by byte in the page, with the server's map of the same settings (the exact reference).

The 3D view's frame rate: ``window.studioViewer.measureFps(frames)`` (``static/viewer.js``)
with its canvas at 1280×720 and the map on each of ``scenes`` (default plane and torus; MikkTSpace
tangents), the interactive frames (what orbiting shows) and the exact ones; target ≥ 30 fps. A
few untimed frames of each kind come first (SwiftShader compiles a pipeline at its first draw),
then ``windows`` windows of each, reported as their median and their slowest window; beside them
the drawing alone (interactive frames back to back, each finished by a one-pixel read-back,
without animation frames), which shows how much of a frame the browser's frame pipeline takes.
Skipped, and said so, where the viewer is not in the package or chromium / Playwright are not
installed.

Options (``Session.options``): ``size``, ``moves``, ``frames`` (default 30, 10 with --quick),
``windows`` (default 3, 1 with --quick),
``scenes`` (comma-separated: plane, sphere, torus, wall or a mesh document's id),
``webgl`` (-1 default: only when the server path misses 100 ms; 0 never; 1 always),
``backend`` (the studio's: auto, opencl, numpy).
Never part of the full run (``--only studio``): it drives a browser.
"""

from __future__ import annotations

import base64
import os
import tempfile
from pathlib import Path

import numpy as np

from . import harness

NAME = "studio"
TITLE = "studio: a slider move to the frame showing its map (2048² height map); the 3D view's fps"
IN_FULL_RUN = False

TARGET_MS = 100.0
TARGET_FPS = 30.0
VIEW = (1280, 720)
WARMUP_MOVES = 2
#: How often the bench looks for a move's end, in ms (the page times it itself). Not Playwright's
#: default of every animation frame: under --disable-frame-rate-limit that polling spins the
#: renderer and slows what it waits for.
POLL_MS = 20

SERVER = "slider → frame, server path"
WEBGL = "slider → frame, WebGL in the page"
PARTS = {
    "compute_ms": "compute (X-Compute-Ms)",
    "request_ms": "server and request",
    "transfer_ms": "transfer",
    "draw_ms": "draw (putImageData)",
    "frame_ms": "to the next frame",
}

_MOVE = """async ([value]) => {
    const slider = document.getElementById("strength");
    slider.value = String(value);
    slider.dispatchEvent(new Event("input", { bubbles: true }));
}"""

_WEBGL_SETUP = """async ([encoded, width, height]) => {
    const { HeightGL } = await import("/static/height_gl.js");
    const raw = Uint8Array.from(atob(encoded), (c) => c.charCodeAt(0));
    const stored = new Uint16Array(raw.buffer);
    const values = new Float32Array(stored.length);
    for (let i = 0; i < stored.length; i += 1) values[i] = stored[i] / 65535;
    const canvas = document.createElement("canvas");
    canvas.id = "map-gl";
    canvas.style.cssText = "position: fixed; left: 0; top: 0; width: 512px; height: 512px";
    document.body.append(canvas);
    const gl = new HeightGL(canvas);
    gl.setHeights(values, width, height);
    window.studioGL = gl;
    window.studioGLTimings = [];
    const slider = document.createElement("input");
    slider.type = "range";
    slider.id = "strength-gl";
    slider.min = "0"; slider.max = "64"; slider.step = "0.1";
    document.body.append(slider);
    slider.addEventListener("input", (event) => {
        gl.draw({ strength: Number(slider.value) });
        requestAnimationFrame(() => window.studioGLTimings.push(performance.now() - event.timeStamp));
    });
}"""

_WEBGL_MOVE = """async ([value]) => {
    const slider = document.getElementById("strength-gl");
    slider.value = String(value);
    slider.dispatchEvent(new Event("input", { bubbles: true }));
}"""

# The WebGL map of the last move against the server's map of the same settings, in the page.
_WEBGL_COMPARE = """async ([id, strength]) => {
    const response = await fetch("/api/height2normal", {
        method: "POST",
        headers: { "X-Studio-Token": new URLSearchParams(location.search).get("token"), "Content-Type": "application/json" },
        body: JSON.stringify({ id, strength }),
    });
    const server = new Uint8Array(await response.arrayBuffer());
    const ours = window.studioGL.texels();
    let differing = 0, largest = 0;
    for (let i = 0; i < ours.length; i += 1) {
        const d = Math.abs(ours[i] - server[i]);
        if (d) { differing += 1; if (d > largest) largest = d; }
    }
    return { differing, largest, values: ours.length };
}"""

# Each scene loaded at width × height with the map shown; a few untimed frames of each kind first
# (SwiftShader compiles a pipeline on its first draw), then ``windows`` windows of measureFps: the
# interactive frames (what orbiting shows) and the exact ones (what the view settles on); and the
# drawing alone (``draws`` interactive frames back to back, each finished by a one-pixel
# read-back, no animation frames: the GL work without the browser's frame pipeline).
_FPS = """async ([width, height, frames, windows, scenes]) => {
    const viewer = window.studioViewer;
    if (!viewer || typeof viewer.measureFps !== "function") return null;
    const canvas = document.getElementById("view3d");
    canvas.style.width = `${width}px`;
    canvas.style.height = `${height}px`;
    canvas.width = width;
    canvas.height = height;
    const map = document.getElementById("map2d").dataset.document || null;
    const gl = viewer.gl;
    const probe = new Uint8Array(4);
    const drawing = (count) => {
        viewer.draw({ fast: true });
        gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, probe);
        const start = performance.now();
        for (let k = 0; k < count; k += 1) {
            viewer.draw({ fast: true });
            gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, probe);
        }
        return (count * 1000) / (performance.now() - start);
    };
    const measured = {};
    for (const scene of scenes) {
        await viewer.load({ scene, tangents: "mikktspace", normalMapId: map });
        await viewer.measureFps(5);
        await viewer.measureFps(2, { exact: true });
        const rates = { interactive: [], exact: [], drawing: [] };
        for (let w = 0; w < windows; w += 1) {
            rates.interactive.push(await viewer.measureFps(frames));
            rates.exact.push(await viewer.measureFps(Math.max(2, Math.round(frames / 6)), { exact: true }));
            rates.drawing.push(drawing(frames));
        }
        measured[scene] = rates;
    }
    viewer.draw();
    // the full size: an interactive frame shrinks the canvas's drawing buffer (viewer.js _shrink)
    const full = typeof viewer.fullSize === "function" ? viewer.fullSize() : canvas;
    return { scenes: measured, width: full.width, height: full.height };
}"""

SCENES = ("plane", "torus")
FPS_KINDS = {"interactive": "interactive frames", "exact": "exact frames", "drawing": "interactive drawing alone"}


def height_map(folder: Path, size: int) -> tuple[Path, np.ndarray]:
    """A size² 16-bit height map of smooth seeded noise (every texel's map changes with strength):
    its file and its values."""
    from scipy.ndimage import gaussian_filter

    import normaltools as nt

    rng = np.random.default_rng(21)
    heights = gaussian_filter(rng.random((size, size)), 4.0, mode="wrap")
    heights = (heights - heights.min()) / np.ptp(heights)
    stored = np.round(heights * 65535).astype(np.uint16)
    return nt.write_image(folder / "height.png", stored), stored


def strengths(count: int) -> list[float]:
    """Strengths that differ from one move to the next (each move changes the map)."""
    return [round(4.0 + 0.7 * (k % 11) + 0.05 * k, 2) for k in range(count)]


def _timings(page, count: int, key: str = "studioTimings") -> list:
    page.wait_for_function(f"(n) => window.{key}.length >= n", arg=count, timeout=60_000, polling=POLL_MS)
    return page.evaluate(f"() => window.{key}")


def _server_path(page, result, moves: int) -> dict:
    """The server path's moves; their timings into ``result``; returns the medians in ms."""
    done = len(_timings(page, 1))
    values = strengths(WARMUP_MOVES + moves)
    for value in values:
        page.evaluate(_MOVE, [value])
        done += 1
        _timings(page, done)
    recorded = _timings(page, done)[-moves:]
    for entry in recorded:
        entry["request_ms"] = entry["server_ms"] - entry["compute_ms"]
    seconds = {SERVER: [entry["total_ms"] / 1e3 for entry in recorded]}
    for key, name in PARTS.items():
        seconds[f"{SERVER}: {name}"] = [entry[key] / 1e3 for entry in recorded]
    result.add_timings(seconds)
    reductions = sorted({int(entry.get("reduced", 1)) for entry in recorded})
    shown = sorted({f"{entry['width']}×{entry['height']}" for entry in recorded})
    # the whole map, drawn over the reduced one once the slider rests after the last move
    whole = []
    if reductions != [1]:
        page.wait_for_function("() => window.studioWholeMaps.length >= 1", timeout=60_000, polling=POLL_MS)
        whole = page.evaluate("() => window.studioWholeMaps")
    return {
        "median_ms": result.timings[SERVER].median * 1e3,
        "p90_ms": float(np.percentile([entry["total_ms"] for entry in recorded], 90)),
        "reduced_by": reductions,
        "shown_while_moving": shown,
        "whole_map_after_last_move_ms": float(whole[-1]["after_move_ms"]) if whole else None,
        "parts_median_ms": {key: float(np.median([entry[key] for entry in recorded])) for key in PARTS},
        "queued_ms_max": float(max(entry["queued_ms"] for entry in recorded)),
        "last_strength": values[-1],
    }


def _webgl_path(page, result, heights: np.ndarray, moves: int, document_id: str) -> dict:
    encoded = base64.b64encode(np.ascontiguousarray(heights, dtype="<u2").tobytes()).decode()
    page.evaluate(_WEBGL_SETUP, [encoded, heights.shape[1], heights.shape[0]])
    values = strengths(WARMUP_MOVES + moves)
    for count, value in enumerate(values, start=1):
        page.evaluate(_WEBGL_MOVE, [value])
        _timings(page, count, "studioGLTimings")
    recorded = _timings(page, len(values), "studioGLTimings")[-moves:]
    result.add_timings({WEBGL: [ms / 1e3 for ms in recorded]})
    compared = page.evaluate(_WEBGL_COMPARE, [document_id, values[-1]])
    return {
        "median_ms": result.timings[WEBGL].median * 1e3,
        "p90_ms": float(np.percentile(recorded, 90)),
        "against_server": {
            "largest_difference_lsb": compared["largest"],
            "differing_fraction": compared["differing"] / compared["values"],
        },
    }


def run(session) -> harness.Result:
    from normaltools.studio import Studio
    from normaltools.studio.browser import browser_problem, launch
    from normaltools.studio.server import static_files

    result = harness.Result(TITLE)
    problem = browser_problem()
    if problem is not None:
        result.skipped["studio"] = problem
        return result
    from playwright.sync_api import sync_playwright

    size = int(session.options.get("size", session.pick(1024, 2048)))
    moves = int(session.options.get("moves", session.pick(8, 20)))
    frames = int(session.options.get("frames", session.pick(10, 30)))
    windows = int(session.options.get("windows", session.pick(1, 3)))
    scenes = [name for name in str(session.options.get("scenes", ",".join(SCENES))).split(",") if name]
    webgl = int(session.options.get("webgl", -1))
    backend = session.options.get("backend") or None
    figures: dict = {"size": size, "moves": moves, "view": list(VIEW), "targets": {"ms": TARGET_MS, "fps": TARGET_FPS}}
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="normaltools-studio-bench-") as folder:
        path, heights = height_map(Path(folder), size)
        with Studio([path], backend=backend).start() as studio, sync_playwright() as playwright:
            browser = launch(playwright)
            try:
                figures["browser"] = f"chromium {browser.version}"
                context = browser.new_context(viewport={"width": VIEW[0], "height": VIEW[1]}, device_scale_factor=1)
                page = context.new_page()
                errors: list[str] = []
                page.on("console", lambda message: errors.append(message.text) if message.type == "error" else None)
                page.on("pageerror", lambda error: errors.append(f"uncaught: {error}"))
                page.goto(studio.url)
                page.wait_for_selector("body[data-ready=true]", timeout=60_000)
                session.tick()
                figures["server"] = _server_path(page, result, moves)
                session.tick()
                result.headline_ratio(f"{SERVER}: median", figures["server"]["median_ms"], unit="ms")
                result.headline_ratio(f"{SERVER}: p90", figures["server"]["p90_ms"], unit="ms")
                if "viewer.js" in static_files():
                    # the page's own 3D update after the controls rest (its map's mip chain, tens of
                    # MB), finished before the frames are counted
                    page.wait_for_function(
                        "() => { const map = document.getElementById('map2d').dataset.version;"
                        " return map && document.getElementById('view3d').dataset.version === map; }",
                        timeout=120_000,
                        polling=POLL_MS,
                    )
                    page.wait_for_timeout(500)
                    measured = page.evaluate(_FPS, [VIEW[0], VIEW[1], frames, windows, scenes])
                    if measured is None:
                        result.skipped["3D view fps"] = "the page has no window.studioViewer.measureFps"
                    else:
                        figures["fps"] = measured
                        size_text = f"{measured['width']}×{measured['height']}"
                        for scene, rates in measured["scenes"].items():
                            for kind, what in FPS_KINDS.items():
                                windowed = rates[kind]
                                result.headline_ratio(
                                    f"3D view, {scene}, {what} at {size_text}: median",
                                    float(np.median(windowed)),
                                    unit="fps",
                                )
                                result.headline_ratio(
                                    f"3D view, {scene}, {what} at {size_text}: slowest window",
                                    float(min(windowed)),
                                    unit="fps",
                                )
                else:
                    result.skipped["3D view fps"] = "static/viewer.js is not in the package"
                # the page-side path last: its own WebGL context and textures stay in the page
                if webgl == 1 or (webgl == -1 and figures["server"]["median_ms"] > TARGET_MS):
                    (height_document,) = [d.id for d in studio.documents.values() if d.source == "named"]
                    figures["webgl"] = _webgl_path(page, result, heights, moves, height_document)
                    result.headline_ratio(f"{WEBGL}: median", figures["webgl"]["median_ms"], unit="ms")
                    session.tick()
                elif webgl == 0:
                    result.skipped[WEBGL] = "not asked for (webgl=0)"
                else:
                    result.skipped[WEBGL] = f"the server path met {TARGET_MS:g} ms (webgl=1 measures it anyway)"
                session.tick()
                figures["console_errors"] = errors
                context.close()
            finally:
                browser.close()
    figures["load_average"] = {"before": load_before, "after": os.getloadavg()[0]}
    result.figures.update(figures)
    return result
