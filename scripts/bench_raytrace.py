#!/usr/bin/env python3
"""The compute-shader ray tracer (wgshlb/render/raytracer.py) against Embree, in the same
run, on the same triangles and the same rays. Run from the repository root:

    .venv/bin/python scripts/bench_raytrace.py [--frames N] [--size W H] [--no-embree]
                                               [--quick]

Embree comes from PyPI's `embreex` (Embree 4) in its own venv, `.bench-venv/embree`, made
with `python3 -m venv` and filled by pip on first use; this file runs there as a worker
(`--embree-worker JOBS.json`), reads the triangles and rays from .npy files and prints one
JSON line. Without embreex the Embree columns say why, never a number.

Tables:

1. BVH build: icospheres (`builtin_mesh("sphere", level)`, 20 * 4^level triangles) at
   levels 5..8 (20,480 .. 1,310,720 triangles). Ours: `triangle_bounds` + `build_bvh`
   (what `mesh_bvh` does, numpy on one core), median of up to 3 builds. Embree: a new
   scene, `TriangleMesh` from the same (T, 3, 3) float32 triangles and the commit (the
   first `run`, one ray), on a device made once beforehand; median of as many builds.
   Goal: 1M triangles (level 8's first 1,000,000; the whole level is 1.31M) under 2 s.
2. Primary rays: each shipped scene (`assets/scenes/*.toml`) at its own size and a
   1.31M-triangle sphere filling a 640x480 view, one ray a pixel from `camera_rays`.
   Ours "total": `RayTracer(isolate=False).trace_rays` (builds the top level, uploads the
   whole scene and the rays, runs the trace kernel, reads the hits back), median of
   `--frames` calls after one warm-up. Ours "kernel": the trace kernel's dispatch alone on
   buffers already uploaded, submit and wait (a 32-byte readback), median likewise, its
   runs taken in turn with trace_rays' so that both see the same machine (it
   reads the tracer's private pipeline and layouts; the hits it leaves are checked
   against trace_rays'). Embree: the same rays in view space (the triangles carried
   into view space by each actor's model-view matrix, all in one flat TriangleMesh: no
   instancing), origin moved to t = near, tfar = far - near; `scene.run(...,
   output=1)`: embreex's loop of rtcIntersect1, one ray at a time on one core. Hit
   counts are compared, and t where both hit. Goal: ours within 3x of Embree's rate.
3. Shadow rays: from each of ours primary hits (the point interpolated on the hit
   triangle in view space, as the shading kernel does) towards each light that reaches
   it (lights_sent; a spot's cone and a light's range as lighting.glsl's lightVector
   decides), started off the surface along the triangle's face normal on the light's
   side by 1e-4 * max(1, |P|), tmax the light's distance less that step (a directional
   light: 3.4e38), as trace_shade.glsl's wgshlb_unshadowed. Ours "rays": those rays
   through `trace_rays` (its kernel is closest-hit, no early exit: more work than an
   occlusion test), total and kernel alone as in 2. Ours "in shading": median
   `render` with shadows minus without (bounces 0 both) over the shadow-ray count: the
   shading kernels' own any-hit rays, assuming one a hit and light. Embree: `scene.run(
   ..., query="OCCLUDED")` (rtcOccluded1, one core). Occluded counts compared.
4. Frame time: each shipped scene at its own size (or --size), median of `--frames`
   frames after one warm-up: `Renderer(isolate=False).render` (the rasterizer, MSAA 1,
   readback included) against `RayTracer(shadows=False, bounces=0).render` and
   `RayTracer().render` (shadows, 1 bounce, the scene's reflectivity), the three in turn,
   all on one device; "rays": the full trace's camera and reflected rays (not shadows).

`--quick` (a smoke run): sizes a quarter, BVH levels 5 and 6, the big sphere at level 6,
at most 2 frames.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from peer_venv import ensure_venv, run_worker

if TYPE_CHECKING:
    import wgpu

    from wgshlb.render.raytracer import RayTracer
    from wgshlb.scene.build import RenderActor
    from wgshlb.scene.model import Scene

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = Path(__file__).resolve()
VENV = ROOT / ".bench-venv" / "embree"
WORKER_TIMEOUT_S = 1800
BVH_LEVELS = (5, 6, 7, 8)
BIG_LEVEL = 8
BIG_SIZE = (640, 480)
BVH_REPEATS = 3
SHADOW_FAR = 3.4e38
T_TOLERANCE = 1e-3  # relative: where both hit, a t further apart counts as a disagreement


# --------------------------------------------------------------------------- Embree venv


def _log(message: str) -> None:
    print(f"bench_raytrace: {message}", file=sys.stderr, flush=True)


def ensure_embree_venv() -> Path | str:
    """The Embree venv's python, made and filled with pip the first time; or why not."""
    return ensure_venv("embree", ["embreex", "numpy"],
                       "numpy, embreex.rtcore_scene, embreex.mesh_construction", _log)


