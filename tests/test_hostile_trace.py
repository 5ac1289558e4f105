"""The ray tracer and the cameras against silent wrong pictures (issue 18): a mirror's
reflections against the rasterized mirrored scene, flattened actors against the
rasterizer, the float32 limits of a camera's near and fov at their bounds against every
backend (and refused below, at their keys), and `compare --tolerance` refusing what is not
a tolerance."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import require_adapter
from sphere_scene import continuous
from test_raytrace import pixel_rays, stable

from wgshlb.language.library import Library
from wgshlb.material import Material
from wgshlb.render.frame_data import model_matrices
from wgshlb.render.raytracer import RayTracer
from wgshlb.render.renderer import Renderer
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import builtin_mesh
from wgshlb.scene.model import Camera, Light, Scene
from wgshlb.scene.scene_file import NEAR_OVER_FAR, SMALLEST_FOV

ROOT = Path(__file__).resolve().parent.parent
SHADERS = ROOT / "assets/shaders"
TWO_STEPS = 2 / 255


def wgshlb(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "wgshlb", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def assert_clean_failure(result: subprocess.CompletedProcess[str], code: int) -> None:
    assert result.returncode == code, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr
    assert "internal error" not in result.stderr
    assert "wrote" not in result.stdout


@pytest.fixture(scope="module")
def raster() -> Renderer:
    require_adapter()
    return Renderer(isolate=False)


def red_phong(library: Library) -> Material:
    material = Material(library.shaders["Phong"])
    material["Diffuse"] = (0.9, 0.15, 0.1, 1.0)
    return material


# --- 1. a mirror shows what the camera sees of the mirrored scene ---

def euler_degrees(rotation: np.ndarray) -> tuple[float, float, float]:
    """The X, Y, Z angles model_matrices turns by (Rz Ry Rx) to make a proper rotation."""
    ay = -math.asin(float(np.clip(rotation[2, 0], -1.0, 1.0)))
    ax = math.atan2(rotation[2, 1], rotation[2, 2])
    az = math.atan2(rotation[1, 0], rotation[0, 0])
    return math.degrees(ax), math.degrees(ay), math.degrees(az)


def mirrored_actor(actor: RenderActor, point: np.ndarray, normal: np.ndarray) -> RenderActor:
    """`actor` reflected through the plane (point, unit normal): a proper rotation times
    the scale with Y negated, as its model matrix must come out (checked here)."""
    reflect = np.identity(3) - 2 * np.outer(normal, normal)
    model = model_matrices(np.array([actor.position]), np.array([actor.rotation]),
                           np.array([actor.scale]))[0]
    linear = reflect @ model[:3, :3]
    scale = np.array(actor.scale) * np.array([1.0, -1.0, 1.0])
    rotation = linear @ np.diag(1 / scale)  # proper: the reflection undone by the flip
    position = reflect @ (model[:3, 3] - point) + point
    mirrored = RenderActor(actor.name, actor.mesh, actor.mesh_key, actor.material,
                           position=tuple(position), rotation=euler_degrees(rotation),
                           scale=tuple(scale))
    check = model_matrices(np.array([mirrored.position]), np.array([mirrored.rotation]),
                           np.array([mirrored.scale]))[0]
    assert np.allclose(check[:3, :3], linear, atol=1e-12)
    assert np.allclose(check[:3, 3], position, atol=1e-12)
    return mirrored


def mirrored_light(light: Light, point: np.ndarray, normal: np.ndarray) -> Light:
    position = np.asarray(light.position, float)
    direction = np.asarray(light.direction, float)
    return Light(type=light.type, color=light.color, angle=light.angle,
                 position=tuple(position - 2 * np.dot(position - point, normal) * normal),
                 direction=tuple(direction - 2 * np.dot(direction, normal) * normal))


LIGHTS = {
    "directional": Light(type="directional", direction=(-0.4, -1.0, -0.6),
                         color=(0.9, 0.9, 0.8, 1.0)),
    "point": Light(type="point", position=(1.5, 2.5, 2.0), color=(0.9, 0.9, 0.9, 1.0)),
    "spot": Light(type="spot", position=(1.0, 3.0, 1.5), direction=(-0.3, -1.0, -0.5),
                  angle=50.0, color=(0.9, 0.9, 0.9, 1.0)),
}
MIRRORS = {"flat": (0.0, 0.0, 0.0), "tilted": (-12.0, 0.0, 15.0)}  # the plane's rotation


@pytest.mark.parametrize("tilt", sorted(MIRRORS))
@pytest.mark.parametrize("kind", sorted(LIGHTS))
def test_a_perfect_mirror_shows_the_mirrored_scene(raster: Renderer, library: Library,
                                                   kind: str, tilt: str) -> None:
    """Without shadows: the rasterized oracle has none (with them, the traced reflection
    would be darkened where the mirror itself stands between a reflected point and a
    light, which no rasterizer draws). The mirror's own shading weighs 1 - R = 0."""
    size, half = 96, 3.0
    mirror_material = Material(library.shaders["Phong"])
    mirror = RenderActor("mirror", builtin_mesh("plane"), "plane:None", mirror_material,
                         rotation=MIRRORS[tilt], scale=(2 * half, 1.0, 2 * half))
    ball = RenderActor("ball", builtin_mesh("sphere", 3), "sphere:3", red_phong(library),
                       position=(0.2, 1.0, 0.1), scale=(0.6, 0.6, 0.6))
    camera = Camera(fov=45.0, position=(0.0, 2.0, 5.0), target=(0.0, 0.3, 0.0))
    light = LIGHTS[kind]
    scene = Scene(camera=camera, lights=[light], ambient=(0.1, 0.1, 0.1, 1.0),
                  background=(0.0, 0.0, 0.0, 1.0))
    with RayTracer(isolate=False, bounces=1, shadows=False,
                   reflectivity={id(mirror_material): 1.0}) as tracer:
        traced = tracer.render(scene, [mirror, ball], size, size).image.astype(np.float64)

    mirror_model = model_matrices(np.zeros((1, 3)), np.array([MIRRORS[tilt]]),
                                  np.ones((1, 3)))[0, :3, :3]
    point, normal = np.zeros(3), mirror_model @ np.array([0.0, 1.0, 0.0])
    oracle_scene = Scene(camera=camera, lights=[mirrored_light(light, point, normal)],
                         ambient=scene.ambient, background=scene.background)
    oracle = raster.render(oracle_scene, [mirrored_actor(ball, point, normal)],
                           size, size).image.astype(np.float64)

    # The pixels whose camera ray meets the mirror (inside its square) before the ball.
    origins, directions = pixel_rays(camera, size)
    t = ((point - origins) @ normal) / (directions @ normal)
    local = (origins + t[:, None] * directions - point) @ mirror_model  # plane's frame
    on_mirror = (t > 0) & (np.abs(local[:, 0]) < half) & (np.abs(local[:, 2]) < half)
    to_ball = origins - np.array(ball.position)
    b = np.einsum("ij,ij->i", to_ball, directions)
    c = np.einsum("ij,ij->i", to_ball, to_ball) - 0.6**2
    a = np.einsum("ij,ij->i", directions, directions)
    meets_ball = b * b - a * c > 0  # the ball (as its tessellation lies inside the sphere)
    seen = (on_mirror & ~meets_ball).reshape(size, size)
    covered = oracle[..., 3] > 0
    # A pixel or two away from the mirror's and the ball's outlines, and from jumps (the
    # spot's cone): a sub-pixel difference there changes the whole value.
    compared = seen & stable(seen) & stable(covered) & continuous(oracle[..., :3])
    reflected = compared & covered
    assert reflected.sum() > 200  # the ball's reflection, lit
    shade = oracle[reflected][:, 0]
    assert shade.max() - shade.min() > 0.2  # its shading varies: V, N and L matter
    error = np.abs(traced - oracle).max(axis=-1)[compared]
    print(f"\n{kind}, {tilt} mirror: {compared.sum()} pixels, max difference {error.max():.2e}")
    assert error.max() <= TWO_STEPS


