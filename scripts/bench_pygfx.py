#!/usr/bin/env python3
"""Frame times of pygfx drawing the bench scene, for comparison with wgshlb.

Two roles:

* Imported by the bench (from the project's venv, which has no pygfx):
  ``pygfx_frame_times(counts, frames, size)`` makes sure a separate venv at
  ``.bench-venv/pygfx`` has pygfx installed, runs this file there in worker mode and
  returns ``{count: {"distinct": seconds, "shared": seconds}}`` (median frame times), or a
  one-sentence string saying why pygfx could not be measured. It never raises.
* Worker mode, run with that venv's python::

      python scripts/bench_pygfx.py --worker --counts 1 10 100 --frames 20 --size 256

  builds the scene, times ``frames`` frames after 3 warm-up frames for each count and
  material mode, and prints one JSON line to stdout.
* ``python scripts/bench_pygfx.py --worker --picture OUT.npy`` draws the demo scene's
  like (three Phong spheres, a point and a spot light, 960x400) once and saves the image:
  what bench_load.py times as a whole process against ``wgshlb render``.

The scene: N spheres of radius 1 (one shared geometry) in a grid of ceil(sqrt(N)) per row,
2.5 apart, centered in the XY plane; a perspective camera (vertical fov 40 degrees, near 0.1,
far 1000) at (0, 0, D) looking at the origin with D = 1.5 * side * 2.5 / (2 tan 20deg) + 2; a
point light at (-3, 3, D) and an ambient light. "distinct": one MeshPhongMaterial per sphere,
each its own color; "shared": one MeshPhongMaterial for all. pygfx renders offscreen through
rendercanvas's offscreen canvas (pixel_ratio 1) with pixel_scale 1 and no post-process
anti-aliasing, so it shades size x size pixels once, like wgshlb without MSAA. A frame is
``canvas.draw()``: the render, the output pass and the readback into a numpy array.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from peer_venv import ensure_venv, run_worker

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = Path(__file__).resolve()
WARMUP_FRAMES = 3
MODES = ("distinct", "shared")
SPACING = 2.5
FOV_DEGREES = 40.0
# sphere_geometry(1, 10, 5): 100 indexed triangles, of which the 20 at the poles are
# degenerate, so 80 visible ones, the same as wgshlb's level-1 icosphere.
SPHERE_SEGMENTS = (10, 5)
WORKER_TIMEOUT_S = 3600

_last_info: dict[str, Any] = {}


# --------------------------------------------------------------------------- bench side


def _log(message: str) -> None:
    print(f"bench_pygfx: {message}", file=sys.stderr, flush=True)


def ensure_pygfx_venv() -> Path | str:
    """The venv's python, creating the venv and installing pygfx the first time; or why not."""
    return ensure_venv("pygfx", ["pygfx"], "pygfx, rendercanvas.offscreen", _log)


def last_run_info() -> dict[str, Any]:
    """Versions, adapter and triangle count of the last successful measurement."""
    return dict(_last_info)


def pygfx_frame_times(counts: list[int], frames: int, size: int
                      ) -> dict[int, dict[str, float]] | str:
    """Median seconds per frame {count: {"distinct": s, "shared": s}}, or why not measured."""
    try:
        python = ensure_pygfx_venv()
        if isinstance(python, str):
            return python
        report = run_worker("pygfx", [str(python), str(SCRIPT), "--worker", "--counts",
                                      *map(str, counts), "--frames", str(frames), "--size",
                                      str(size)], WORKER_TIMEOUT_S)
        if isinstance(report, str):
            return report
        _last_info.clear()
        _last_info.update({key: value for key, value in report.items() if key != "results"})
        return {int(count): {mode: float(seconds) for mode, seconds in modes.items()}
                for count, modes in report["results"].items()}
    except Exception as error:  # never raise into the bench
        return f"pygfx could not be measured: {type(error).__name__}: {error}."


# --------------------------------------------------------------------------- worker side