def run_embree(jobs: list[dict[str, Any]], workdir: Path) -> dict[str, Any] | str:
    """Run the worker on `jobs` in the Embree venv: {"embree": version, "results": {name:
    result}}, or why not. Never raises."""
    try:
        python = ensure_embree_venv()
        if isinstance(python, str):
            return python
        manifest = workdir / f"jobs{len(list(workdir.glob('jobs*.json')))}.json"
        manifest.write_text(json.dumps({"jobs": jobs}))
        return run_worker("Embree", [str(python), str(SCRIPT), "--embree-worker",
                                     str(manifest)], WORKER_TIMEOUT_S)
    except Exception as error:  # a bench reports, never stops
        return f"Embree could not be measured: {type(error).__name__}: {error}."


# --------------------------------------------------------------------------- worker side


def _worker_scene(rtcs: Any, device: Any, triangles: np.ndarray) -> tuple[Any, float, float]:
    """A committed Embree scene of the triangles, the seconds of its TriangleMesh and of
    its commit (embreex commits on the first run: one ray, which costs nothing beside)."""
    from embreex.mesh_construction import TriangleMesh

    start = time.perf_counter()
    try:
        scene = rtcs.EmbreeScene(device, robust=False)
    except TypeError:
        scene = rtcs.EmbreeScene(device)
    TriangleMesh(scene, triangles)
    made = time.perf_counter()
    scene.run(np.zeros((1, 3), np.float32), np.array([[0.0, 0.0, -1.0]], np.float32))
    return scene, made - start, time.perf_counter() - made


def _worker_job(rtcs: Any, device: Any, job: dict[str, Any]) -> dict[str, Any]:
    triangles = np.ascontiguousarray(np.load(job["triangles"]), np.float32)
    repeats = int(job["repeats"])
    if job["kind"] == "build":
        parts = []
        for _ in range(repeats):
            _scene, mesh_s, commit_s = _worker_scene(rtcs, device, triangles)
            parts.append((mesh_s + commit_s, mesh_s, commit_s))
            del _scene
        total = statistics.median(p[0] for p in parts)
        chosen = min(parts, key=lambda p: abs(p[0] - total))
        return {"seconds": total, "mesh_s": chosen[1], "commit_s": chosen[2]}
    scene, _, _ = _worker_scene(rtcs, device, triangles)
    sets: dict[str, Any] = {}
    for ray_set in job["sets"]:
        origins = np.ascontiguousarray(np.load(ray_set["origins"]), np.float32)
        directions = np.ascontiguousarray(np.load(ray_set["directions"]), np.float32)
        tfar = np.ascontiguousarray(np.load(ray_set["tfar"]), np.float32)
        occluded = ray_set["query"] == "OCCLUDED"
        times, result = [], None
        for _ in range(repeats + 1):  # the first a warm-up
            dists = tfar.copy()  # run writes the hits' t into it
            start = time.perf_counter()
            if occluded:
                result = scene.run(origins, directions, dists=dists, query="OCCLUDED")
            else:
                result = scene.run(origins, directions, dists=dists, output=1)
            times.append(time.perf_counter() - start)
        if occluded:
            hit = np.asarray(result) == 0
            t = np.zeros(len(hit), np.float32)
        else:
            hit = np.asarray(result["geomID"]) != -1
            t = np.asarray(result["tfar"], np.float32)
        np.save(ray_set["out"], np.stack([hit.astype(np.float32), t], axis=1))
        sets[ray_set["name"]] = {"seconds": statistics.median(times[1:]),
                                 "rays": len(origins)}
    return {"sets": sets}


def embree_worker(manifest: Path) -> dict[str, Any]:
    from importlib.metadata import version

    from embreex import rtcore as rtc
    from embreex import rtcore_scene as rtcs

    device = rtc.EmbreeDevice()
    jobs = json.loads(manifest.read_text())["jobs"]
    results: dict[str, Any] = {}
    for job in jobs:
        try:
            results[job["name"]] = _worker_job(rtcs, device, job)
        except Exception as error:
            results[job["name"]] = {"error": f"{type(error).__name__}: {error}"}
    return {"ok": True, "embree": f"embreex {version('embreex')}", "results": results}


# --------------------------------------------------------------------------- bench side


