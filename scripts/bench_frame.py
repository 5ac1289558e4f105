#!/usr/bin/env python3
"""Median frame time for N actors, each with its own material and all sharing one, with
materials batched per shader (the default) and bound one by one (and textured materials
among 1, 10 or 1,000 images), broken into update /
encode / submit / GPU+readback; against the same draws issued by a bare wgpu loop, by a
naive loop as the seed does it (set the pipeline, rewrite and bind the material for every
actor, every frame), and by pygfx. Then level of detail: the 1,000-sphere grid at auto
against fixed levels, frame time and error against level 7. Run through scripts/run.sh's
environment: `.venv/bin/python scripts/bench_frame.py`."""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import wgpu

from wgshlb.glsl.bindings import MATERIAL_GROUP
from wgshlb.language.library import load_library
from wgshlb.material import Material
from wgshlb.render.renderer import (
    BINDINGS,
    DrawCommand,
    FramePlan,
    FrameStats,
    FrameTarget,
    Renderer,
    encode_draws,
)
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import builtin_mesh
from wgshlb.scene.model import Camera, Light, Scene

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
from bench_language import cpu_name  # noqa: E402

sys.path.insert(0, str(ROOT / "tests"))
from sphere_scene import interior  # noqa: E402

WARMUP = 3


def grid_scene(count: int, shared: bool, visible: int | None = None,
               level: int | None = 1) -> tuple[Scene, list[RenderActor]]:
    """`count` spheres (80 triangles: level 1) on a square grid that fills the view; the
    same layout bench_pygfx.py builds. With `visible`, the camera frames only that many
    and the others lie outside the frustum; `level` None: auto level of detail."""
    side = math.ceil(math.sqrt(count if visible is None else visible))
    distance = 1.5 * side * 2.5 / (2 * math.tan(math.radians(20))) + 2
    scene = Scene(camera=Camera(fov=40.0, position=(0.0, 0.0, distance), near=0.1, far=1000.0),
                  lights=[Light(type="point", position=(-3.0, 3.0, distance))])
    phong = load_library([ROOT / "assets/shaders"]).shaders["Phong"]
    mesh = builtin_mesh("sphere", level)
    one = Material(phong)
    actors = []
    for i in range(count):
        material = one if shared else Material(phong)
        if not shared:
            material["Diffuse"] = ((i % 7) / 7, (i % 5) / 5, (i % 3) / 3, 1.0)
        row = i // side
        position = ((i % side - (side - 1) / 2) * 2.5, (row - (side - 1) / 2) * 2.5, 0.0)
        if visible is not None and i >= visible:  # off-screen: far to the side
            position = (1000.0 + (i % side) * 2.5, row * 2.5, 0.0)
        actors.append(RenderActor(f"s{i}", mesh, f"sphere:{level}", material, position,
                                  lod="sphere" if level is None else None))
    return scene, actors


def median(function: Callable[[], object], frames: int) -> float:
    for _ in range(WARMUP):
        function()
    times = []
    for _ in range(frames):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def begin_pass(renderer: Renderer, target: FrameTarget,
               plan: FramePlan) -> tuple[wgpu.GPUCommandEncoder, wgpu.GPURenderPassEncoder]:
    encoder = renderer.device.create_command_encoder()
    return encoder, renderer.begin_pass(encoder, target, plan.background)


def finish(renderer: Renderer, target: FrameTarget, encoder: wgpu.GPUCommandEncoder) -> None:
    renderer.device.queue.submit([encoder.finish()])
    renderer.device.queue.read_texture({"texture": target.image},
                                       {"bytes_per_row": target.width * 16},
                                       (target.width, target.height, 1))


def planned_draws(renderer: Renderer, plan: FramePlan, target: FrameTarget) -> list[DrawCommand]:
    """The draws our renderer makes of `plan`, its buffers written."""
    stats = FrameStats()
    renderer.upload(plan, stats)
    if renderer.batched:
        renderer.upload_records(plan, stats)
    return renderer.draw_commands(plan, target, stats)


def bare_frame(renderer: Renderer, plan: FramePlan, target: FrameTarget,
               draws: list[DrawCommand]) -> None:
    """The draws our renderer planned, issued with nothing else around them."""
    encoder, pass_ = begin_pass(renderer, target, plan)
    encode_draws(pass_, draws)
    pass_.end()
    finish(renderer, target, encoder)