# --- 2. flattened actors are drawn as the rasterizer draws them ---

FLAT_SCENE = Scene(camera=Camera(fov=45.0, position=(0.0, 3.0, 4.0), target=(0.0, 0.0, 0.0)),
                   lights=[Light(type="point", position=(1.0, 2.0, 1.5)),
                           Light(type="directional", direction=(-0.3, -1.0, -0.2),
                                 color=(0.3, 0.3, 0.4, 1.0))],
                   ambient=(0.1, 0.1, 0.1, 1.0), background=(0.0, 0.0, 0.0, 0.0))


def flat_actors(material: Material, case: str) -> list[RenderActor]:
    plane = RenderActor("plane", builtin_mesh("plane"), "plane:None", material,
                        rotation=(10.0, 20.0, 5.0), scale=(3.0, 0.0, 3.0))
    ball = RenderActor("ball", builtin_mesh("sphere", 3), "sphere:3", material,
                       position=(0.5, 0.6, 0.0), scale=(0.5, 0.5, 0.5))
    # A box of zero thickness: its top and bottom meet, its sides have no area.
    card = RenderActor("card", builtin_mesh("box"), "box:None", material,
                       position=(-0.8, 0.4, 0.6), rotation=(-30.0, 20.0, 0.0),
                       scale=(0.8, 0.8, 0.0))
    return {"plane beside a sphere": [plane, ball], "plane alone": [plane],
            "flat box and plane": [card, plane], "flat box alone": [card]}[case]