def interleaved_medians(functions: list[Callable[[], object]], frames: int) -> list[float]:
    """Median seconds of each function, after a warm-up of each, the timed runs taken in
    turn so that all see the same machine."""
    for function in functions:
        function()
    times: list[list[float]] = [[] for _ in functions]
    for _ in range(frames):
        for function, kept in zip(functions, times, strict=True):
            start = time.perf_counter()
            function()
            kept.append(time.perf_counter() - start)
    return [statistics.median(kept) for kept in times]


def view_of(scene: Scene) -> np.ndarray:
    from wgshlb.render.frame_data import view_matrix

    camera = scene.camera
    return view_matrix(camera)


def view_triangles(scene: Scene, actors: list[RenderActor]) -> np.ndarray:
    """(T, 3, 3) float32: every visible actor's triangles in view space, as the tracer
    places them (it leaves out actors whose model-view is flat)."""
    from wgshlb.render.frame_data import model_matrices

    drawn = [a for a in actors if a.visible]
    if not drawn:
        return np.zeros((0, 3, 3), np.float32)
    models = model_matrices(np.array([a.position for a in drawn], np.float64),
                            np.array([a.rotation for a in drawn], np.float64),
                            np.array([a.scale for a in drawn], np.float64))
    model_view = view_of(scene) @ models
    parts = []
    for actor, matrix in zip(drawn, model_view, strict=True):
        if abs(np.linalg.det(matrix[:3, :3])) <= 1e-30:
            continue
        points = actor.mesh.positions.astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
        parts.append(points[actor.mesh.indices.reshape(-1, 3)].astype(np.float32))
    return np.concatenate(parts) if parts else np.zeros((0, 3, 3), np.float32)


def sphere_triangles(level: int) -> np.ndarray:
    from wgshlb.scene.meshes import builtin_mesh

    mesh = builtin_mesh("sphere", level)
    return np.ascontiguousarray(mesh.positions[mesh.indices.reshape(-1, 3)], np.float32)


@dataclass
class Case:
    """One scene of tables 2 and 3, as measured here."""

    name: str
    scene: Scene
    actors: list[RenderActor]
    size: tuple[int, int]
    triangles: np.ndarray = field(repr=False)
    rays: np.ndarray = field(repr=False)
    hits: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 6)))
    shadow_rays: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 12)))
    shadow_hits: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 6)))
    ours: dict[str, Any] = field(default_factory=dict)


def kernel_dispatch(tracer: RayTracer, rays: np.ndarray
                    ) -> tuple[Callable[[], None], Callable[[], int]]:
    """The trace kernel alone over `rays`, on the scene of the tracer's last trace_rays,
    its buffers already uploaded: a function that dispatches, submits and waits (a 32-byte
    readback), and one that counts the hits it left."""
    import wgpu

    frame = tracer.last_frame
    if frame is None:
        raise RuntimeError("no frame traced")
    device: wgpu.GPUDevice = tracer.device
    count = len(rays)
    storage = wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_DST | wgpu.BufferUsage.COPY_SRC
    rays_buffer = device.create_buffer_with_data(
        data=np.ascontiguousarray(rays, np.float32).tobytes(), usage=storage)
    hits_buffer = device.create_buffer(size=max(32 * count, 32), usage=storage)
    colors_buffer = device.create_buffer(size=max(16 * count, 16), usage=storage)
    group = tracer._trace_group(frame, [rays_buffer, hits_buffer, colors_buffer],
                                frame.parameters(count, 0, False))

    def dispatch() -> None:
        tracer._dispatch_rays(group, count)
        # Waits for the work before it (on_submitted_work_done_sync fails with this
        # wgpu-native): a 32-byte readback.
        device.queue.read_buffer(hits_buffer, 0, 32)

    def found() -> int:
        raw = np.frombuffer(device.queue.read_buffer(hits_buffer), np.uint32)
        return int((raw[:count * 8].reshape(count, 8)[:, 6] == 1).sum())

    return dispatch, found


def traced_hits(tracer: RayTracer, case: Case, rays: np.ndarray,
                frames: int) -> tuple[np.ndarray, dict[str, Any]]:
    """trace_rays' hits of `rays` and its timings: total, prepare (build + upload) and the
    kernel alone (or why not), medians of runs of the two taken in turn after a warm-up
    of each, so that both see the same machine."""
    from wgshlb.render.raytracer import RayTracerError

    try:
        hits = tracer.trace_rays(case.scene, case.actors, rays)  # the warm-up
    except RayTracerError as error:
        return np.zeros((0, 6)), {"error": str(error)}
    dispatch: Callable[[], None] | None = None
    kernel: float | str = "not measured"
    try:
        dispatch, found = kernel_dispatch(tracer, rays)
        dispatch()
    except Exception as error:
        dispatch, kernel = None, f"{type(error).__name__}: {error}"
    totals, kernels = [], []
    for _ in range(frames):
        start = time.perf_counter()
        tracer.trace_rays(case.scene, case.actors, rays)
        totals.append(time.perf_counter() - start)
        if dispatch is not None:
            start = time.perf_counter()
            dispatch()
            kernels.append(time.perf_counter() - start)
    if dispatch is not None:
        expected = int(hits[:, 5].sum())
        left = found()
        kernel = (statistics.median(kernels) if left == expected else
                  f"the kernel alone left {left} hits, trace_rays {expected}")
    frame = tracer.last_frame
    prepare = frame.build_seconds if frame is not None else float("nan")
    return hits, {"total": statistics.median(totals), "prepare": prepare, "kernel": kernel}