def naive_frame(renderer: Renderer, plan: FramePlan, target: FrameTarget,
                actors: list[RenderActor]) -> None:
    """The seed's loop: per actor, every frame, select the program, rewrite and bind the
    material, draw it alone."""
    encoder, pass_ = begin_pass(renderer, target, plan)
    stats = FrameStats()
    queue = renderer.device.queue
    for index, actor in enumerate(actors):
        pass_.set_pipeline(renderer.pipeline_for(actor.material, target.format, 1, stats))
        binding = renderer.material_binding(actor.material, stats)
        queue.write_buffer(binding.buffer, 0, actor.material.tobytes())
        pass_.set_bind_group(MATERIAL_GROUP, binding.bind_group)
        mesh = renderer.mesh_buffers(actor.mesh_key, actor.mesh)
        pass_.set_vertex_buffer(0, mesh.vertices)
        pass_.set_index_buffer(mesh.indices, wgpu.IndexFormat.uint32)
        pass_.draw_indexed(mesh.index_count, 1, 0, 0, index)
    pass_.end()
    finish(renderer, target, encoder)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--counts", type=int, nargs="+", default=[1, 10, 100, 1000, 10000])
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--no-pygfx", action="store_true", help="skip the pygfx comparison")
    parser.add_argument("--lod-size", type=int, default=512,
                        help="the level-of-detail table's image size: its spheres need "
                             "interior pixels to compare")
    args = parser.parse_args()

    renderers = {binding: Renderer(isolate=False, binding=binding) for binding in BINDINGS}
    renderer = renderers["batched"]
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores, adapter: "
          f"{renderer.device.adapter.info['device']}; {args.size}x{args.size}, median of "
          f"{args.frames} frames after {WARMUP} warm-up; 'ours' frames are unchanged ones; "
          f"naive: the seed's loop, with materials bound one by one")
    pygfx: dict | str = "skipped (--no-pygfx)"
    if not args.no_pygfx:
        from bench_pygfx import pygfx_frame_times
        pygfx = pygfx_frame_times(args.counts, args.frames, args.size)
    header = (f"{'actors':>6} {'materials':>9} {'binding':>12} | {'ours ms':>8} {'update':>7} "
              f"{'encode':>7} {'submit':>7} {'gpu+rb':>7} {'draws':>6} | {'bare ms':>8} "
              f"{'ours/bare':>9} | {'naive ms':>8} {'naive/ours':>10} | {'pygfx ms':>8} "
              f"{'pygfx/ours':>10}")
    print(header)
    print("-" * len(header))
    for count in args.counts:
        for shared, (binding, renderer) in ((s, b) for s in (False, True)
                                            for b in renderers.items()):
            scene, actors = grid_scene(count, shared)
            size = args.size
            parts: list = []

            def ours(scene: Scene = scene, actors: list = actors, parts: list = parts,
                     renderer: Renderer = renderer) -> None:
                parts.append(renderer.render(scene, actors, args.size, args.size))

            total = median(ours, args.frames)
            keep = [frame.times for frame in parts[WARMUP:]]
            update, encode, submit, readback = (
                statistics.median(getattr(t, name) for t in keep) * 1000
                for name in ("update", "encode", "submit", "gpu_readback"))
            draws = parts[-1].stats.draws
            plan = renderer.prepare(scene, actors, size, size)
            target = renderer.offscreen_target(size, size)
            commands = planned_draws(renderer, plan, target)
            bare = median(lambda plan=plan, target=target, commands=commands,
                          renderer=renderer: bare_frame(renderer, plan, target, commands),
                          args.frames)
            single = renderers["per-material"]
            naive = median(lambda actors=actors, single=single, scene=scene, size=size:
                           naive_frame(single, single.prepare(scene, actors, size, size),
                                       single.offscreen_target(size, size), actors),
                           args.frames)
            mode = "shared" if shared else "distinct"
            theirs = pygfx.get(count, {}).get(mode) if isinstance(pygfx, dict) else None
            pygfx_cells = (f"{theirs * 1000:>8.2f} {theirs / total:>10.2f}" if theirs
                           else f"{'-':>8} {'-':>10}")
            print(f"{count:>6} {mode:>9} {binding:>12} | {total * 1000:>8.2f} {update:>7.2f} "
                  f"{encode:>7.2f} {submit:>7.2f} {readback:>7.2f} {draws:>6} | "
                  f"{bare * 1000:>8.2f} {total / bare:>9.2f} | {naive * 1000:>8.2f} "
                  f"{naive / total:>10.2f} | {pygfx_cells}", flush=True)
    if isinstance(pygfx, str):
        print(f"pygfx: {pygfx}")
    renderer = renderers["batched"]
    cpu_cost(renderer, args.frames)
    culling_and_instancing(renderer, args.size, args.frames)
    texture_batches(renderer, args.size, args.frames)
    bind_group_cost(renderers["per-material"], args.size, args.frames)
    theirs = None
    if not args.no_pygfx:  # at the table's own size
        from bench_pygfx import pygfx_frame_times
        measured = pygfx_frame_times([1000], args.frames, args.lod_size)
        theirs = measured.get(1000, {}).get("distinct") if isinstance(measured, dict) else None
    level_of_detail(renderer, args.lod_size, args.frames, theirs)


