#!/usr/bin/env python3
"""The editor's costs: CPU while its window sits idle, the interactive frame (the camera
orbiting) against the renderer alone, and the time from saving a .shlb to its new pixels
in the viewport. Prints markdown tables; run from the repository root:
`.venv/bin/python scripts/bench_editor.py`."""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import wgpu

from wgshlb.editor import navigation
from wgshlb.editor.app import WATCH_SECONDS, Editor
from wgshlb.editor.viewport import VIEWPORT_FORMAT
from wgshlb.editor.window import WINDOW_SIZE, run_editor
from wgshlb.language.cache import default_cache
from wgshlb.render.frame_data import projection_matrix, view_matrix
from wgshlb.render.renderer import FrameTarget, Renderer
from wgshlb.scene.model import Camera
from wgshlb.session import Session

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
from bench_language import cpu_name  # noqa: E402

XVFB = ["xvfb-run", "-a", "-s", "-screen 0 1400x900x24"]
WARMUP = 3
FPS = 60  # the window's max_fps: the pace the real loop draws at when asked to
CHANGED = 0.05  # a pixel channel moving by more than this shows the new shader
GIVE_UP = 10.0  # seconds to wait for a save's pixels in the offscreen editor
WINDOW_WATCH = 2.0  # seconds the real window is watched after a save
# The demo's shaders, the file each lives in, and the material drawn with it.
DEMO_SHADERS = {"Phong": ("phong.shlb", "phong"), "OrenNayar": ("orennayar.shlb", "orennayar"),
                "Toon": ("toon.shlb", "toon")}
# A save's new constant result: each differs from the one before by a full channel, so
# the sphere's middle pixel changes whatever it showed.
SAVE_COLORS = [(1.0, 0.0, 1.0), (0.0, 1.0, 0.0), (1.0, 1.0, 0.0), (0.0, 0.0, 1.0),
               (1.0, 0.0, 0.0)]