def shadow_rays(tracer: RayTracer, case: Case) -> np.ndarray:
    """(S, 12) float32 view-space shadow rays from the case's primary hits (the rules are
    in the module docstring, table 3)."""
    from wgshlb.render.frame_data import lights_record

    frame = tracer.last_frame
    hit = np.flatnonzero(case.hits[:, 5] == 1)
    if frame is None or not len(hit):
        return np.zeros((0, 12), np.float32)
    hits = case.hits[hit]
    corners = frame.meshes.triangles[hits[:, 4].astype(np.intp), :3].astype(np.intp)
    positions = frame.meshes.vertices.reshape(-1, 2, 4)[corners, 0, :3].astype(np.float64)
    model_view = np.transpose(frame.instances["modelView"][hits[:, 3].astype(np.intp)],
                              (0, 2, 1)).astype(np.float64)
    placed = np.einsum("nij,ncj->nci", model_view[:, :3, :3], positions) \
        + model_view[:, None, :3, 3]  # (n, 3 corners, 3)
    u, v = hits[:, 1], hits[:, 2]
    point = (placed * np.stack([1 - u - v, u, v], axis=1)[..., None]).sum(axis=1)
    plane = np.cross(placed[:, 1] - placed[:, 0], placed[:, 2] - placed[:, 0])
    length = np.linalg.norm(plane, axis=1, keepdims=True)
    normal = np.where(length > 0, plane / np.where(length > 0, length, 1.0), [0.0, 0.0, 1.0])
    step = 1e-4 * np.maximum(1.0, np.linalg.norm(point, axis=1))
    record = lights_record(case.scene, view_of(case.scene))
    out = []
    for light in record["props"][:int(record["count"])]:
        if int(light["type"]) == 0:  # directional
            direction = np.broadcast_to(-light["direction"].astype(np.float64), point.shape)
            distance = np.zeros(len(point))
            reach = np.ones(len(point), bool)
        else:
            offset = light["position"].astype(np.float64) - point
            distance = np.linalg.norm(offset, axis=1)
            reach = distance > 0
            if light["range"] > 0:
                reach &= distance <= light["range"]
            direction = offset / np.where(distance > 0, distance, 1.0)[:, None]
            if int(light["type"]) == 2:  # spot: inside the cone
                half = np.radians(np.clip(float(light["angle"]), 1.0, 179.0)) * 0.5
                reach &= direction @ -light["direction"].astype(np.float64) >= np.cos(half)
        side = np.where((normal * direction).sum(axis=1) >= 0, 1.0, -1.0)
        rays = np.zeros((int(reach.sum()), 12), np.float32)
        rays[:, 0:3] = (point + (side * step)[:, None] * normal)[reach]
        rays[:, 4:7] = direction[reach]
        rays[:, 7] = np.where(distance > 0, distance - step, SHADOW_FAR)[reach]
        out.append(rays)
    return np.concatenate(out)


def shading_shadow_seconds(device: wgpu.GPUDevice, case: Case, frames: int) -> float | str:
    """Median render with shadows minus without (bounces 0 both): the shading kernels'
    shadow rays."""
    from wgshlb.render.raytracer import RayTracer

    try:
        where = (case.scene, case.actors, *case.size)
        tracers = [RayTracer(device, shadows=shadows, bounces=0, isolate=False)
                   for shadows in (False, True)]
        without, with_shadows = interleaved_medians(
            [partial(tracer.render, *where) for tracer in tracers], frames)
        for tracer in tracers:
            tracer.close()
        return with_shadows - without
    except Exception as error:
        return f"{type(error).__name__}: {error}"