def grid_layout(count: int) -> tuple[int, float, list[tuple[float, float]]]:
    """Spheres per row, camera distance D, and the sphere centers (x, y)."""
    side = max(1, math.ceil(math.sqrt(count)))
    distance = 1.5 * side * SPACING / (2 * math.tan(math.radians(FOV_DEGREES / 2))) + 2
    half = (side - 1) / 2
    centers = [((i % side - half) * SPACING, (i // side - half) * SPACING)
               for i in range(count)]
    return side, distance, centers


def _choose_adapter(wgpu: Any) -> Any:
    """Like wgshlb.gpu.device.choose_adapter: WGSHLB_ADAPTER, else hardware before CPU."""
    adapters = wgpu.gpu.enumerate_adapters_sync()
    if not adapters:
        raise RuntimeError("no wgpu adapter found (install mesa-vulkan-drivers for lavapipe)")
    wanted = os.environ.get("WGSHLB_ADAPTER", "").strip().lower()
    if wanted:
        for adapter in adapters:
            if wanted in adapter.summary.lower():
                return adapter
        raise RuntimeError(f"WGSHLB_ADAPTER={wanted!r} matches no adapter")
    hardware = [a for a in adapters if a.info.get("adapter_type") != "CPU"]
    return (hardware or adapters)[0]


def _hue_color(i: int, count: int) -> tuple[float, float, float]:
    """A saturated color, a different hue for each i."""
    h = (i / max(count, 1)) * 6.0
    x = 1 - abs(h % 2 - 1)
    sector = int(h) % 6
    r, g, b = [(1, x, 0), (x, 1, 0), (0, 1, x), (0, x, 1), (x, 0, 1), (1, 0, x)][sector]
    return 0.2 + 0.8 * r, 0.2 + 0.8 * g, 0.2 + 0.8 * b


def _check_image(image: Any, count: int, distance: float, size: int) -> None:
    """Fail unless the frame shows about the expected area of spheres."""
    import numpy as np

    if image is None or tuple(image.shape[:2]) != (size, size):
        shape = None if image is None else image.shape
        raise RuntimeError(f"pygfx returned no {size}x{size} image (got {shape})")
    pixels = np.asarray(image)[..., :3].astype(np.int32)
    background = pixels[0, 0]
    drawn = np.abs(pixels - background).sum(axis=-1) > 8
    fraction = float(drawn.mean())
    view = 2 * distance * math.tan(math.radians(FOV_DEGREES / 2))
    expected = count * math.pi / view**2
    if not 0.4 * expected < fraction < 2.5 * expected:
        raise RuntimeError(f"pygfx frame with {count} spheres covers {fraction:.1%} of the "
                           f"image, expected about {expected:.1%}: the scene was not drawn")


def _measure(gfx: Any, geometry: Any, count: int, mode: str, frames: int, size: int
             ) -> float:
    from rendercanvas.offscreen import RenderCanvas

    _side, distance, centers = grid_layout(count)
    canvas = RenderCanvas(size=(size, size), pixel_ratio=1)
    renderer = gfx.renderers.WgpuRenderer(canvas, pixel_scale=1, ppaa="none")
    scene = gfx.Scene()
    shared = gfx.MeshPhongMaterial(color=(0.8, 0.6, 0.4))
    for i, (x, y) in enumerate(centers):
        material = shared if mode == "shared" else gfx.MeshPhongMaterial(
            color=_hue_color(i, count))
        mesh = gfx.Mesh(geometry, material)
        mesh.local.position = (x, y, 0.0)
        scene.add(mesh)
    light = gfx.PointLight()
    light.local.position = (-3.0, 3.0, distance)
    scene.add(light, gfx.AmbientLight())
    camera = gfx.PerspectiveCamera(FOV_DEGREES, 1, depth_range=(0.1, 1000.0))
    camera.local.position = (0.0, 0.0, distance)
    camera.look_at((0.0, 0.0, 0.0))
    camera.world.reference_up = (0.0, 1.0, 0.0)
    canvas.request_draw(lambda: renderer.render(scene, camera))

    times = []
    image = None
    for _ in range(WARMUP_FRAMES + frames):
        start = time.perf_counter()
        image = canvas.draw()
        times.append(time.perf_counter() - start)
    _check_image(image, count, distance, size)
    canvas.close()
    return statistics.median(times[WARMUP_FRAMES:])


def worker(counts: list[int], frames: int, size: int) -> dict[str, Any]:
    import pygfx as gfx
    import wgpu

    adapter = _choose_adapter(wgpu)
    gfx.renderers.wgpu.select_adapter(adapter)
    geometry = gfx.sphere_geometry(1, *SPHERE_SEGMENTS)
    results: dict[str, dict[str, float]] = {}
    for count in counts:
        results[str(count)] = {mode: _measure(gfx, geometry, count, mode, frames, size)
                               for mode in MODES}
    return {
        "ok": True,
        "pygfx": gfx.__version__,
        "wgpu": wgpu.__version__,
        "adapter": adapter.summary,
        "triangles_per_sphere": int(geometry.indices.data.shape[0]),
        "results": results,
    }


def pygfx_python() -> Path | str:
    """The pygfx venv's python (made on first use), or why there is none; never raises."""
    try:
        return ensure_pygfx_venv()
    except Exception as error:  # a bench reports, never stops
        return f"pygfx venv failed: {type(error).__name__}: {error}."


def picture(output: Path) -> None:
    """Three spheres side by side as demo.toml has them, drawn once, saved as .npy."""
    import numpy as np
    import pygfx as gfx
    import wgpu
    from rendercanvas.offscreen import RenderCanvas

    gfx.renderers.wgpu.select_adapter(_choose_adapter(wgpu))
    canvas = RenderCanvas(size=(960, 400), pixel_ratio=1)
    renderer = gfx.renderers.WgpuRenderer(canvas, pixel_scale=1, ppaa="none")
    scene = gfx.Scene()
    geometry = gfx.sphere_geometry(1, 64, 32)
    for x, color in ((-2.6, (0.8, 0.2, 0.2)), (0.0, (0.9, 0.9, 0.9)), (2.6, (0.2, 0.5, 0.9))):
        mesh = gfx.Mesh(geometry, gfx.MeshPhongMaterial(color=color))
        mesh.local.position = (x, 0.0, 0.0)
        scene.add(mesh)
    point = gfx.PointLight()
    point.local.position = (-4.0, 4.0, 6.0)
    spot = gfx.SpotLight(angle=0.7)
    spot.local.position = (4.0, 5.0, 4.0)
    scene.add(point, spot, gfx.AmbientLight())
    camera = gfx.PerspectiveCamera(30.0, 960 / 400, depth_range=(0.1, 100.0))
    camera.local.position = (0.0, 1.0, 9.0)
    camera.look_at((0.0, 0.0, 0.0))
    canvas.request_draw(lambda: renderer.render(scene, camera))
    np.save(output, np.asarray(canvas.draw()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--worker", action="store_true",
                        help="measure in this interpreter (needs pygfx) and print JSON")
    parser.add_argument("--counts", type=int, nargs="+", default=[1, 10, 100])
    parser.add_argument("--frames", type=int, default=20,
                        help="timed frames per case, after 3 warm-up frames")
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--picture", type=Path, help="with --worker: draw the three-sphere "
                        "scene once into this .npy file and exit")
    args = parser.parse_args()
    if args.worker and args.picture:
        picture(args.picture)
        return
    if args.frames < 1 or args.size < 1 or min(args.counts) < 1:
        parser.error("--frames, --size and --counts must be positive")
    if not args.worker:
        print(pygfx_frame_times(args.counts, args.frames, args.size))
        return
    try:
        report = worker(args.counts, args.frames, args.size)
    except Exception as error:
        report = {"ok": False,
                  "error": f"pygfx could not be measured: {type(error).__name__}: {error}."}
    print(json.dumps(report), flush=True)


if __name__ == "__main__":
    main()