def print_table(header: list[str], rows: list[list[str]]) -> None:
    widths = [max(len(cell) for cell in column) for column in zip(header, *rows, strict=True)]
    for row in (header, ["-" * w for w in widths], *rows):
        print("| " + " | ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)) + " |")


def read_pixel(device: wgpu.GPUDevice, texture: wgpu.GPUTexture, x: int, y: int) -> np.ndarray:
    """One texel of an rgba16float texture (the viewport's format). Waits for the GPU, as
    every read does, at the cost of 8 bytes rather than the whole image."""
    data = device.queue.read_texture({"texture": texture, "origin": (x, y, 0)},
                                     {"bytes_per_row": 8}, (1, 1, 1))
    return np.frombuffer(data, np.float16).astype(np.float32)


def screen_point(camera: Camera, point: tuple[float, float, float], width: int,
                 height: int) -> tuple[int, int]:
    """The pixel (column, row from the top) a world point lands on."""
    view = view_matrix(camera)
    clip = projection_matrix(camera, width / height) @ view @ np.array([*point, 1.0])
    x, y = clip[:2] / clip[3]
    return int((x + 1) / 2 * width), int((1 - y) / 2 * height)


def save_constant(path: Path, color: tuple[float, float, float], nonce: float) -> None:
    """Rewrite a shipped shader so that its MainShader (the file's last function) returns
    `color`, saved as editors do: a temporary file renamed over the old one. `nonce`
    makes the source new to this run, so no cache of ours or Mesa's has compiled it."""
    text = path.read_text()
    head, _, tail = text.rpartition("return ")
    red, green, blue = color
    result = f"return vec4({red}, {green}, {blue + nonce:.6f}, 1.0)"
    temporary = path.with_name(f".{path.name}.tmp")
    temporary.write_text(head + result + tail[tail.index(";"):])
    os.replace(temporary, path)


def copy_assets(folder: Path) -> Path:
    """assets/ copied into `folder` (the latency runs rewrite its shaders); the demo
    scene's path there."""
    shutil.copytree(ROOT / "assets", folder / "assets")
    return folder / "assets" / "scenes" / "demo.toml"


# --- 1. idle: the real window, in a process of its own under Xvfb ---

def window_driver(folder: Path, settle: float, idle: float) -> None:
    """Runs in the Xvfb process: run_editor itself (the window, its loop and timers), the
    editor left alone for `idle` seconds after `settle`; then phong.shlb is saved and the
    viewport watched for WINDOW_WATCH seconds, with no input. Prints one JSON line."""
    from rendercanvas.glfw import loop

    session = Session.open(folder / "assets" / "scenes" / "demo.toml", default_cache())
    found: dict[str, object] = {}
    start: dict[str, float] = {}

    def window() -> tuple[object, Editor]:
        (canvas,) = loop.get_canvases()  # run_editor's, with its editor attached
        return canvas, canvas.editor  # type: ignore[attr-defined]

    def begin() -> None:
        _, editor = window()
        found.update(settle_frames=editor.frames,
                     settle_pending=editor.renderer.gpu_object_counts()["compiles_pending"])
        start.update(cpu=time.process_time(), wall=time.perf_counter(), frames=editor.frames)

    def end_idle_and_save() -> None:
        canvas, editor = window()
        found.update(cpu=time.process_time() - start["cpu"],
                     wall=time.perf_counter() - start["wall"],
                     frames=editor.frames - start["frames"])
        viewport = editor.viewport.target
        assert viewport is not None  # drawn while settling
        device = editor.renderer.device
        actor = session.actors[0]  # the Phong sphere
        point = screen_point(session.scene.camera, actor.position, viewport.width,
                             viewport.height)
        shader, before = actor.material.shader, read_pixel(device, viewport.image, *point)
        save_constant(folder / "assets" / "shaders" / "phong.shlb", SAVE_COLORS[0],
                      random.random() / 1000)
        start.update(saved=time.perf_counter(), frames=editor.frames)

        def watch() -> None:
            elapsed = time.perf_counter() - start["saved"]
            pixel = read_pixel(device, viewport.image, *point)
            changed = bool(np.abs(pixel - before).max() > CHANGED)
            if changed or elapsed >= WINDOW_WATCH:
                found.update(save_changed=changed, save_seconds=elapsed,
                             save_frames=editor.frames - start["frames"],
                             save_reloaded=actor.material.shader is not shader,
                             save_pending=editor.renderer.gpu_object_counts()[
                                 "compiles_pending"])
                canvas.close()  # type: ignore[attr-defined]
            else:
                loop.call_later(0.05, watch)

        watch()

    loop.call_later(settle, begin)
    loop.call_later(settle + idle, end_idle_and_save)
    run_editor(session)
    print(json.dumps(found))


def run_window(settle: float, idle: float) -> dict | str:
    """The window driver's findings, or why there are none."""
    if shutil.which("xvfb-run") is None:
        return "skipped: xvfb-run not found (install xvfb)"
    with tempfile.TemporaryDirectory() as folder:
        copy_assets(Path(folder))
        try:
            result = subprocess.run(
                [*XVFB, sys.executable, __file__, "--window-driver", folder,
                 "--settle-seconds", str(settle), "--idle-seconds", str(idle)],
                cwd=ROOT, capture_output=True, text=True, timeout=settle + idle + 120)
        except subprocess.TimeoutExpired:
            return f"failed: the window did not close within {settle + idle + 120:g} s"
    if result.returncode != 0:
        return f"failed (exit {result.returncode}): {result.stderr.strip()[-500:]}"
    return json.loads(result.stdout.strip().splitlines()[-1])


def idle_table(window: dict | str, settle: float) -> None:
    print(f"\n## 1. idle: `wgshlb edit` on assets/scenes/demo.toml (a copy), left alone\n\n"
          f"The real window: rendercanvas glfw under `{' '.join(XVFB)}`, update mode "
          f"ondemand, max_fps {FPS}; measured after {settle:g} s to settle. CPU is "
          "time.process_time() of the editor's process (all its threads; the idle compile "
          "worker process is not counted).\n")
    if isinstance(window, str):
        print(f"idle: {window}")
        return
    print_table(["idle s", "CPU s", "CPU % of one core", "frames drawn while idle",
                 "frames while settling", "compiles pending at the start"],
                [[f"{window['wall']:.1f}", f"{window['cpu']:.3f}",
                  f"{window['cpu'] / window['wall'] * 100:.1f}", f"{window['frames']}",
                  f"{window['settle_frames']}", f"{window['settle_pending']}"]])


# --- 2. the interactive frame ---

def grid_scene(count: int, distinct: bool) -> str:
    """A scene file of `count` spheres (tessellation 1, 80 triangles) on a square grid
    filling the view, alternately Phong and Toon: six materials in turn, or one each."""
    side = math.ceil(math.sqrt(count))
    distance = 1.5 * side * 2.5 / (2 * math.tan(math.radians(20))) + 2
    lines = [f"shaders = [{json.dumps(str(ROOT / 'assets' / 'shaders'))}]",
             "[camera]", "fov = 40.0", f"position = [0.0, 0.0, {distance}]",
             "near = 0.1", "far = 1000.0",
             "[[lights]]", 'type = "point"', f"position = [-3.0, 3.0, {distance}]"]
    materials = count if distinct else 6
    for index in range(materials):
        shader, key = ("Phong", "Diffuse") if index % 2 == 0 else ("Toon", "Base")
        color = f"[{(index % 7) / 7}, {(index % 5) / 5}, {(index % 3) / 3}, 1.0]"
        lines += [f"[materials.m{index}]", f'shader = "{shader}"', f"{key} = {color}"]
    for index in range(count):
        x = (index % side - (side - 1) / 2) * 2.5
        y = (index // side - (side - 1) / 2) * 2.5
        lines += ["[[actors]]", f'name = "s{index}"', 'mesh = "sphere"', "tessellation = 1",
                  f'material = "m{index % materials}"', f"position = [{x}, {y}, 0.0]"]
    return "\n".join(lines) + "\n"


def offscreen_editor(scene: Path) -> Editor:
    """An editor of the window's size on rendercanvas's offscreen canvas, its shaders
    compiled and its panels settled."""
    from rendercanvas.offscreen import RenderCanvas

    editor = Editor(Session.open(scene), RenderCanvas(size=WINDOW_SIZE))
    editor.state.select("actor", 0)
    editor.screenshot()
    return editor


def timed(function: Callable[[], object]) -> float:
    start = time.perf_counter()
    function()
    return time.perf_counter() - start


def frame_times(editor: Editor, frames: int) -> tuple[float, float, float]:
    """Median seconds of (the editor's orbiting frame, its frame with nothing changed,
    the renderer alone drawing the same orbit at the viewport's size), interleaved
    round by round so that drift on a busy machine hits all three alike."""
    session, renderer, canvas = editor.session, editor.renderer, editor.canvas
    viewport = editor.viewport.target
    assert viewport is not None  # drawn by offscreen_editor
    width, height = viewport.width, viewport.height
    texture = renderer.device.create_texture(
        size=(width, height, 1), format=VIEWPORT_FORMAT,
        usage=wgpu.TextureUsage.RENDER_ATTACHMENT | wgpu.TextureUsage.COPY_SRC)
    target = FrameTarget.of_texture(texture)
    camera = session.scene.camera

    def editor_frame() -> None:
        editor.move_camera("orbit", lambda c: navigation.orbit(c, 2, 0))
        canvas.draw()  # type: ignore[attr-defined]

    def renderer_frame() -> None:
        nonlocal camera
        camera = navigation.orbit(camera, 2, 0)
        plan = renderer.prepare(replace(session.scene, camera=camera), session.actors,
                                width, height)
        renderer.execute(plan, target)
        read_pixel(renderer.device, texture, width // 2, height // 2)

    samples: list[tuple[float, float, float]] = []
    for round_ in range(WARMUP + frames):
        times = (timed(editor_frame), timed(canvas.draw),  # type: ignore[attr-defined]
                 timed(renderer_frame))
        if round_ >= WARMUP:
            samples.append(times)
    orbit, unchanged, alone = (statistics.median(column) for column in zip(*samples,
                                                                          strict=True))
    return orbit, unchanged, alone


def frame_table(counts: list[int], kinds: list[str], frames: int) -> None:
    print(f"\n## 2. interactive frame: the camera orbits 2 px a frame "
          f"(offscreen editor, {WINDOW_SIZE[0]}x{WINDOW_SIZE[1]})\n\n"
          "- editor: `move_camera(orbit)` + `canvas.draw()`: the UI built and drawn, the "
          "viewport re-rendered. The offscreen canvas presents by a synchronous download "
          "of the whole window, which waits for the GPU.\n"
          "- UI only: `canvas.draw()` with nothing changed (the viewport not re-rendered).\n"
          "- renderer: `prepare` + `execute` of the same orbit into an rgba16float "
          "FrameTarget of the viewport's size (the editor's renderer), then a 1-pixel "
          "`read_texture`, which waits for the GPU; no full readback.\n"
          f"- median of {frames} rounds after {WARMUP} warm-up; spheres of tessellation 1, "
          "Phong and Toon alternating; materials: 'few' is 6 shared, 'distinct' one per "
          "actor.\n")
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for count in counts:
            for kind in kinds:
                scene = Path(folder) / f"grid{count}{kind}.toml"
                scene.write_text(grid_scene(count, kind == "distinct"))
                editor = offscreen_editor(scene)
                try:
                    orbit, unchanged, alone = frame_times(editor, frames)
                    viewport = editor.viewport.target
                    assert viewport is not None
                    size = f"{viewport.width}x{viewport.height}"
                finally:
                    editor.close()
                rows.append([f"{count}", kind, size, f"{orbit * 1000:.1f}",
                             f"{unchanged * 1000:.1f}", f"{alone * 1000:.1f}",
                             f"{orbit / alone:.2f}"])
    print_table(["actors", "materials", "viewport", "editor ms", "UI only ms", "renderer ms",
                 "editor / renderer"], rows)


# --- 3. from a save to the pixels ---

def paced_draw(canvas: object) -> float:
    """One frame at the real loop's pace (at most FPS a second); when it was drawn."""
    start = time.perf_counter()
    canvas.draw()  # type: ignore[attr-defined]
    drawn = time.perf_counter()
    time.sleep(max(0.0, 1 / FPS - (drawn - start)))
    return drawn


def save_latencies(editor: Editor, shader_file: Path, material: str, saves: int,
                   chance: random.Random) -> list[tuple[float | None, float | None, int]]:
    """Per save: (seconds to the reload, seconds to the new pixels, frames drawn), None
    where it did not happen within GIVE_UP seconds. A frame is drawn every 1/FPS s,
    asked for or not (the real window draws only when asked: see its row), and the
    benchmark marks nothing changed: the editor must notice the save itself."""
    session, canvas = editor.session, editor.canvas
    device = editor.renderer.device
    viewport = editor.viewport.target
    assert viewport is not None  # drawn by offscreen_editor
    actor = next(a for a in session.actors if a.material is session.materials[material])
    point = screen_point(session.scene.camera, actor.position, viewport.width,
                         viewport.height)
    found = []
    for index in range(saves):
        # Frames for a random part of a second first: the save then falls at a random
        # point of the watcher's period, as a user's does.
        settle_until = time.perf_counter() + 0.3 + chance.random() * 0.3
        while paced_draw(canvas) < settle_until:
            pass
        shader = session.materials[material].shader
        before = read_pixel(device, viewport.image, *point)
        save_constant(shader_file, SAVE_COLORS[index % len(SAVE_COLORS)],
                      chance.random() / 1000)
        saved = time.perf_counter()
        reloaded: float | None = None
        frames = 0
        while True:
            drawn = paced_draw(canvas)
            frames += 1
            if reloaded is None and session.materials[material].shader is not shader:
                reloaded = drawn - saved
            if np.abs(read_pixel(device, viewport.image, *point) - before).max() > CHANGED:
                found.append((reloaded, drawn - saved, frames))
                break
            if drawn - saved > GIVE_UP:
                found.append((reloaded, None, frames))
                break
    return found


def milliseconds(value: float | None) -> str:
    return "-" if value is None else f"{value * 1000:.0f}"


def latency_table(saves: int, window: dict | str) -> None:
    print(f"\n## 3. from saving a .shlb to its new pixels (demo scene, offscreen editor "
          f"{WINDOW_SIZE[0]}x{WINDOW_SIZE[1]})\n\n"
          "Each save rewrites the shader's result to a new constant color (temporary file "
          "+ os.replace); then `canvas.draw()` runs at up to "
          f"{FPS} fps, whether or not the editor asks for a frame, with no `changed()` "
          "from the benchmark, until the viewport's pixel "
          "at the sphere's middle changes (a 1-pixel read of the viewport texture after "
          f"each frame). Latency: from the save to the end of that frame's draw. The "
          f"watcher polls every WATCH_SECONDS = {WATCH_SECONDS} s, part of the latency. "
          "'reload' is the end of the frame in which the Session moved the material to the "
          "new shader; the compile, the pipeline and the draw follow.\n")
    chance = random.Random()
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        editor = offscreen_editor(copy_assets(Path(folder)))
        try:
            for shader, (file, material) in DEMO_SHADERS.items():
                found = save_latencies(editor, Path(folder) / "assets" / "shaders" / file,
                                       material, saves, chance)
                pixels = [p for _, p, _ in found if p is not None]
                reloads = [r for r, _, _ in found if r is not None]
                rows.append([
                    shader, file,
                    milliseconds(statistics.median(reloads) if reloads else None),
                    milliseconds(statistics.median(pixels) if pixels else None),
                    ", ".join(milliseconds(p) for _, p, _ in found),
                    f"{statistics.median(f for _, _, f in found):g}",
                    f"{len(pixels)}/{len(found)}"])
        finally:
            editor.close()
    print_table(["shader", "file", "reload ms (median)", "pixels ms (median)",
                 "pixels ms, each save", "frames (median)", "seen"], rows)
    print("\nThe real window after the idle run (section 1): phong.shlb saved the same way, "
          f"then watched for {WINDOW_WATCH:g} s with no input:")
    if isinstance(window, str):
        print(f"  {window}")
    else:
        seen = (f"new pixels after {window['save_seconds'] * 1000:.0f} ms (checked every "
                "50 ms)" if window["save_changed"]
                else f"no new pixels within {window['save_seconds']:.2f} s")
        print(f"  {seen}; frames drawn: {window['save_frames']}, shader reloaded: "
              f"{window['save_reloaded']}, compiles pending: {window['save_pending']}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--idle-seconds", type=float, default=10.0)
    parser.add_argument("--settle-seconds", type=float, default=3.0,
                        help="for the window's first frames and shader compiles")
    parser.add_argument("--counts", type=int, nargs="+", default=[100, 1000])
    parser.add_argument("--materials", nargs="+", choices=["few", "distinct"],
                        default=["few", "distinct"])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--saves", type=int, default=5, help="per shader")
    parser.add_argument("--window-driver", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.window_driver is not None:
        window_driver(args.window_driver, args.settle_seconds, args.idle_seconds)
        return

    with Renderer(isolate=False) as renderer:  # the adapter the editor's renderer gets
        adapter = renderer.device.adapter.info
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores, adapter: {adapter['device']} "
          f"({adapter['description']})")
    window = run_window(args.settle_seconds, args.idle_seconds)
    idle_table(window, args.settle_seconds)
    frame_table(args.counts, args.materials, args.frames)
    latency_table(args.saves, window)


if __name__ == "__main__":
    main()