def embree_ray_set(name: str, rays: np.ndarray, query: str, workdir: Path) -> dict[str, Any]:
    """The worker's inputs for rays (N, 12): Embree's tnear is 0, so each origin moves to
    the ray's tmin and tfar becomes tmax - tmin (Embree's t is then ours less tmin)."""
    origin = rays[:, 0:3].astype(np.float64) + rays[:, 3:4] * rays[:, 4:7]
    files = {}
    for key, array in (("origins", origin), ("directions", rays[:, 4:7]),
                       ("tfar", rays[:, 7].astype(np.float64) - rays[:, 3])):
        path = workdir / f"{name}.{key}.npy"
        np.save(path, np.ascontiguousarray(array, np.float32))
        files[key] = str(path)
    return {"name": query.lower(), "query": query, "out": str(workdir / f"{name}.out.npy"),
            **files}


def agreement(ours: np.ndarray, theirs_file: str, tmin: np.ndarray,
              compare_t: bool) -> tuple[int, int, int]:
    """Embree's hit count, rays hit by one and not the other, rays both hit at t more
    than T_TOLERANCE apart (relative)."""
    theirs = np.load(theirs_file)
    hit, their_hit = ours[:, 5] == 1, theirs[:, 0] == 1
    both = hit & their_hit
    off = 0
    if compare_t:
        t, their_t = ours[both, 0], theirs[both, 1].astype(np.float64) + tmin[both]
        off = int((np.abs(t - their_t) > T_TOLERANCE * np.maximum(np.abs(t), 1e-6)).sum())
    return int(their_hit.sum()), int((hit != their_hit).sum()), off


def rate(rays: int, seconds: float | str | None) -> str:
    if isinstance(seconds, float | int) and seconds > 0:
        return f"{rays / seconds / 1e6:.2f}"
    return "-"


def ms(seconds: float | str | None) -> str:
    return f"{seconds * 1000:.1f}" if isinstance(seconds, float | int) else "-"


def ratio(theirs: float | str | None, ours: float | str | None) -> str:
    """Embree's rate over ours: their seconds are fewer when they are faster."""
    if isinstance(theirs, float | int) and isinstance(ours, float | int) and theirs > 0:
        return f"{ours / theirs:.2f}"
    return "-"


def table(header: str) -> None:
    print(header)
    print("-" * len(header))