@pytest.mark.parametrize("case", ["plane beside a sphere", "plane alone",
                                  "flat box and plane", "flat box alone"])
def test_flattened_actors_are_traced_as_the_rasterizer_draws_them(
        raster: Renderer, library: Library, case: str) -> None:
    actors = flat_actors(Material(library.shaders["Phong"]), case)
    with RayTracer(isolate=False, bounces=0, shadows=False) as tracer:
        traced = tracer.render(FLAT_SCENE, actors, 64, 64).image.astype(np.float64)
    drawn = raster.render(FLAT_SCENE, actors, 64, 64).image.astype(np.float64)
    covered = drawn[..., 3] > 0
    assert covered.mean() > 0.05
    inside = stable(covered) & continuous(drawn[..., :3])
    lit = drawn[covered & inside][:, :3].max(axis=1)
    assert lit.max() - lit.min() > 0.05  # the normals matter
    error = np.abs(traced - drawn).max(axis=-1)[inside]
    print(f"\n{case}: {inside.sum()} pixels, max difference {error.max():.2e}")
    assert error.max() <= TWO_STEPS


def scene_text(camera: str, actors: str) -> str:
    return (f'size = [48, 48]\nshaders = ["{SHADERS}"]\nbackground = [0.0, 0.0, 0.0, 0.0]\n\n'
            f'[camera]\n{camera}\n\n[[lights]]\ntype = "point"\nposition = [1.0, 2.0, 3.0]\n\n'
            f'[materials.m]\nshader = "Phong"\n\n{actors}')


def rendered(scene: Path, tmp_path: Path, *backend: str) -> np.ndarray:
    """The float image `wgshlb render` writes with these options."""
    out = tmp_path / f"out{len(list(tmp_path.glob('*.npy')))}.npy"
    result = wgshlb("render", str(scene), "-o", str(tmp_path / "out.png"), "--float", str(out),
                    *backend)
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr
    return np.load(out).astype(np.float64)


def test_render_raytrace_of_a_lone_flattened_actor(tmp_path: Path) -> None:
    require_adapter()
    scene = tmp_path / "flat.toml"
    scene.write_text(scene_text(
        "position = [0.0, 3.0, 4.0]",
        '[[actors]]\nmaterial = "m"\nmesh = "plane"\nscale = [3.0, 0.0, 3.0]\n'
        'rotation = [10.0, 20.0, 5.0]\n'))
    traced = rendered(scene, tmp_path, "--raytrace")
    drawn = rendered(scene, tmp_path)
    covered = drawn[..., 3] > 0
    assert covered.mean() > 0.2
    inside = stable(covered)
    assert np.abs(traced - drawn).max(axis=-1)[inside].max() <= TWO_STEPS


# --- 3 and 5. near and fov: drawn alike by every backend at their bounds, refused below ---

BACKENDS = {"vulkan": (), "gl": ("--backend", "gl"), "traced": ("--raytrace", "--no-shadows",
                                                                 "--bounces", "0")}


