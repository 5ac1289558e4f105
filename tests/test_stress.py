"""The shipped shaders (Phong, OrenNayar, Toon, TexturedPhong with its brick map) under
extreme but legal inputs.

Every frame's float output must be finite everywhere (no NaN or Inf) and inside [0, 1] (the
shaders clamp with ``min(color, 1)`` and nothing is negative). Where a case knows more, it
checks more: materials that cannot respond to light ("dark") must show exactly their ambient
term whatever the lights do (GLSL ``min(NaN, 1)`` may hide a NaN as 1.0, which this
catches), clamped spot angles must equal their clamp, out-of-range lights must equal no
light, and the nearer of two overlapping spheres must win the depth test.

``pytest -s tests/test_stress.py`` prints a table of every frame tried.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import pytest
from reference import reference_sphere

from wgshlb.language.library import Library
from wgshlb.material import Material
from wgshlb.render.renderer import Renderer
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import MeshData, builtin_mesh
from wgshlb.scene.model import Camera, Light, Scene

ROOT = Path(__file__).resolve().parent.parent
SHADERS = ["Phong", "OrenNayar", "Toon", "TexturedPhong"]
SIZE = 65  # odd: the center pixel's center is exactly on the view axis
LEVEL = 3  # icosphere subdivision: 1,280 triangles; (0, 0, 1) is a vertex from level 1 on
REFERENCE_LEVEL = 5  # 20,480 triangles: interpolated normals close to the analytic sphere's
ONE_STEP = 1 / 255
AMBIENT = (0.1, 0.1, 0.12, 1.0)
BACKGROUND = (0.0, 0.0, 0.0, 0.0)  # alpha 0: every shader writes alpha 1 where it draws
CAMERA = Camera(fov=30.0, position=(0.0, 0.0, 5.0), near=0.5, far=50.0)
PARALLEL = Camera(projection="parallel", height=2.6, position=(0.0, 0.0, 5.0))
HEAD_ON = Light(type="directional", direction=(0.0, 0.0, -1.0))  # along the view, to -Z

# What a material whose lit terms are zero shows: only the ambient term.
DARK: dict[str, dict[str, tuple[float, ...] | float]] = {
    "Phong": {"Diffuse": (0.0, 0.0, 0.0, 0.0), "Spot": (0.0, 0.0, 0.0, 0.0)},
    "OrenNayar": {"albedo": 0.0},
    "Toon": {"partialIntensity": 0.0, "fullIntensity": 0.0},
    # A black tint makes the sampled albedo black, keeping the map's alpha (1).
    "TexturedPhong": {"Tint": (0.0, 0.0, 0.0, 1.0), "Spot": (0.0, 0.0, 0.0, 0.0)},
}


# --------------------------------------------------------------------------- the table


@dataclass
class Row:
    case: str
    shader: str
    finite: int  # finite float values of the frame
    total: int
    drawn: int  # pixels with alpha > 0 (the background's alpha is 0)
    low: float  # min and max of the drawn pixels' RGB
    high: float
    note: str = ""


ROWS: list[Row] = []


@pytest.fixture(scope="module", autouse=True)
def table() -> Iterator[None]:
    yield
    if not ROWS:
        return
    width = max(len(row.case) for row in ROWS)
    lines = [f"\n{'case':<{width}}  {'shader':<13}  {'finite values':>13}  {'drawn':>5}  "
             f"{'RGB min':>8}  {'RGB max':>8}  note"]
    for row in ROWS:
        lines.append(f"{row.case:<{width}}  {row.shader:<13}  {row.finite:>6}/{row.total:<6}  "
                     f"{row.drawn:>5}  {row.low:>8.3g}  {row.high:>8.3g}  {row.note}")
    print("\n".join(lines))


def fmt(pixel: np.ndarray) -> str:
    return "(" + ", ".join(f"{float(v):.3g}" for v in pixel) + ")"


def check(case: str, shader: str, image: np.ndarray, note: str = "") -> np.ndarray:
    """Record the frame in the table; it must be finite and within [0, 1]."""
    finite = np.isfinite(image)
    drawn = image[..., 3] > 0
    rgb = image[drawn][:, :3]
    rgb = rgb[np.isfinite(rgb)]
    low, high = (float(rgb.min()), float(rgb.max())) if rgb.size else (math.nan, math.nan)
    ROWS.append(Row(case, shader, int(finite.sum()), image.size, int(drawn.sum()), low, high,
                    note))
    bad = np.argwhere(~finite.all(axis=-1))
    assert finite.all(), (f"{case} / {shader}: {(~finite).sum()} non-finite values, first "
                          f"pixels (row, col) {bad[:5].tolist()}: {image[tuple(bad[0])]}")
    assert image.min() >= 0.0 and image.max() <= 1.0, \
        f"{case} / {shader}: values in {image.min()}..{image.max()}"
    return image


# --------------------------------------------------------------------------- helpers
# (the `renderer` and `library` fixtures are in conftest.py)


def material(library: Library, shader: str,
             values: dict[str, tuple[float, ...] | float] | None = None) -> Material:
    """A material with the values set in order (ranges that name another property, like
    Toon's, are checked against that property's current value)."""
    made = Material(library.shaders[shader])
    for name, value in (values or {}).items():
        made[name] = value
    return made


def sphere(made: Material, position: tuple[float, float, float] = (0.0, 0.0, 0.0),
           radius: float = 1.0, name: str = "sphere", level: int = LEVEL) -> RenderActor:
    return RenderActor(name, builtin_mesh("sphere", level), f"sphere:{level}", made,
                       position=position, scale=(radius, radius, radius))


def scene(lights: list[Light], camera: Camera = CAMERA,
          ambient: tuple[float, float, float, float] = AMBIENT) -> Scene:
    # A scene without lights gets Ds's default light: "no light" is one light turned off.
    return Scene(camera=camera, lights=lights or [Light(on=False)], ambient=ambient,
                 background=BACKGROUND)


def render(renderer: Renderer, frame: Scene, actors: list[RenderActor], size: int = SIZE,
           msaa: int = 1) -> np.ndarray:
    return renderer.render(frame, actors, size, size, msaa).image


def dark_value(shader: str, made: Material, ambient: tuple[float, ...] = AMBIENT) -> np.ndarray:
    """The float32 color a DARK material shows under any light."""
    light = np.asarray(ambient, dtype=np.float32)
    if shader == "Phong":
        return np.minimum(light * made["Ambient"].astype(np.float32), np.float32(1.0))
    if shader in ("OrenNayar", "TexturedPhong"):
        return np.array([0.0, 0.0, 0.0, 1.0], dtype=np.float32)
    base = made["Base"].astype(np.float32)
    return np.append(np.minimum(light[:3] * base[:3], np.float32(1.0)), base[3])


def assert_only(image: np.ndarray, value: np.ndarray, what: str) -> None:
    """Every drawn pixel (alpha > 0) shows `value`; at least one is drawn."""
    drawn = image[..., 3] > 0
    assert drawn.any(), f"{what}: nothing drawn"
    error = np.abs(image[drawn] - value).max()
    assert error <= 1e-6, (f"{what}: drawn pixels differ from {value.tolist()} by up to "
                           f"{error:.3g} (a hidden NaN or Inf clamps to 1)")


def covered(image: np.ndarray) -> int:
    return int((image[..., 3] > 0).sum())


# --------------------------------------------------------------------------- properties

# (case, values set in this order): both ends of every range.
PROPERTY_CASES: dict[str, list[tuple[str, dict[str, tuple[float, ...] | float]]]] = {
    "Phong": [
        ("Shine=0", {"Shine": 0.0}),
        ("Shine=1000", {"Shine": 1000.0}),
        ("Diffuse=0", {"Diffuse": (0.0, 0.0, 0.0, 0.0)}),
        ("Diffuse=1", {"Diffuse": (1.0, 1.0, 1.0, 1.0)}),
        ("Spot=0", {"Spot": (0.0, 0.0, 0.0, 0.0)}),
        ("Spot=1", {"Spot": (1.0, 1.0, 1.0, 1.0)}),
        ("Spot=1 Shine=0", {"Spot": (1.0, 1.0, 1.0, 1.0), "Shine": 0.0}),
        ("Spot=1 Shine=1000", {"Spot": (1.0, 1.0, 1.0, 1.0), "Shine": 1000.0}),
        ("all 0", {"Ambient": (0.0, 0.0, 0.0, 0.0), "Diffuse": (0.0, 0.0, 0.0, 0.0),
                   "Spot": (0.0, 0.0, 0.0, 0.0), "Shine": 0.0}),
        ("all 1, Shine=1000", {"Ambient": (1.0, 1.0, 1.0, 1.0), "Diffuse": (1.0, 1.0, 1.0, 1.0),
                               "Spot": (1.0, 1.0, 1.0, 1.0), "Shine": 1000.0}),
    ],
    "OrenNayar": [
        (f"roughness={r:g} albedo={a:g}", {"roughness": r, "albedo": a})
        for r in (0.0, 1.0) for a in (0.0, 1.0)
    ],
    "Toon": [
        ("thresholds equal -1", {"partialThreshold": -1.0, "fullThreshold": -1.0}),
        ("thresholds equal 0.5", {"partialThreshold": 0.5, "fullThreshold": 0.5}),
        ("thresholds equal 1", {"fullThreshold": 1.0, "partialThreshold": 1.0}),
        ("intensities 0", {"partialIntensity": 0.0, "fullIntensity": 0.0}),
        ("intensities equal 1", {"partialIntensity": 1.0}),
        ("intensities equal 0.5", {"fullIntensity": 0.5}),
        ("thresholds equal, intensities 0",
         {"partialThreshold": 0.2, "fullThreshold": 0.2, "partialIntensity": 0.0,
          "fullIntensity": 0.0}),
        ("Base 0", {"Base": (0.0, 0.0, 0.0, 1.0)}),
        ("Base 1", {"Base": (1.0, 1.0, 1.0, 1.0)}),
    ],
}
PROPERTY_PARAMS = [(shader, case, values) for shader, cases in PROPERTY_CASES.items()
                   for case, values in cases]

# Ordinary lights, as tests/test_render.py uses them.
ORDINARY = [
    Light(type="point", color=(0.8, 0.7, 0.6, 1.0), position=(-3.0, 3.0, 4.0),
          falloff="linear", range=0.0),
    Light(type="spot", color=(0.5, 0.6, 0.9, 1.0), position=(2.0, 1.0, 5.0),
          direction=(-0.35, -0.2, -1.0), angle=35.0),
    Light(type="directional", color=(0.3, 0.3, 0.3, 1.0), direction=(1.0, -0.5, -0.3)),
]
# Eight harsh lights at once (MAX_LIGHTS): on the surface, 1e-4 off it with 1/d^2, at the
# center, behind, grazing, head-on both ways.
HARSH = [
    Light(type="point", position=(0.0, 0.0, 1.0), falloff="quadratic"),
    Light(type="point", position=(0.6, 0.0, 0.8 + 1e-4), falloff="quadratic"),
    Light(type="spot", position=(0.0, 0.0, 1.0), direction=(0.0, 0.0, -1.0), angle=179.0,
          falloff="linear"),
    Light(type="point", position=(0.0, 0.0, 0.0), falloff="linear"),
    Light(type="point", position=(0.0, 0.0, -3.0)),
    Light(type="directional", direction=(1.0, 0.0, 0.0)),
    HEAD_ON,
    Light(type="directional", direction=(0.0, 0.0, 1.0)),
]


def continuous(image: np.ndarray) -> np.ndarray:
    """Pixels without a jump (a toon band or spot cone edge) in their 3x3 neighbourhood."""
    padded = np.pad(image, ((1, 1), (1, 1), (0, 0)), mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, (3, 3), axis=(0, 1))
    spread = windows.max(axis=(-2, -1)) - windows.min(axis=(-2, -1))
    return (spread < 0.1).all(axis=-1)


@pytest.mark.parametrize(("shader", "case", "values"), PROPERTY_PARAMS,
                         ids=[f"{s}-{c}" for s, c, _ in PROPERTY_PARAMS])
def test_property_extremes(renderer: Renderer, library: Library, shader: str, case: str,
                           values: dict[str, tuple[float, ...] | float]) -> None:
    made = material(library, shader, values)
    for lights_name, lights in (("ordinary lights", ORDINARY), ("8 harsh lights", HARSH)):
        for camera in (CAMERA, PARALLEL):
            image = render(renderer, scene(lights, camera), [sphere(made)])
            check(f"{case}, {lights_name}, {camera.projection}", shader, image)
            if case != "all 0":  # Phong's alpha is 0 there too, like the background's
                assert covered(image) > 0.2 * SIZE * SIZE
    # Under ordinary lights the values are right, not just finite: the float64 reference
    # within one 8-bit step (a finer sphere, where its normals match the analytic ones).
    current = {p.name: made[p.name] for p in made.shader.properties}
    for camera in (CAMERA, PARALLEL):
        image = render(renderer, scene(ORDINARY, camera), [sphere(made, level=REFERENCE_LEVEL)])
        expected, _, interior = reference_sphere(
            SIZE, SIZE, asdict(camera), (0.0, 0.0, 0.0), 1.0, [asdict(x) for x in ORDINARY],
            AMBIENT, shader, current, BACKGROUND)
        compared = interior & continuous(expected)
        error = float(np.abs(image - expected)[compared].max())
        check(f"{case}, ordinary lights, {camera.projection}, level {REFERENCE_LEVEL}", shader,
              image, f"{error / ONE_STEP:.2f} steps from the reference, {compared.sum()} px")
        assert compared.sum() > 0.4 * interior.sum()
        assert error <= ONE_STEP
    # Zero the lit terms on top: the harsh lights must then add exactly nothing.
    dark = material(library, shader, {**values, **DARK[shader]})
    value = dark_value(shader, dark)
    if value[3] > 0:  # else nothing is told apart from the background
        for camera in (CAMERA, PARALLEL):
            image = render(renderer, scene(HARSH, camera), [sphere(dark)])
            name = f"{case} + dark, 8 harsh lights, {camera.projection}"
            check(name, shader, image)
            assert_only(image, value, name)


# --------------------------------------------------------------------------- lights

LIGHT_CASES: dict[str, list[Light]] = {
    "point on the surface (0,0,1)": [Light(type="point", position=(0.0, 0.0, 1.0))],
    "point on the surface, linear 1/d": [
        Light(type="point", position=(0.0, 0.0, 1.0), falloff="linear")],
    "point on the surface, quadratic 1/d^2": [
        Light(type="point", position=(0.0, 0.0, 1.0), falloff="quadratic")],
    "point on the surface (0.6,0,0.8) quadratic": [
        Light(type="point", position=(0.6, 0.0, 0.8), falloff="quadratic")],
    "spot on the surface, into it": [
        Light(type="spot", position=(0.0, 0.0, 1.0), direction=(0.0, 0.0, -1.0))],
    "spot on the surface, out of it": [
        Light(type="spot", position=(0.0, 0.0, 1.0), direction=(0.0, 0.0, 1.0))],
    "point at the center": [Light(type="point", position=(0.0, 0.0, 0.0))],
    "point at the center, quadratic": [
        Light(type="point", position=(0.0, 0.0, 0.0), falloff="quadratic")],
    "point behind the surface": [Light(type="point", position=(0.0, 0.0, -3.0))],
    "point just behind the surface": [
        Light(type="point", position=(0.0, 0.0, -1.0 - 1e-4), falloff="quadratic")],
    "point grazing (4,0,0)": [Light(type="point", position=(4.0, 0.0, 0.0))],
    "point grazing (0,1e3,0) linear": [
        Light(type="point", position=(0.0, 1e3, 0.0), falloff="linear")],
    "spot grazing": [Light(type="spot", position=(4.0, 0.0, 0.0), direction=(-1.0, 0.0, 0.0),
                           angle=90.0)],
    "directional grazing +X": [Light(type="directional", direction=(1.0, 0.0, 0.0))],
    "directional grazing -Y": [Light(type="directional", direction=(0.0, -1.0, 0.0))],
    "directional along the view (-Z)": [HEAD_ON],
    "directional against the view (+Z)": [
        Light(type="directional", direction=(0.0, 0.0, 1.0))],
    "directional zero direction": [Light(type="directional", direction=(0.0, 0.0, 0.0))],
    "point at the camera": [Light(type="point", position=CAMERA.position)],
}


@pytest.mark.parametrize("dark", [False, True], ids=["default", "dark"])
@pytest.mark.parametrize("shader", SHADERS)
@pytest.mark.parametrize("case", sorted(LIGHT_CASES))
def test_extreme_lights(renderer: Renderer, library: Library, case: str, shader: str,
                        dark: bool) -> None:
    made = material(library, shader, DARK[shader] if dark else None)
    for camera in (CAMERA, PARALLEL):
        image = render(renderer, scene(LIGHT_CASES[case], camera), [sphere(made)])
        name = f"{case}, {camera.projection}{', dark' if dark else ''}"
        check(name, shader, image)
        if dark:
            assert_only(image, dark_value(shader, made), name)


@pytest.mark.parametrize("shader", SHADERS)
def test_spot_angles_are_clamped(renderer: Renderer, library: Library, shader: str) -> None:
    made = material(library, shader)
    images: dict[float, np.ndarray] = {}
    for angle in (0.0, 1.0, 179.0, 300.0, -20.0, 1e9):
        spot = Light(type="spot", position=(0.0, 0.0, 4.0), direction=(0.0, 0.0, -1.0),
                     angle=angle)
        images[angle] = render(renderer, scene([spot]), [sphere(made)])
        check(f"spot angle {angle:g}", shader, images[angle])
    unlit = render(renderer, scene([]), [sphere(made)])
    assert np.array_equal(images[0.0], images[1.0])
    assert np.array_equal(images[-20.0], images[1.0])
    assert np.array_equal(images[300.0], images[179.0])
    assert np.array_equal(images[1e9], images[179.0])
    # 1 degree lights a few pixels at the center; 179 degrees most of the hemisphere.
    lit_1 = (np.abs(images[1.0] - unlit) > 1e-6).any(axis=-1).sum()
    lit_179 = (np.abs(images[179.0] - unlit) > 1e-6).any(axis=-1).sum()
    assert 0 < lit_1 < lit_179


# --------------------------------------------------------------------------- ranges


RANGE_POSITIONS = {"far": (-3.0, 3.0, 4.0), "5e-7 off the surface": (0.0, 0.0, 1.0 + 5e-7)}


@pytest.mark.parametrize("shader", SHADERS)
@pytest.mark.parametrize("falloff", ["constant", "linear", "quadratic"])
def test_tiny_and_huge_ranges(renderer: Renderer, library: Library, falloff: str,
                              shader: str) -> None:
    made = material(library, shader)
    unlit = render(renderer, scene([]), [sphere(made)])
    for where, position in RANGE_POSITIONS.items():
        for kind in ("point", "spot"):
            for light_range in (1e-6, 1e6, 1e30):
                norm = math.dist(position, (0.0, 0.0, 0.0))
                toward = (-position[0] / norm, -position[1] / norm, -position[2] / norm)
                light = Light(type=kind, position=position, falloff=falloff, range=light_range,
                              direction=toward)
                image = render(renderer, scene([light]), [sphere(made)])
                check(f"{kind} {where}, range {light_range:g}, {falloff}", shader, image)
                if light_range == 1e-6 and where == "far":
                    # Out of range: exactly as if there were no light.
                    assert np.array_equal(image, unlit)


@pytest.mark.parametrize("shader", SHADERS)
@pytest.mark.parametrize("falloff", ["linear", "quadratic"])
def test_infinite_range_at_tiny_distances(renderer: Renderer, library: Library,
                                          falloff: str, shader: str) -> None:
    for dark in (False, True):
        made = material(library, shader, DARK[shader] if dark else None)
        for gap in (1e-4, 1e-6, 1e-9):
            for direction in ((0.0, 0.0, 1.0), (0.6, 0.0, 0.8), (0.0, -0.8, 0.6)):
                x, y, z = ((1.0 + gap) * c for c in direction)
                position = (x, y, z)
                light = Light(type="point", position=position, falloff=falloff, range=0.0)
                image = render(renderer, scene([light]), [sphere(made)])
                name = f"point {gap:g} off the surface at {direction}, {falloff}" + \
                    (", dark" if dark else "")
                check(name, shader, image)
                if dark:
                    assert_only(image, dark_value(shader, made), name)


# --------------------------------------------------------------------------- degenerate meshes


def corner_uv(positions: np.ndarray) -> np.ndarray:
    """Texture coordinates of a quad in the XY plane from -1 to 1: x and y mapped to 0..1."""
    return (positions[:, :2] + 1.0) / 2.0


def zero_normal_sphere() -> MeshData:
    mesh = builtin_mesh("sphere", LEVEL)
    return MeshData(mesh.positions, np.zeros_like(mesh.normals), mesh.texcoords, mesh.indices,
                    mesh.center, mesh.radius)


def collapsed_mesh() -> MeshData:
    """A unit quad in the XY plane, and triangles with two (or three) identical vertices,
    zero normals on some, inside and around it."""
    positions = np.array([
        [-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0],   # the quad, facing +Z
        [0, 0, 0.5], [0.5, 0.5, 0.5],                      # a collapsed pair in front
        [-0.5, 0.2, 0.2], [-0.5, 0.2, 0.2],                # two identical vertices
        [0.3, -0.3, 0.3],                                  # a zero-area triangle's point
    ], dtype=np.float32)
    normals = np.array([
        [0, 0, 1], [0, 0, 1], [0, 0, 1], [0, 0, 1],
        [0, 0, 0], [0, 0, 1],
        [0, 0, 0], [0, 0, 0],
        [0, 0, 0],
    ], dtype=np.float32)
    indices = np.array([
        0, 1, 2, 0, 2, 3,  # the quad
        4, 4, 5,           # two identical vertices (one index repeated)
        6, 7, 5,           # two identical positions at different indices
        8, 8, 8,           # all three identical
        4, 5, 5,
    ], dtype=np.uint32)
    return MeshData(positions, normals, corner_uv(positions), indices, np.zeros(3),
                    math.sqrt(2.0))


def cancelling_mesh() -> MeshData:
    """A quad whose left normals face +Z and right ones -Z: the interpolated normal passes
    through zero on the center column (exactly, on the 65-pixel parallel view)."""
    positions = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float32)
    normals = np.array([[0, 0, 1], [0, 0, -1], [0, 0, -1], [0, 0, 1]], dtype=np.float32)
    return MeshData(positions, normals, corner_uv(positions), [0, 1, 2, 0, 2, 3], np.zeros(3),
                    math.sqrt(2.0))


DEGENERATE = {"zero normals": zero_normal_sphere, "collapsed triangles": collapsed_mesh,
              "cancelling normals": cancelling_mesh}
FLAT = Camera(projection="parallel", height=2.0, position=(0.0, 0.0, 5.0))


@pytest.mark.parametrize("shader", SHADERS)
@pytest.mark.parametrize("mesh_name", sorted(DEGENERATE))
def test_degenerate_meshes(renderer: Renderer, library: Library, mesh_name: str,
                           shader: str) -> None:
    mesh = DEGENERATE[mesh_name]()
    for dark in (False, True):
        made = material(library, shader, DARK[shader] if dark else None)
        actor = RenderActor(mesh_name, mesh, f"stress:{mesh_name}", made)
        for lights_name, lights in (("ordinary lights", ORDINARY), ("8 harsh lights", HARSH),
                                    ("head-on", [HEAD_ON])):
            for camera in (CAMERA, FLAT):
                image = render(renderer, scene(lights, camera), [actor])
                name = f"{mesh_name}, {lights_name}, {camera.projection}" + \
                    (", dark" if dark else "")
                check(name, shader, image)
                assert covered(image) > 0.2 * SIZE * SIZE
                if dark:
                    assert_only(image, dark_value(shader, made), name)
    if mesh_name == "collapsed triangles":
        return
    # A zero normal faces the eye, and so does every normal here once flipped: (0, 0, 1)
    # everywhere in a parallel view (on the center column the cancelling normals sum to
    # exactly zero). So every pixel shows what a quad facing the eye shows.
    made = material(library, shader)
    for name in made.textures:  # one texel: what varies over the mesh is only its normals
        made[name] = np.full((1, 1, 4), 200, np.uint8)
    dim = [replace(HEAD_ON, color=(0.3, 0.3, 0.3, 1.0))]  # Phong stays below 1
    facing = RenderActor("facing", facing_quad(), "stress:facing quad", made)
    expected = render(renderer, scene(dim, FLAT), [facing])[SIZE // 2, SIZE // 2]
    assert (expected[:3] < 0.9).all() and (expected[:3] > 0.2).any()
    actor = RenderActor(mesh_name, mesh, f"stress:{mesh_name}", made)
    image = render(renderer, scene(dim, FLAT), [actor])
    check(f"{mesh_name}, dim head-on, parallel", shader, image,
          f"facing quad {fmt(expected)}")
    assert_only(image, expected, f"{mesh_name}, dim head-on")


def facing_quad() -> MeshData:
    """A 2x2 quad in the XY plane facing +Z."""
    positions = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float32)
    normals = np.tile(np.float32([0, 0, 1]), (4, 1))
    return MeshData(positions, normals, corner_uv(positions), [0, 1, 2, 0, 2, 3], np.zeros(3),
                    math.sqrt(2.0))


def cupped_quad() -> MeshData:
    """A 2x2 quad in the XY plane whose normals (-x, -y, 1) tilt toward its center (they
    interpolate exactly so): a light at the center lights every other point of it."""
    positions = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float32)
    normals = np.array([[1, 1, 1], [-1, 1, 1], [-1, -1, 1], [1, -1, 1]]) / math.sqrt(3.0)
    return MeshData(positions, normals, corner_uv(positions), [0, 1, 2, 0, 2, 3], np.zeros(3),
                    math.sqrt(2.0))


@pytest.mark.parametrize("shader", SHADERS)
@pytest.mark.parametrize("kind", ["point", "spot"])
def test_light_exactly_at_a_fragment(renderer: Renderer, library: Library, kind: str,
                                     shader: str) -> None:
    """The center pixel of the parallel view of the quad is at (0, 0, 0) exactly, where the
    light is: there d == 0 and the light must not reach it (L would be 0 / 0); the pixels
    around it are lit."""
    center = SIZE // 2
    for dark in (False, True):
        made = material(library, shader, DARK[shader] if dark else None)
        actor = RenderActor("quad", cupped_quad(), "stress:cupped quad", made)
        unlit = render(renderer, scene([], FLAT), [actor])
        for falloff in ("constant", "linear", "quadratic"):
            light = Light(type=kind, position=(0.0, 0.0, 0.0), falloff=falloff,
                          direction=(1.0, 0.0, 0.0), angle=179.0)  # the spot lights +X
            image = render(renderer, scene([light], FLAT), [actor])
            name = f"{kind} exactly at a fragment, {falloff}{', dark' if dark else ''}"
            check(name, shader, image, f"center {fmt(image[center, center])}, "
                  f"next {fmt(image[center, center + 1])}")
            if dark:
                assert_only(image, dark_value(shader, made), name)
            else:
                assert np.array_equal(image[center, center], unlit[center, center])
                # The row to the right (+X) is lit: Toon from N.L > 0.3, 10 pixels on.
                right = image[center, center + 1:, :3] > unlit[center, center + 1:, :3] + 0.01
                assert right.any(axis=-1).sum() >= center - 10, image[center, center:, 0]


# --------------------------------------------------------------------------- scene scale


def scaled_scene(scale: float, falloff: str) -> Scene:
    """The same picture at any scale: positions, distances, ranges and the camera scaled;
    finite-range falloff depends on d / range only."""
    s = scale
    camera = Camera(fov=30.0, position=(0.0, 0.0, 5.0 * s), target=(0.1 * s, 0.0, -0.5 * s),
                    near=0.5 * s, far=50.0 * s)
    lights = [
        Light(type="point", color=(0.8, 0.7, 0.6, 1.0), position=(-3.0 * s, 3.0 * s, 4.0 * s),
              falloff=falloff, range=10.0 * s),
        Light(type="spot", color=(0.5, 0.6, 0.9, 1.0), position=(2.0 * s, 1.0 * s, 5.0 * s),
              direction=(-0.35, -0.2, -1.0), angle=35.0, falloff=falloff, range=20.0 * s),
        Light(type="directional", color=(0.3, 0.3, 0.3, 1.0), direction=(1.0, -0.5, -0.3)),
    ]
    return scene(lights, camera)


@pytest.mark.parametrize("shader", SHADERS)
@pytest.mark.parametrize("scale", [1e-6, 1e6])
def test_scene_scales(renderer: Renderer, library: Library, scale: float, shader: str) -> None:
    made = material(library, shader)
    for falloff in ("constant", "linear", "quadratic"):
        pictures = []
        for s in (1.0, scale):
            actor = sphere(made, (0.1 * s, 0.0, -0.5 * s), radius=s)
            pictures.append(render(renderer, scaled_scene(s, falloff), [actor]))
        unit, image = pictures
        differ = (np.abs(image - unit) > 2 / 255).any(axis=-1)
        check(f"scale {scale:g}, {falloff} finite range", shader, image,
              f"{differ.sum()} px differ from scale 1")
        assert covered(image) > 0.2 * SIZE * SIZE
        assert differ.sum() <= 0.02 * SIZE * SIZE  # silhouette pixels at most
        # Infinite range: 1/d and 1/d^2 get huge (1e-6) or tiny (1e6), still finite.
        infinite = scaled_scene(scale, falloff)
        infinite.lights = [replace(light, range=0.0) for light in infinite.lights]
        check(f"scale {scale:g}, {falloff} infinite range", shader,
              render(renderer, infinite, [actor]))
        # A light 1e-4 (relative) off the surface at this scale.
        close = Light(type="point", position=(0.1 * scale, 0.0, (0.5 + 1e-4) * scale),
                      falloff=falloff)
        check(f"scale {scale:g}, {falloff} light 1e-4*scale off", shader,
              render(renderer, replace(infinite, lights=[close]), [actor]))


# --------------------------------------------------------------------------- depth order


@dataclass(frozen=True)
class Pair:
    name: str
    near: tuple[float, float]  # (z, radius)
    far: tuple[float, float]
    background_pixel: tuple[int, int]  # on the far sphere only


PAIRS = [
    Pair("z=0 r=1 before z=-50 r=30", (0.0, 1.0), (-50.0, 30.0), (6, 6)),
    Pair("z=-1e5 r=1e4 before z=-1.5e5 r=5e4", (-1e5, 1e4), (-1.5e5, 5e4), (32, 12)),
    Pair("z=0 r=1 before z=-4.01 r=3 (0.01 apart)", (0.0, 1.0), (-4.01, 3.0), (32, 8)),
]
DEEP = Camera(fov=45.0, position=(0.0, 0.0, 5.0), near=1e-4, far=1e7)


def flat_toon(library: Library, rgb: tuple[float, float, float]) -> Material:
    """A Toon material that shows its Base color exactly under a head-on light."""
    return material(library, "Toon", {"Base": (*rgb, 1.0), "partialThreshold": -1.0,
                                      "fullThreshold": -1.0})


@pytest.mark.parametrize("msaa", [1, 4])
@pytest.mark.parametrize("swap", [False, True], ids=["red-near", "blue-near"])
@pytest.mark.parametrize("pair", PAIRS, ids=[p.name for p in PAIRS])
def test_nearer_sphere_wins(renderer: Renderer, library: Library, pair: Pair, swap: bool,
                            msaa: int) -> None:
    red, blue = flat_toon(library, (1.0, 0.0, 0.0)), flat_toon(library, (0.0, 0.0, 1.0))
    near, far = (blue, red) if swap else (red, blue)
    # The draw order follows the materials (sorted by shader and material), so swapping
    # the colors also swaps which sphere is drawn first.
    actors = [sphere(far, (0.0, 0.0, pair.far[0]), pair.far[1], "far"),
              sphere(near, (0.0, 0.0, pair.near[0]), pair.near[1], "near")]
    expected_near = near["Base"].astype(np.float32)
    expected_far = far["Base"].astype(np.float32)
    center = SIZE // 2
    for camera in (DEEP, replace(DEEP, projection="parallel", height=2.6 * pair.near[1],
                                 position=(0.0, 0.0, pair.near[0] + 5.0 * pair.near[1]),
                                 target=(0.0, 0.0, pair.near[0]))):
        frame = scene([HEAD_ON], camera, ambient=(0.0, 0.0, 0.0, 1.0))
        image = render(renderer, frame, actors, msaa=msaa)
        nearer = "blue" if swap else "red"
        check(f"depth: {pair.name}, {nearer} nearer, {camera.projection}, msaa {msaa}", "Toon",
              image, f"center {fmt(image[center, center])}")
        tol = 1e-3 if msaa > 1 else 0.0  # rgba16float storage when multisampled
        if camera.projection == "perspective":
            # The eye sees the far sphere around the near one.
            y, x = pair.background_pixel
            assert np.abs(image[y, x] - expected_far).max() <= tol, image[y, x]
        for y, x in ((center, center), (center - 3, center + 2), (center + 4, center - 4)):
            assert np.abs(image[y, x] - expected_near).max() <= tol, (
                f"{pair.name} {camera.projection}: pixel {(y, x)} shows {image[y, x]}, "
                f"the nearer sphere is {expected_near}")


# --------------------------------------------------------------------------- inside


@pytest.mark.parametrize("shader", SHADERS)
def test_camera_inside_a_sphere(renderer: Renderer, library: Library, shader: str) -> None:
    made = material(library, shader)
    inside = Camera(fov=60.0, position=(0.0, 0.0, 0.0), target=(0.0, 0.0, -1.0), near=0.01,
                    far=100.0)
    lights_cases = {
        "point at the eye": [Light(type="point", position=(0.0, 0.0, 0.0))],
        "point at the eye, quadratic": [
            Light(type="point", position=(0.0, 0.0, 0.0), falloff="quadratic")],
        "point on the far wall": [
            Light(type="point", position=(0.0, 0.0, -10.0), falloff="quadratic")],
        "directional along the view": [HEAD_ON],
        "8 harsh lights": HARSH,
    }
    dark = material(library, shader, DARK[shader])
    for name, lights in lights_cases.items():
        for look in ((0.0, 0.0, -1.0), (0.0, 1.0, 0.0), (1.0, 1.0, 1.0)):
            up = (1.0, 0.0, 0.0) if look == (0.0, 1.0, 0.0) else (0.0, 1.0, 0.0)
            camera = replace(inside, target=look, up=up)
            image = render(renderer, scene(lights, camera), [sphere(made, radius=10.0)])
            check(f"inside r=10, {name}, looking {look}", shader, image)
            assert covered(image) == SIZE * SIZE, "the inner faces fill the view"
            image = render(renderer, scene(lights, camera), [sphere(dark, radius=10.0)])
            check(f"inside r=10, {name}, looking {look}, dark", shader, image)
            assert covered(image) == SIZE * SIZE
            assert_only(image, dark_value(shader, dark), f"inside, {name}, dark")
    if shader == "Toon":
        # Lit from the eye the inner faces face it: N.L ~ 1, full intensity everywhere.
        flat = flat_toon(library, (0.0, 1.0, 0.0))
        frame = scene([Light(type="point", position=(0.0, 0.0, 0.0))], inside,
                      ambient=(0.0, 0.0, 0.0, 1.0))
        image = render(renderer, frame, [sphere(flat, radius=10.0)])
        assert_only(image, np.array([0.0, 1.0, 0.0, 1.0], dtype=np.float32),
                    "inside, Toon lit from the eye")