def bvh_table(levels: tuple[int, ...], frames: int, embree: bool, workdir: Path) -> None:
    from wgshlb.scene.bvh import build_bvh, triangle_bounds
    from wgshlb.scene.meshes import builtin_mesh

    repeats = max(1, min(frames, BVH_REPEATS))
    print(f"\n1. BVH build: icospheres (builtin_mesh('sphere', level)); ours: triangle_bounds "
          f"+ build_bvh (numpy, one core); Embree: TriangleMesh + commit (its threads, "
          f"{os.cpu_count()} cores); median of {repeats}")
    rows, jobs = [], []
    # Each level whole; with level 8 also its first 1,000,000 triangles: the goal's size.
    cases = [(str(level), level, None) for level in levels]
    if 8 in levels:
        cases.append(("8, 1M", 8, 1_000_000))
    for label, level, first in cases:
        mesh = builtin_mesh("sphere", level)
        indices = mesh.indices if first is None else mesh.indices[:3 * first]
        times, bvh = [], None
        for _ in range(repeats):
            start = time.perf_counter()
            bounds = triangle_bounds(mesh.positions, indices)
            bounded = time.perf_counter()
            bvh = build_bvh(*bounds)
            times.append((time.perf_counter() - start, bounded - start))
        total = statistics.median(t for t, _ in times)
        bounds_s = statistics.median(b for _, b in times)
        assert bvh is not None
        rows.append((label, len(indices) // 3, bounds_s, total, len(bvh.count)))
        if embree:
            path = workdir / f"sphere{label}.npy"
            np.save(path, sphere_triangles(level)[:first])
            jobs.append({"kind": "build", "name": f"sphere{label}", "triangles": str(path),
                         "repeats": repeats})
    report: dict[str, Any] | str = "skipped (--no-embree)"
    if embree:
        report = run_embree(jobs, workdir)
    table(f"{'mesh':>12} {'triangles':>10} | {'bounds ms':>9} {'ours s':>8} {'nodes':>8} | "
          f"{'Embree s':>9} {'mesh s':>7} {'commit s':>8} | {'ours/Embree':>11}")
    for level, count, bounds_s, total, nodes in rows:
        theirs = report["results"].get(f"sphere{level}", {}) if isinstance(report, dict) else {}
        if "seconds" in theirs:
            cells = (f"{theirs['seconds']:>9.3f} {theirs['mesh_s']:>7.3f} "
                     f"{theirs['commit_s']:>8.3f} | {total / theirs['seconds']:>11.2f}")
        else:
            cells = f"{'-':>9} {'-':>7} {'-':>8} | {'-':>11}"
        print(f"{'level ' + level:>12} {count:>10} | {bounds_s * 1000:>9.1f} {total:>8.3f} "
              f"{nodes:>8} | {cells}", flush=True)
        if "error" in theirs:
            print(f"  Embree, level {level}: {theirs['error']}")
    if isinstance(report, str):
        print(f"Embree: {report}")
    big = [row for row in rows if row[1] >= 1_000_000]
    for level, count, _, total, _ in big:
        verdict = "met" if total < 2.0 else "NOT met"
        print(f"goal, 1M triangles under 2 s: {verdict} ({count:,} triangles, level {level}: "
              f"{total:.2f} s)")
    if not big:
        print("goal, 1M triangles under 2 s: not measured (no level of 1M triangles: --quick)")


def shipped_cases(size: tuple[int, int] | None, scale: int) -> list[Case]:
    from wgshlb.render.frame_data import projection_matrix
    from wgshlb.render.raytracer import camera_rays
    from wgshlb.session import Session

    cases = []
    for path in sorted((ROOT / "assets" / "scenes").glob("*.toml")):
        session = Session.open(path)
        width, height = size or session.scene.size
        width, height = max(8, width // scale), max(8, height // scale)
        projection = projection_matrix(session.scene.camera, width / height)
        cases.append(Case(path.stem, session.scene, session.actors, (width, height),
                          view_triangles(session.scene, session.actors),
                          camera_rays(session.scene, projection, width, height, 1)))
        cases[-1].ours["session"] = session
    return cases


def big_case(level: int, size: tuple[int, int]) -> Case:
    """An icosphere of radius 1 at the origin filling most of a 40-degree view."""
    from wgshlb.language.library import load_library
    from wgshlb.material import Material
    from wgshlb.render.frame_data import projection_matrix
    from wgshlb.render.raytracer import camera_rays
    from wgshlb.scene.build import RenderActor
    from wgshlb.scene.meshes import builtin_mesh
    from wgshlb.scene.model import Camera, Light, Scene

    scene = Scene(camera=Camera(fov=40.0, position=(0.0, 0.0, 3.0), near=0.1, far=100.0),
                  lights=[Light(type="point", position=(-3.0, 3.0, 3.0))], size=size)
    phong = load_library([ROOT / "assets" / "shaders"]).shaders["Phong"]
    actors = [RenderActor("big sphere", builtin_mesh("sphere", level), f"sphere:{level}",
                          Material(phong))]
    width, height = size
    projection = projection_matrix(scene.camera, width / height)
    return Case(f"sphere {level}", scene, actors, size, view_triangles(scene, actors),
                camera_rays(scene, projection, width, height, 1))


def ray_tables(cases: list[Case], device: wgpu.GPUDevice, frames: int, embree: bool,
               workdir: Path) -> None:
    from wgshlb.render.frame_data import lights_sent
    from wgshlb.render.raytracer import RayTracer

    tracer = RayTracer(device, isolate=False)
    jobs = []
    for index, case in enumerate(cases):
        case.hits, case.ours["primary"] = traced_hits(tracer, case, case.rays, frames)
        if "error" in case.ours["primary"]:
            continue
        case.shadow_rays = shadow_rays(tracer, case)
        if len(case.shadow_rays):
            case.shadow_hits, case.ours["shadow"] = traced_hits(tracer, case, case.shadow_rays,
                                                                frames)
        else:
            case.ours["shadow"] = {"error": "no shadow rays"}
        case.ours["shading"] = shading_shadow_seconds(device, case, frames)
        _log(f"traced {case.name}")
        if embree:
            path = workdir / f"case{index}.npy"
            np.save(path, case.triangles)
            sets = [embree_ray_set(f"case{index}.primary", case.rays, "INTERSECT", workdir)]
            if len(case.shadow_rays):
                sets.append(embree_ray_set(f"case{index}.shadow", case.shadow_rays, "OCCLUDED",
                                           workdir))
            jobs.append({"kind": "trace", "name": case.name, "triangles": str(path),
                         "repeats": frames, "sets": sets})
    tracer.close()
    report: dict[str, Any] | str = "skipped (--no-embree)"
    if embree:
        report = run_embree(jobs, workdir)
    results = report["results"] if isinstance(report, dict) else {}

    print(f"\n2. Primary rays (one a pixel; Mrays/s; ours 'total': trace_rays end to end, "
          f"'kernel': the trace dispatch alone; Embree: rtcIntersect1 per ray, one core; "
          f"'off': hit by one only / both hit, t apart > {T_TOLERANCE:g} relative)")
    table(f"{'scene':>10} {'size':>9} {'triangles':>9} {'rays':>7} | {'hits':>7} "
          f"{'Embree':>7} {'off':>9} | {'ours ms':>8} {'prep ms':>7} {'Mray/s':>6} "
          f"{'kern ms':>8} {'Mray/s':>6} | {'Embree ms':>9} {'Mray/s':>6} | "
          f"{'Emb/total':>9} {'Emb/kern':>8}")
    within: list[tuple[str, float]] = []
    for index, case in enumerate(cases):
        ours = case.ours["primary"]
        head = (f"{case.name:>10} {case.size[0]:>4}x{case.size[1]:<4} "
                f"{len(case.triangles):>9} {len(case.rays):>7}")
        if "error" in ours:
            print(f"{head} | ours: {ours['error']}")
            continue
        theirs = results.get(case.name, {})
        measured = theirs.get("sets", {}).get("intersect")
        if measured:
            count, differ, off = agreement(case.hits,
                                           str(workdir / f"case{index}.primary.out.npy"),
                                           case.rays[:, 3], True)
            agree = f"{count:>7} {f'{differ}/{off}':>9}"
            seconds = measured["seconds"]
        else:
            agree, seconds = f"{'-':>7} {'-':>9}", None
        kernel = ours["kernel"]
        rays = len(case.rays)
        print(f"{head} | {int(case.hits[:, 5].sum()):>7} {agree} | {ms(ours['total']):>8} "
              f"{ms(ours['prepare']):>7} {rate(rays, ours['total']):>6} {ms(kernel):>8} "
              f"{rate(rays, kernel):>6} | {ms(seconds):>9} {rate(rays, seconds):>6} | "
              f"{ratio(seconds, ours['total']):>9} {ratio(seconds, kernel):>8}", flush=True)
        if isinstance(kernel, str):
            print(f"  {case.name}: kernel alone not separated: {kernel}")
        if "error" in theirs:
            print(f"  Embree, {case.name}: {theirs['error']}")
        if isinstance(kernel, float) and seconds:
            within.append((case.name, kernel / seconds))
    if isinstance(report, str):
        print(f"Embree: {report}")
    if within:
        met = [name for name, r in within if r <= 3.0]
        worst = max(within, key=lambda item: item[1])
        print(f"goal, ours (kernel) within 3x of Embree's primary-ray rate: met on {len(met)} "
              f"of {len(within)} scenes (largest Embree/ours {worst[1]:.2f}, {worst[0]}); "
              f"end to end: met on {sum(1 for c in cases if _total_ratio(c, results) <= 3)} "
              f"of {len(within)}")

    print("\n3. Shadow rays (from ours primary hits to each light that reaches them; ours "
          "'rays': trace_rays, a closest-hit kernel; 'in shading': render with shadows "
          "minus without, over the rays; Embree: rtcOccluded1 per ray, one core)")
    table(f"{'scene':>10} {'lights':>6} {'rays':>7} | {'occluded':>8} {'Embree':>7} "
          f"{'off':>5} | {'ours ms':>8} {'Mray/s':>6} {'kern ms':>8} {'Mray/s':>6} "
          f"{'shade ms':>8} {'Mray/s':>6} | {'Embree ms':>9} {'Mray/s':>6} | "
          f"{'Emb/kern':>8} {'Emb/shade':>9}")
    for index, case in enumerate(cases):
        ours = case.ours.get("shadow", {"error": "no primary hits"})
        lights = len(lights_sent(case.scene))
        head = f"{case.name:>10} {lights:>6} {len(case.shadow_rays):>7}"
        if "error" in ours:
            print(f"{head} | ours: {ours['error']}")
            continue
        theirs = results.get(case.name, {})
        measured = theirs.get("sets", {}).get("occluded")
        if measured:
            count, differ, _ = agreement(case.shadow_hits,
                                         str(workdir / f"case{index}.shadow.out.npy"),
                                         case.shadow_rays[:, 3], False)
            agree = f"{count:>7} {differ:>5}"
            seconds = measured["seconds"]
        else:
            agree, seconds = f"{'-':>7} {'-':>5}", None
        rays = len(case.shadow_rays)
        shading = case.ours["shading"]
        print(f"{head} | {int(case.shadow_hits[:, 5].sum()):>8} {agree} | "
              f"{ms(ours['total']):>8} {rate(rays, ours['total']):>6} {ms(ours['kernel']):>8} "
              f"{rate(rays, ours['kernel']):>6} {ms(shading):>8} {rate(rays, shading):>6} | "
              f"{ms(seconds):>9} {rate(rays, seconds):>6} | {ratio(seconds, ours['kernel']):>8} "
              f"{ratio(seconds, shading):>9}", flush=True)
        for what, value in (("kernel alone", ours["kernel"]), ("in shading", shading)):
            if isinstance(value, str):
                print(f"  {case.name}: {what} not measured: {value}")
        if "error" in theirs:
            print(f"  Embree, {case.name}: {theirs['error']}")
    if isinstance(report, str):
        print(f"Embree: {report}")


def _total_ratio(case: Case, results: dict[str, Any]) -> float:
    measured = results.get(case.name, {}).get("sets", {}).get("intersect")
    total = case.ours.get("primary", {}).get("total")
    if not measured or not isinstance(total, float):
        return float("inf")
    return total / measured["seconds"]


def frame_table(cases: list[Case], device: wgpu.GPUDevice, frames: int) -> None:
    from wgshlb.render.raytracer import RayTracer
    from wgshlb.render.renderer import Renderer

    print(f"\n4. Frame time, median of {frames} after 1 warm-up, the three in turn (ms; the "
          f"rasterizer at MSAA 1; traced: 'primary' no shadows and no bounce, 'full' shadows "
          f"and 1 bounce)")
    table(f"{'scene':>10} {'size':>9} | {'raster ms':>9} | {'primary ms':>10} {'x raster':>8} | "
          f"{'full ms':>8} {'x raster':>8} {'rays':>8}")
    renderer = Renderer(device, isolate=False)
    primary = RayTracer(device, shadows=False, bounces=0, isolate=False)
    full = RayTracer(device, isolate=False)
    for case in cases:
        session = case.ours.get("session")
        if session is None:
            continue
        width, height = case.size
        full.reflectivity = session.reflectivity()
        where = (case.scene, case.actors, width, height)
        raster, traced, shaded = interleaved_medians(
            [partial(renderer.render, *where), partial(primary.render, *where),
             partial(full.render, *where)], frames)
        stats = full.last_stats
        print(f"{case.name:>10} {width:>4}x{height:<4} | {raster * 1000:>9.1f} | "
              f"{traced * 1000:>10.1f} {traced / raster:>8.1f} | {shaded * 1000:>8.1f} "
              f"{shaded / raster:>8.1f} {stats.rays:>8}", flush=True)
    renderer.close()
    primary.close()
    full.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=5,
                        help="timed runs per measurement, after one warm-up (default 5)")
    parser.add_argument("--size", type=int, nargs=2, metavar=("W", "H"),
                        help="every scene of tables 2-4 at this size instead of its own")
    parser.add_argument("--no-embree", action="store_true", help="skip Embree")
    parser.add_argument("--quick", action="store_true",
                        help="small sizes and meshes, at most 2 frames: a smoke run")
    parser.add_argument("--embree-worker", type=Path, metavar="JOBS",
                        help="(internal) measure Embree on JOBS in this interpreter, print JSON")
    args = parser.parse_args()
    if args.embree_worker:
        try:
            report = embree_worker(args.embree_worker)
        except Exception as error:
            report = {"ok": False,
                      "error": f"Embree could not be measured: {type(error).__name__}: {error}."}
        print(json.dumps(report), flush=True)
        return
    if args.frames < 1 or (args.size and min(args.size) < 1):
        parser.error("--frames and --size must be positive")

    sys.path.insert(0, str(ROOT / "scripts"))
    from bench_language import cpu_name

    from wgshlb.gpu.device import request_device

    frames = min(args.frames, 2) if args.quick else args.frames
    scale = 4 if args.quick else 1
    levels = (5, 6) if args.quick else BVH_LEVELS
    big_level = 6 if args.quick else BIG_LEVEL
    big_size = tuple(args.size) if args.size else (BIG_SIZE[0] // scale, BIG_SIZE[1] // scale)
    embree = not args.no_embree
    device = request_device()
    started = time.perf_counter()
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores, adapter: "
          f"{device.adapter.info['device']} ({device.adapter.info['description']}); "
          f"median of {frames} after warm-up" + ("; --quick" if args.quick else ""))
    with tempfile.TemporaryDirectory(prefix="bench_raytrace.") as temporary:
        workdir = Path(temporary)
        if embree:
            python = ensure_embree_venv()
            if isinstance(python, Path):
                version = subprocess.run(
                    [str(python), "-c", "from importlib.metadata import version; "
                     "print('embreex', version('embreex'))"],
                    capture_output=True, text=True, check=False).stdout.strip()
                print(f"Embree: {version} in {VENV.relative_to(ROOT)}, scene flags not robust")
        bvh_table(levels, frames, embree, workdir)
        cases = shipped_cases(tuple(args.size) if args.size else None, scale)
        cases.append(big_case(big_level, big_size))
        ray_tables(cases, device, frames, embree, workdir)
        frame_table(cases, device, frames)
    print(f"\n(run took {time.perf_counter() - started:.0f} s)")


if __name__ == "__main__":
    main()