def assert_backends_agree(scene: Path, tmp_path: Path, rasterizers: tuple[str, ...]
                          ) -> np.ndarray:
    """The rasterizers' pictures of the scene equal the traced one a pixel away from
    outlines; the traced."""
    traced = rendered(scene, tmp_path, *BACKENDS["traced"])
    covered = traced[..., 3] > 0
    assert covered.mean() > 0.3
    inside = stable(covered)
    for name in rasterizers:
        image = rendered(scene, tmp_path, *BACKENDS[name])
        error = np.abs(image - traced).max(axis=-1)[inside]
        print(f"\n{scene.name}, {name} against traced: max difference {error.max():.2e}")
        assert error.max() <= TWO_STEPS, name
    return traced


# A sphere in front and a wall a millionth of far short of the far plane (far = 100):
# the depth of the wall is the smallest that near scales, and the first to underflow.
# A fixed tessellation: the rasterizer's level of detail would draw other triangles.
NEAR_ACTORS = ('[[actors]]\nmaterial = "m"\nmesh = "sphere"\ntessellation = 3\n\n'
               '[[actors]]\nmaterial = "m"\nmesh = "plane"\nposition = [0.0, 0.0, -94.9999]\n'
               'rotation = [90.0, 0.0, 0.0]\nscale = [200.0, 1.0, 200.0]\n')


def test_near_at_its_bound_is_drawn_alike_by_every_backend(tmp_path: Path) -> None:
    """Vulkan, GL and the tracer (GL's depth buffer is depth32float as Vulkan's: a 24-bit
    one rounds depths below 2^-24 to 0 whatever near is, and lost this wall)."""
    require_adapter()
    scene = tmp_path / "near.toml"
    near = 100.0 * NEAR_OVER_FAR
    scene.write_text(scene_text(f"position = [0.0, 0.0, 5.0]\nnear = {near!r}\nfar = 100.0",
                                NEAR_ACTORS))
    traced = assert_backends_agree(scene, tmp_path, ("vulkan", "gl"))
    assert (traced[..., 3] > 0).all()  # the sphere and the wall behind it


def test_fov_at_its_bound_is_drawn_alike_by_every_backend(tmp_path: Path) -> None:
    """The camera looks at the plane's edge: the narrowest view, half covered."""
    require_adapter()
    scene = tmp_path / "fov.toml"
    scene.write_text(scene_text(
        f"position = [1.0, 3.0, 4.0]\ntarget = [1.0, 0.0, 0.0]\nfov = {SMALLEST_FOV!r}",
        '[[actors]]\nmaterial = "m"\nmesh = "plane"\n'))  # its edge at x = 1
    traced = assert_backends_agree(scene, tmp_path, ("vulkan", "gl"))
    assert 0.3 < (traced[..., 3] > 0).mean() < 0.7  # the edge crosses the view


@pytest.mark.parametrize("key", ["near", "fov"])
@pytest.mark.parametrize("command", [("render", "--raytrace"), ("render",),
                                     ("render", "--backend", "gl"), ("compare",)])
def test_near_and_fov_below_their_bounds_are_refused_at_their_keys(
        tmp_path: Path, key: str, command: tuple[str, ...]) -> None:
    value = math.nextafter(100.0 * NEAR_OVER_FAR if key == "near" else SMALLEST_FOV, 0.0)
    scene = tmp_path / "scene.toml"
    scene.write_text(scene_text(f"position = [0.0, 0.0, 5.0]\nfar = 100.0\n{key} = {value!r}",
                                NEAR_ACTORS))
    line = scene.read_text().splitlines().index(f"{key} = {value!r}") + 1
    result = wgshlb(command[0], str(scene), "-o", str(tmp_path / "out.png"), *command[1:])
    assert_clean_failure(result, 1)
    bound = "far * 2^-102" if key == "near" else "tan(fov / 2) = 2^-20"
    assert f"{scene}:{line}:1: error: camera.{key}: must be at least" in result.stderr
    assert bound in result.stderr


# --- 4. compare --tolerance ---

@pytest.mark.parametrize("tolerance", ["nan", "-nan", "inf", "-inf", "-0.5"])
def test_compare_refuses_a_tolerance_that_is_not_a_finite_number_at_least_0(
        tmp_path: Path, tolerance: str) -> None:
    result = wgshlb("compare", str(ROOT / "assets/scenes/demo.toml"), "-o",
                    str(tmp_path / "out.png"), f"--tolerance={tolerance}")
    assert_clean_failure(result, 2)
    assert "--tolerance must be a finite number >= 0" in result.stderr
    assert not (tmp_path / "out.png").exists()
