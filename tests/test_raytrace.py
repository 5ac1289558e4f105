"""The ray tracer (issue 13) against independent references: the rasterizer for what both
can draw, and numpy ray casters written here (brute force over the actual triangles in
world space) for shadows, mirrors and the GPU's BVH traversal."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, require_adapter
from hypothesis import given, settings
from hypothesis import strategies as st
from sphere_scene import continuous

from wgshlb.diagnostics import SourceFile
from wgshlb.language.library import parse_source
from wgshlb.language.model import Shader
from wgshlb.material import Material
from wgshlb.render.frame_data import model_matrices
from wgshlb.render.raytracer import RayTracer, camera_rays
from wgshlb.render.renderer import Renderer
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import MeshData, builtin_mesh
from wgshlb.scene.model import Camera, Light, Scene
from wgshlb.session import Session

STEP = 1 / 255
LIT = """Shader Lit { Property { float gain {1.0} }
Method { color MainShader() {
    // White where at least one light reaches the point, black where none does.
    vec3 L; float d; float lit = 0.0;
    for (int i = 0; i < lights.count; i++) { if (lightVector(i, gPosition, L, d)) lit = 1.0; }
    return vec4(vec3(lit * material.gain), 1.0);
} } }"""
FLAT = """Shader Flat { Property { color Base {rgb(1, 1, 1)} }
Method { color MainShader() { return material.Base; } } }"""


def shader(text: str) -> Shader:
    shaders, diagnostics = parse_source(SourceFile("t.shlb", text))
    assert not diagnostics, [d.format() for d in diagnostics]
    return shaders[0]


@pytest.fixture(scope="module")
def tracer() -> RayTracer:
    require_adapter()
    return RayTracer(isolate=False, bounces=0, shadows=False)


@pytest.fixture(scope="module")
def raster() -> Renderer:
    require_adapter()
    return Renderer(isolate=False)


# --- against the rasterizer ---

@pytest.mark.parametrize("scene", sorted(p.name for p in (ROOT / "assets/scenes").glob("*.toml")))
@pytest.mark.parametrize("projection", ["perspective", "parallel"])
def test_without_shadows_and_reflections_every_shipped_scene_matches_the_rasterizer(
        tracer: RayTracer, raster: Renderer, scene: str, projection: str) -> None:
    session = Session.open(ROOT / "assets/scenes" / scene)
    model = replace(session.scene, camera=replace(session.scene.camera, projection=projection,
                                                  height=6.0))
    width, height = (s // 4 for s in model.size)
    # The same triangles: the rasterizer's level of detail off (the tracer draws each
    # actor's own mesh).
    actors = [replace(a, lod=None) for a in session.actors]
    traced = tracer.render(model, actors, width, height).image
    drawn = raster.render(model, actors, width, height).image
    inside = continuous(drawn[..., :3])  # away from outlines and other jumps (bricks)
    assert inside.mean() > 0.3
    assert np.abs(traced - drawn).max(axis=-1)[inside].max() <= STEP


def test_msaa_4_casts_four_rays_a_pixel_at_the_sample_positions(
        tracer: RayTracer, raster: Renderer) -> None:
    """A flat white sphere on black: MSAA's resolved pixel is the covered fraction of
    its four samples, and so is the mean of four rays cast at those sample positions."""
    ball = RenderActor("ball", builtin_mesh("sphere", 4), "sphere:4", Material(shader(FLAT)))
    scene = Scene(camera=Camera(fov=30.0, position=(0.0, 0.0, 6.0)),
                  background=(0.0, 0.0, 0.0, 1.0))
    traced = tracer.render(scene, [ball], 96, 64, msaa=4)
    assert tracer.last_stats.rays == 96 * 64 * 4
    drawn = raster.render(scene, [ball], 96, 64, msaa=4).image
    partial = (drawn[..., 0] > 0.1) & (drawn[..., 0] < 0.9)
    assert partial.sum() > 30  # the outline, where samples split
    # rgba16float resolve: a quarter steps exactly; a sample on an edge may go either way.
    differs = np.abs(traced.image - drawn).max(axis=-1) > STEP
    assert differs.sum() <= 0.02 * partial.sum()


def test_a_textured_plane_seen_head_on_matches_the_rasterizer(tracer: RayTracer,
                                                              raster: Renderer) -> None:
    session = Session.open(ROOT / "assets/scenes/textured.toml")
    material = next(m for m in session.materials.values() if m.shader.textures)
    plane = RenderActor("wall", builtin_mesh("plane"), "plane:None", material,
                        rotation=(90.0, 0.0, 0.0), scale=(2.0, 1.0, 2.0))
    scene = Scene(camera=Camera(fov=40.0, position=(0.0, 0.0, 4.0)),
                  lights=[Light(type="directional", direction=(0.0, 0.0, -1.0))])
    for size in (64, 160):  # texels per pixel above and near 1: mip levels and level 0
        traced = tracer.render(scene, [plane], size, size).image
        drawn = raster.render(scene, [plane], size, size).image
        assert (drawn[..., 3] > 0).all()  # the plane fills the view
        assert np.abs(traced - drawn).max() <= STEP  # every pixel, texture edges too


# --- a numpy ray caster over the actual triangles, in world space ---

def world_triangles(actors: list[RenderActor]) -> tuple[np.ndarray, np.ndarray]:
    """(T, 3, 3) world-space corners of every triangle, and each one's actor index."""
    corners, owners = [], []
    for index, actor in enumerate(actors):
        model = model_matrices(np.array([actor.position], float), np.array([actor.rotation],
                                                                            float),
                               np.array([actor.scale], float))[0]
        points = actor.mesh.positions.astype(np.float64) @ model[:3, :3].T + model[:3, 3]
        corners.append(points[actor.mesh.indices.reshape(-1, 3)])
        owners.append(np.full(len(actor.mesh.indices) // 3, index))
    return np.concatenate(corners), np.concatenate(owners)


def cast(origins: np.ndarray, directions: np.ndarray, triangles: np.ndarray,
         tmin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Nearest t (inf for a miss) and triangle index of each ray, against all triangles."""
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    e1, e2 = b - a, c - a
    p = np.cross(directions[:, None], e2[None])
    det = np.einsum("tk,rtk->rt", e1, p)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1 / det
        s = origins[:, None] - a[None]
        u = np.einsum("rtk,rtk->rt", s, p) * inv
        q = np.cross(s, e1[None])
        v = np.einsum("rk,rtk->rt", directions, q) * inv
        t = np.einsum("tk,rtk->rt", e2, q) * inv
    hit = (np.abs(det) > 1e-30) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > tmin)
    t = np.where(hit, t, np.inf)
    return t.min(axis=1), t.argmin(axis=1)


def pixel_rays(camera: Camera, size: int) -> tuple[np.ndarray, np.ndarray]:
    """World-space rays through the pixel centres (row 0 the top), from the camera's own
    definition: position, target, up, vertical fov."""
    forward = np.subtract(camera.target, camera.position)
    forward /= np.linalg.norm(forward)
    side = np.cross(forward, camera.up)
    side /= np.linalg.norm(side)
    up = np.cross(side, forward)
    half = math.tan(math.radians(camera.fov) / 2)
    ys, xs = np.mgrid[0:size, 0:size]
    x = ((xs + 0.5) / size * 2 - 1) * half
    y = (1 - (ys + 0.5) / size * 2) * half
    directions = forward + x[..., None] * side + y[..., None] * up
    return np.broadcast_to(np.asarray(camera.position, float), directions.shape).reshape(-1, 3), \
        directions.reshape(-1, 3)


def stable(classes: np.ndarray) -> np.ndarray:
    """Pixels whose 3x3 neighbourhood all has their class: away from a boundary, where a
    sub-pixel difference (float32 on the GPU, float64 here) may flip a pixel."""
    padded = np.pad(classes, 1, mode="edge")
    size = classes.shape
    same = np.ones(size, bool)
    for dy in range(3):
        for dx in range(3):
            same &= padded[dy:dy + size[0], dx:dx + size[1]] == classes
    return same


def floor_and_ball(floor: Material, ball: Material) -> list[RenderActor]:
    return [RenderActor("floor", builtin_mesh("plane"), "plane:None", floor,
                        scale=(4.0, 1.0, 4.0)),
            RenderActor("ball", builtin_mesh("sphere", 3), "sphere:3", ball,
                        position=(0.2, 1.0, 0.1), scale=(0.6, 0.6, 0.6))]


def test_shadows_darken_exactly_the_occluded_pixels() -> None:
    require_adapter()
    lit = Material(shader(LIT))
    actors = floor_and_ball(lit, lit)
    light = (0.6, 3.5, -0.4)
    camera = Camera(fov=50.0, position=(0.0, 5.0, 5.0), target=(0.0, 0.0, 0.0))
    scene = Scene(camera=camera, lights=[Light(type="point", position=light)])
    size = 72
    with RayTracer(isolate=False, bounces=0) as shadows:
        image = shadows.render(scene, actors, size, size).image
    triangles, _ = world_triangles(actors)
    origins, directions = pixel_rays(camera, size)
    t, _ = cast(origins, directions, triangles)
    points = origins + np.where(np.isfinite(t), t, 0.0)[:, None] * directions
    towards = np.asarray(light) - points
    distance = np.linalg.norm(towards, axis=1)
    # The occluder test: anything between the point (just off it) and the light.
    blocked, _ = cast(points + 1e-4 * towards / distance[:, None], towards / distance[:, None],
                      triangles, tmin=1e-6)
    occluded = (blocked < distance - 1e-3) & np.isfinite(t)
    expected = np.where(np.isfinite(t), np.where(occluded, 0, 1), -1).reshape(size, size)
    got = np.where(image[..., 3] > 0, np.round(image[..., 0]), -1)
    compare = stable(expected) & (expected >= 0)
    assert (expected == 0).sum() > 100  # a shadow on the floor and the ball's dark side
    assert np.array_equal(got[compare], expected[compare])


def test_a_mirror_shows_what_its_reflected_rays_hit() -> None:
    require_adapter()
    mirror = Material(shader(FLAT))
    mirror["Base"] = (0.0, 0.0, 0.0, 1.0)  # all its color is the reflection
    ball = Material(shader(FLAT))
    actors = floor_and_ball(mirror, ball)
    camera = Camera(fov=50.0, position=(0.0, 3.0, 5.0), target=(0.0, 0.5, 0.0))
    scene = Scene(camera=camera, background=(0.0, 0.0, 0.0, 1.0))
    size = 72
    with RayTracer(isolate=False, bounces=1, shadows=False,
                   reflectivity={id(mirror): 1.0}) as mirrors:
        image = mirrors.render(scene, actors, size, size).image
    triangles, owners = world_triangles(actors)
    origins, directions = pixel_rays(camera, size)
    t, first = cast(origins, directions, triangles)
    on_floor = np.isfinite(t) & (owners[first] == 0)
    points = origins + t[:, None] * directions
    reflected = directions * np.array([1.0, -1.0, 1.0])  # about the floor's normal, +Y
    t2, _ = cast(points + np.array([0.0, 1e-4, 0.0]), reflected, triangles, tmin=1e-6)
    sees_ball = np.where(np.isfinite(t), np.where(on_floor, np.isfinite(t2), True), False)
    expected = sees_ball.reshape(size, size).astype(int)
    got = (image[..., 0] > 0.5).astype(int)
    compare = stable(expected)
    assert (on_floor.reshape(size, size) & (expected == 1)).sum() > 20  # the ball's image
    assert np.array_equal(got[compare], expected[compare])


# --- the GPU's traversal against brute force ---

@st.composite
def soups(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    count = draw(st.integers(1, 60))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    centers = rng.uniform(-3, 3, (count, 1, 3))
    corners = centers + rng.normal(0, draw(st.sampled_from([0.05, 0.5, 2.0])), (count, 3, 3))
    origins = rng.uniform(-5, 5, (64, 3))
    directions = rng.normal(0, 1, (64, 3))
    return corners, np.concatenate([origins, directions], axis=1)


@settings(max_examples=30, deadline=None)
@given(data=soups())
def test_gpu_traversal_equals_brute_force(tracer: RayTracer,
                                          data: tuple[np.ndarray, np.ndarray]) -> None:
    corners, ray_data = data
    count = len(corners)
    mesh = MeshData(corners.reshape(-1, 3), np.tile([0.0, 0.0, 1.0], (3 * count, 1)),
                    np.zeros((3 * count, 2)), np.arange(3 * count), np.zeros(3),
                    float(np.linalg.norm(corners.reshape(-1, 3), axis=1).max()))
    # The camera at the origin looking down -Z: view space is world space.
    scene = Scene(camera=Camera(position=(0.0, 0.0, 0.0), target=(0.0, 0.0, -1.0)))
    actor = RenderActor("soup", mesh, f"soup:{id(mesh)}", Material(shader(FLAT)))
    rays = np.zeros((len(ray_data), 12), np.float32)
    rays[:, 0:3], rays[:, 4:7] = ray_data[:, :3], ray_data[:, 3:]
    rays[:, 3], rays[:, 7] = 0.0, 1e30
    hits = tracer.trace_rays(scene, [actor], rays)
    t, triangle = cast(rays[:, :3].astype(np.float64), rays[:, 4:7].astype(np.float64),
                       mesh.positions.astype(np.float64)[mesh.indices.reshape(-1, 3)])
    hit = np.isfinite(t)
    assert np.array_equal(hits[:, 5] == 1, hit)
    assert np.allclose(hits[hit, 0], t[hit], rtol=1e-4, atol=1e-5)
    # The triangle it names is one the ray hits at that t (two may tie).
    named = tracer.last_frame.meshes.triangles[hits[hit, 4].astype(int), :3]
    positions = mesh.positions.astype(np.float64)
    for ray, corners, expected in zip(rays[hit].astype(np.float64), named, t[hit],
                                      strict=True):
        own, _ = cast(ray[None, :3], ray[None, 4:7], positions[corners][None])
        assert np.isclose(own[0], expected, rtol=1e-4, atol=1e-5)


def test_a_bvh_deeper_than_the_traversal_stack_is_refused(
        tracer: RayTracer, monkeypatch: pytest.MonkeyPatch) -> None:
    from wgshlb.glsl import bindings
    from wgshlb.render.raytracer import RayTracerError
    from wgshlb.scene.bvh import levels, mesh_bvh

    mesh = builtin_mesh("sphere", 3)
    monkeypatch.setattr(bindings, "TRACE_STACK", levels(mesh_bvh(mesh)) - 1)
    ball = RenderActor("ball", mesh, "sphere:3", Material(shader(FLAT)))
    with pytest.raises(RayTracerError, match="the BVH of mesh sphere:3 is .* levels deep"):
        tracer.render(Scene(camera=Camera(position=(0.0, 0.0, 5.0))), [ball], 8, 8)


def test_camera_rays_follow_the_projection() -> None:
    scene = Scene(camera=Camera(fov=90.0))
    from wgshlb.render.frame_data import projection_matrix
    rays = camera_rays(scene, projection_matrix(scene.camera, 1.0), 2, 2, 1)
    # fov 90, aspect 1: the pixel centres at +-1/2 of the way to the edges.
    assert np.allclose(np.abs(rays[:, 4:6]), 0.5) and np.allclose(rays[:, 6], -1.0)


# --- what cannot be ray-traced ---

def test_code_that_cannot_be_ray_traced_is_reported_at_its_line(tmp_path: Path) -> None:
    require_adapter()
    (tmp_path / "deriv.shlb").write_text(
        "Shader Deriv {\n    Property { float k {1.0} }\n    Method {\n"
        "        color MainShader() {\n            float w = fwidth(gPosition.x);\n"
        "            return vec4(w * material.k);\n        }\n    }\n}\n")
    (tmp_path / "scene.toml").write_text(
        'shaders = ["deriv.shlb"]\n[materials.m]\nshader = "Deriv"\n'
        '[[actors]]\nname = "a"\nmesh = "box"\nmaterial = "m"\n')
    for command in (["check", str(tmp_path / "deriv.shlb"), "--target", "trace"],
                    ["render", str(tmp_path / "scene.toml"), "--raytrace", "-o",
                     str(tmp_path / "out.png"), "--size", "16", "16"]):
        done = subprocess.run([sys.executable, "-m", "wgshlb", *command], cwd=ROOT,
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 1, done.stderr
        assert f"{tmp_path / 'deriv.shlb'}:5:23: error: 'fwidth' is not ray-traceable" \
            in done.stderr
    raster = subprocess.run([sys.executable, "-m", "wgshlb", "render", str(tmp_path / "scene.toml"),
                             "-o", str(tmp_path / "out.png"), "--size", "16", "16"], cwd=ROOT,
                            capture_output=True, text=True, timeout=300)
    assert raster.returncode == 0, raster.stderr  # the rasterizer takes it


def test_render_raytrace_outputs_and_refusals(tmp_path: Path) -> None:
    require_adapter()
    done = subprocess.run([sys.executable, "-m", "wgshlb", "render", "assets/scenes/raytrace.toml",
                           "--raytrace", "--size", "96", "40", "--msaa", "4", "--bounces", "2",
                           "-o", str(tmp_path / "t.png"), "--float", str(tmp_path / "t.npy"),
                           "--stats", "--check-nan", "--frames", "1"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    rows = dict(line.strip().rsplit(None, 1) for line in done.stdout.splitlines()
                if line.startswith("  "))
    assert int(rows["rays"]) > 96 * 40 * 4 and int(rows["bounce rays"]) > 0  # the floor
    assert int(rows["instances"]) == 4 and "no NaN or Inf" in done.stdout
    image = np.load(tmp_path / "t.npy")
    session = Session.open(ROOT / "assets/scenes/raytrace.toml")
    assert session.reflectivity() == {id(session.materials["floor"]): 0.35}
    with RayTracer(isolate=False, bounces=2, reflectivity=session.reflectivity()) as tracer:
        expected = tracer.render(session.scene, session.actors, 96, 40, 4).image
    assert np.abs(image - expected).max() <= 1e-6  # the command is the tracer
    for extra, message in ((["--backend", "gl"], "takes no --backend gl"),
                           (["--bounces", "-1"], "--bounces must be at least 0")):
        refused = subprocess.run([sys.executable, "-m", "wgshlb", "render",
                                  "assets/scenes/demo.toml", "--raytrace", "-o",
                                  str(tmp_path / "r.png"), *extra], cwd=ROOT,
                                 capture_output=True, text=True, timeout=300)
        assert refused.returncode == 2 and message in refused.stderr