def culling_and_instancing(renderer: Renderer, size: int, frames: int) -> None:
    """10,000 actors: all in view or 90% off-screen, distinct or shared material and mesh.
    Every timed frame is one where nothing changed: it uploads nothing."""
    print(f"\nculling and instancing, 10,000 actors, unchanged frames ({size}x{size}):")
    header = (f"{'materials':>9} {'in view':>8} | {'frame ms':>9} {'draws':>6} {'culled':>7} "
              f"{'instanced':>9} {'uploaded B':>10}")
    print(header)
    print("-" * len(header))
    for shared in (False, True):
        for visible in (10000, 1000):
            scene, actors = grid_scene(10000, shared, visible)
            last: list = []

            def frame(scene: Scene = scene, actors: list = actors, last: list = last) -> None:
                last[:] = [renderer.render(scene, actors, size, size).stats]

            total = median(frame, frames)
            stats = last[0]
            mode = "shared" if shared else "distinct"
            print(f"{mode:>9} {visible:>8} | {total * 1000:>9.2f} {stats.draws:>6} "
                  f"{stats.actors_culled:>7} {stats.instanced_groups:>9} "
                  f"{stats.bytes_uploaded:>10}", flush=True)


def frame_changes(scene: Scene, actors: list[RenderActor]) -> dict[str, Callable[[], object]]:
    """What changes between two frames of cpu_cost, each call a new value."""
    step = iter(range(1, 10**6))
    moved, edited = actors[len(actors) // 2], actors[len(actors) // 3].material

    def every_actor() -> None:
        offset = next(step) * 1e-2
        for actor in actors:
            actor.position = (actor.position[0], actor.position[1], offset)

    return {
        "nothing": lambda: None,
        "one actor moved": lambda: setattr(moved, "position", (next(step) * 1e-4, 0.0, 0.0)),
        "one material edited": lambda: edited.set("Shine", float(next(step) % 100)),
        "camera moved": lambda: setattr(scene.camera, "position", (
            next(step) * 1e-3, 0.0, scene.camera.position[2])),
        "every actor moved": every_actor,
    }


def cpu_cost(renderer: Renderer, frames: int) -> None:
    """The CPU side of a frame (update + encode) at 100 and 10,000 actors of distinct
    materials, batched, by what changed since the frame before: the planner keeps the
    actors as arrays and reads again only what moved (render/actor_table.py)."""
    print("\nframe CPU cost, distinct materials, batched (update + encode, 64x64, median):")
    header = (f"{'actors':>6} {'change':>22} | {'update ms':>9} {'encode ms':>9} "
              f"{'sum ms':>7} {'uploaded B':>10}")
    print(header)
    print("-" * len(header))
    for count in (100, 10000):
        scene, actors = grid_scene(count, False)
        changes = frame_changes(scene, actors)
        for name, change in changes.items():
            kept: list = []
            for _ in range(WARMUP + frames):
                change()
                kept.append(renderer.render(scene, actors, 64, 64))
            kept = kept[WARMUP:]
            update, encode = (statistics.median(getattr(f.times, part) for f in kept) * 1000
                              for part in ("update", "encode"))
            uploaded = int(statistics.median(f.stats.bytes_uploaded for f in kept))
            print(f"{count:>6} {name:>22} | {update:>9.2f} {encode:>9.2f} "
                  f"{update + encode:>7.2f} {uploaded:>10}", flush=True)


def texture_batches(renderer: Renderer, size: int, frames: int) -> None:
    """1,000 distinct materials of one textured shader: sharing one image, or among 10 or
    1,000 images. Batches split by their set of textures: a draw per image."""
    print(f"\ntextures, 1,000 spheres, distinct materials of TexturedPhong ({size}x{size}):")
    header = f"{'images':>7} | {'frame ms':>9} {'draws':>6} {'textures':>9}"
    print(header)
    print("-" * len(header))
    shader = load_library([ROOT / "assets/shaders"]).shaders["TexturedPhong"]
    for images in (1, 10, 1000):
        pictures = [np.full((4, 4, 4), (i % 256, i // 256, 160, 255), np.uint8)
                    for i in range(images)]
        scene, actors = grid_scene(1000, False)
        for index, actor in enumerate(actors):
            actor.material = Material(shader)
            actor.material["albedoMap"] = pictures[index % images]
        last: list = []

        def frame(scene: Scene = scene, actors: list = actors, last: list = last) -> None:
            last[:] = [renderer.render(scene, actors, size, size).stats]

        total = median(frame, frames)
        print(f"{images:>7} | {total * 1000:>9.2f} {last[0].draws:>6} "
              f"{renderer.gpu_object_counts()['textures']:>9}", flush=True)


def bind_group_cost(renderer: Renderer, size: int, frames: int) -> None:
    """Where the GPU time of 1,000 distinct materials goes: the same 1,000 draws replayed
    with their 1,000 material bind groups, and with only the first one bound."""
    scene, actors = grid_scene(1000, False)
    plan = renderer.prepare(scene, actors, size, size)
    target = renderer.offscreen_target(size, size)
    draws = planned_draws(renderer, plan, target)
    switching = median(lambda: bare_frame(renderer, plan, target, draws), frames)
    groups = [draw.bind_group for draw in draws]
    for draw in draws[1:]:
        draw.bind_group = None
    one_group = median(lambda: bare_frame(renderer, plan, target, draws), frames)
    print(f"\n1,000 draws of distinct materials, bare loop ({size}x{size}): "
          f"{switching * 1000:.2f} ms with a bind-group switch per draw, "
          f"{one_group * 1000:.2f} ms with one group bound: "
          f"{(switching - one_group) / len(groups) * 1e6:.1f} us per switch")


def interior_error(image: np.ndarray, reference: np.ndarray) -> float:
    """The largest difference over the pixels both cover, one in from either outline
    (tests/sphere_scene.fair also leaves out jumps; on spheres 8 pixels across every
    highlight's gradient counts as one, which would leave nothing to compare)."""
    inner = interior(reference, image)
    return float(np.abs(image - reference)[inner][:, :3].max()) if inner.any() else 0.0


def level_of_detail(renderer: Renderer, size: int, frames: int,
                    pygfx_seconds: float | None) -> None:
    """The 1,000-sphere grid, distinct materials: auto level of detail against fixed
    levels, each frame's time and its error against level 7 (rendered once: 20 million
    triangles take lavapipe over a minute)."""
    print(f"\nlevel of detail, 1,000 spheres, distinct materials ({size}x{size}; error "
          f"one pixel in from the outlines):")
    header = (f"{'tessellation':>12} | {'frame ms':>9} {'draws':>6} {'max error':>10} "
              f"{'in steps':>9} | {'pygfx/ours':>10}")
    print(header)
    print("-" * len(header))
    clear = (0.0, 0.0, 0.0, 0.0)  # a transparent background tells the spheres' pixels
    scene, reference_actors = grid_scene(1000, False, level=7)
    reference = renderer.render(replace(scene, background=clear), reference_actors, size,
                                size).image
    for level in (None, 1, 3, 5):
        scene, actors = grid_scene(1000, False, level=level)
        scene = replace(scene, background=clear)
        last: list = []

        def frame(scene: Scene = scene, actors: list = actors, last: list = last) -> None:
            last[:] = [renderer.render(scene, actors, size, size)]

        total = median(frame, frames)
        error = interior_error(last[0].image, reference)
        ratio = f"{pygfx_seconds / total:>10.2f}" if pygfx_seconds else f"{'-':>10}"
        name = "auto" if level is None else f"level {level}"
        print(f"{name:>12} | {total * 1000:>9.2f} {last[0].stats.draws:>6} {error:>10.2e} "
              f"{error * 255:>9.2f} | {ratio}", flush=True)


if __name__ == "__main__":
    main()
