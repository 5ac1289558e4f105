"""Issue 20's rough edges: flags that would do nothing are usage errors, the OBJ warning
only where a texture is sampled, OBJ normals welded by position and split at creases, the
PNG's alpha as coverage, the ray tracer at the rasterizer's level of detail, `compile ms`
in --stats, the editor's framing and a missing image's resolved path."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, require_adapter
from PIL import Image

from wgshlb.editor.navigation import fitted
from wgshlb.render.frame_data import projection_matrix
from wgshlb.render.raytracer import RayTracer
from wgshlb.render.renderer import Renderer
from wgshlb.scene.meshes import CREASE_DEGREES, load_obj
from wgshlb.scene.model import Camera
from wgshlb.session import Session

SHADERS = ROOT / "assets/shaders"


def wgshlb(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "wgshlb", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def assert_clean(result: subprocess.CompletedProcess[str], code: int) -> None:
    assert result.returncode == code, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr


def scene(folder: Path, material: str, actors: str, extra: str = "") -> Path:
    path = folder / "scene.toml"
    path.write_text(f'size = [64, 48]\nshaders = ["{SHADERS}"]\n{extra}\n'
                    f'[[lights]]\ntype = "point"\nposition = [2.0, 3.0, 4.0]\n\n'
                    f'[materials.m]\n{material}\n\n{actors}')
    return path


# --------------------------------------------------------------------------- flags


@pytest.mark.parametrize(("extra", "message"), [
    (("--bounces", "2"), "--bounces does nothing without --raytrace"),
    (("--bounces", "1"), "--bounces does nothing without --raytrace"),  # the default, given
    (("--no-shadows",), "--no-shadows does nothing without --raytrace"),
    (("--gl-layout", "std140"), "--gl-layout does nothing without --backend gl"),
    (("--raytrace", "--gl-layout", "shared"), "--gl-layout does nothing without --backend gl"),
])
def test_render_flags_that_would_do_nothing_are_usage_errors(
        tmp_path: Path, extra: tuple[str, ...], message: str) -> None:
    result = wgshlb("render", "assets/scenes/demo.toml", "-o", str(tmp_path / "o.png"), *extra)
    assert_clean(result, 2)
    assert f"wgshlb: error: {message}" in result.stderr.splitlines()
    assert not (tmp_path / "o.png").exists()


def test_layout_rules_with_compare_is_a_usage_error() -> None:
    result = wgshlb("layout", "assets/shaders/phong.shlb", "--compare", "--rules", "std140")
    assert_clean(result, 2)
    assert "wgshlb: error: --rules does nothing with --compare" in result.stderr.splitlines()
    shown = wgshlb("layout", "assets/shaders/phong.shlb", "--rules", "std430", "--json")
    assert_clean(shown, 0)
    assert '"rules": "std430"' in shown.stdout


# --------------------------------------------------------------------------- messages


def test_a_missing_image_names_the_path_it_resolved(tmp_path: Path) -> None:
    path = scene(tmp_path, 'shader = "TexturedPhong"\nalbedoMap = "nope.png"',
                 '[[actors]]\nmaterial = "m"\nmesh = "box"\n')
    result = wgshlb("render", str(path), "-o", str(tmp_path / "o.png"))
    assert_clean(result, 1)
    line = path.read_text().splitlines().index('albedoMap = "nope.png"') + 1
    resolved = os.path.realpath(tmp_path / "nope.png")
    assert (f"{path}:{line}:1: error: materials.m.albedoMap: cannot read image nope.png "
            f"({resolved}): "
            f"{os.strerror(2)}") in result.stderr


def test_the_obj_warning_comes_only_where_a_texture_is_sampled(tmp_path: Path) -> None:
    (tmp_path / "tri.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    actor = '[[actors]]\nmaterial = "{}"\nmesh = "tri.obj"\n'
    plain = scene(tmp_path, 'shader = "Phong"', actor.format("m"))
    assert Session.open(plain).file.warnings == []
    textured = scene(tmp_path, 'shader = "Phong"',
                     actor.format("m") + actor.format("t"),
                     '[materials.t]\nshader = "TexturedPhong"\n')
    (warning,) = Session.open(textured).file.warnings
    # At the first actor whose material samples a texture, the second.
    assert warning.message.startswith("actors[1].mesh: OBJ file ")
    assert "has no texture coordinates (vt)" in warning.message
    lines = textured.read_text().splitlines()
    assert warning.line == [i for i, t in enumerate(lines, 1) if t == 'mesh = "tri.obj"'][1]


# --------------------------------------------------------------------------- OBJ normals


def reference_normals(positions: np.ndarray, faces: np.ndarray) -> dict[tuple, np.ndarray]:
    """float64, one face at a time: each position's angle-weighted sum of the unit normals
    of the faces around it (all smooth: the meshes below have no crease), made unit."""
    sums: dict[tuple, np.ndarray] = {}
    for face in faces:
        corners = positions[face]
        normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
        normal /= np.linalg.norm(normal)
        for k in range(3):
            a = corners[(k + 1) % 3] - corners[k]
            b = corners[(k + 2) % 3] - corners[k]
            angle = math.acos(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
            key = tuple(corners[k])
            sums[key] = sums.get(key, np.zeros(3)) + angle * normal
    return {key: total / np.linalg.norm(total) for key, total in sums.items()}


def write_obj(path: Path, positions: np.ndarray, uv: np.ndarray, faces: np.ndarray) -> None:
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in positions.tolist()]
    lines += [f"vt {u!r} {v!r}" for u, v in uv.tolist()]
    lines += ["f " + " ".join(f"{i + 1}/{i + 1}" for i in face) for face in faces.tolist()]
    path.write_text("\n".join(lines) + "\n")


def uv_sphere(columns: int = 24, rows: int = 12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A latitude-longitude sphere whose seam column is duplicated (u = 0 and u = 1), as
    UV-mapped exports are: the same positions, split only for their texture coordinates.
    The poles are a ring of tiny triangles (no degenerate ones)."""
    theta = np.linspace(0.05, math.pi - 0.05, rows + 1)
    phi = np.linspace(0.0, 2 * math.pi, columns + 1)
    phi[-1] = 0.0  # exactly the first column's positions
    t, p = np.meshgrid(theta, phi, indexing="ij")
    positions = np.stack([np.sin(t) * np.cos(p), np.cos(t), -np.sin(t) * np.sin(p)], axis=-1)
    u, v = np.meshgrid(np.linspace(0, 1, columns + 1), np.linspace(1, 0, rows + 1))
    index = np.arange((rows + 1) * (columns + 1)).reshape(rows + 1, columns + 1)
    a, b = index[:-1, :-1], index[:-1, 1:]
    c, d = index[1:, :-1], index[1:, 1:]
    faces = np.concatenate([np.stack([a, c, d], -1).reshape(-1, 3),
                            np.stack([a, d, b], -1).reshape(-1, 3)])
    return positions.reshape(-1, 3), np.stack([u, v], -1).reshape(-1, 2), faces


def test_obj_normals_are_welded_across_a_uv_seam(tmp_path: Path) -> None:
    positions, uv, faces = uv_sphere()
    write_obj(tmp_path / "sphere.obj", positions, uv, faces)
    mesh = load_obj(tmp_path / "sphere.obj")
    expected = reference_normals(np.asarray(positions, np.float32).astype(np.float64), faces)
    seam = 0
    for position, normal, texcoord in zip(mesh.positions.tolist(), mesh.normals,
                                          mesh.texcoords.tolist(), strict=True):
        np.testing.assert_allclose(normal, expected[tuple(position)], atol=2e-6)
        seam += texcoord[0] == 1.0
    # The seam's 13 positions still have vertices at u = 1 (split for their texture
    # coordinates), sharing their normals with those at u = 0.
    assert seam >= 13


def test_obj_normals_keep_a_cube_split_per_face_hard(tmp_path: Path) -> None:
    corners = np.array([[x, y, z] for x in (-1.0, 1.0) for y in (-1.0, 1.0) for z in (-1.0, 1.0)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    positions = np.array([corners[i] for quad in quads for i in quad])  # 4 a face, as exported
    uv = np.tile([[0, 0], [1, 0], [1, 1], [0, 1]], (6, 1)).astype(np.float64)
    faces = np.array([[4 * f, 4 * f + 1, 4 * f + 2] for f in range(6)]
                     + [[4 * f, 4 * f + 2, 4 * f + 3] for f in range(6)])
    write_obj(tmp_path / "cube.obj", positions, uv, faces)
    mesh = load_obj(tmp_path / "cube.obj")
    assert CREASE_DEGREES < 90  # so that the faces meet at hard edges
    tri = mesh.positions.astype(np.float64)[mesh.indices.reshape(-1, 3)]
    face_normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    face_normals /= np.linalg.norm(face_normals, axis=1, keepdims=True)
    for corner in range(3):
        np.testing.assert_allclose(mesh.normals[mesh.indices.reshape(-1, 3)[:, corner]],
                                   face_normals, atol=1e-6)


# --------------------------------------------------------------------------- frames


def test_png_alpha_is_coverage_on_every_backend(tmp_path: Path) -> None:
    require_adapter()
    path = scene(tmp_path, 'shader = "Toon"\nBase = [0.9, 0.45, 0.2, 0.3]',
                 '[[actors]]\nmaterial = "m"\nmesh = "sphere"\n',
                 "background = [0.0, 0.0, 0.0, 0.25]")
    for backend in ((), ("--backend", "gl"), ("--raytrace",)):
        result = wgshlb("render", str(path), "-o", str(tmp_path / "o.png"), "--float",
                        str(tmp_path / "o.npy"), *backend)
        assert_clean(result, 0)
        alpha = np.asarray(Image.open(tmp_path / "o.png"))[..., 3]
        shaded = np.load(tmp_path / "o.npy")[..., 3]
        drawn = np.isclose(shaded, 0.3)  # --float keeps the shader's alpha
        assert drawn.sum() > 100 and (drawn | np.isclose(shaded, 0.25)).all(), backend
        assert (alpha[drawn] == 255).all() and (alpha[~drawn] == round(0.25 * 255)).all()


LOD_SCENE = """
[camera]
position = [0.0, 0.5, 7.0]

[[actors]]
material = "m"
mesh = "torus"
position = [-1.3, 0.0, 0.0]
rotation = [60.0, 0.0, 0.0]

[[actors]]
material = "m"
mesh = "cone"
position = [1.3, 0.0, 0.0]
scale = [0.8, 0.8, 0.8]
"""


def interior(covered: np.ndarray) -> np.ndarray:
    """Pixels whose 3x3 neighbourhood is all covered: away from the outlines."""
    padded = np.pad(covered, 1)
    height, width = covered.shape
    return np.all([padded[1 + dy:1 + dy + height, 1 + dx:1 + dx + width]
                   for dy in (-1, 0, 1) for dx in (-1, 0, 1)], axis=0)


def test_the_tracer_draws_the_rasterizers_level_of_detail(tmp_path: Path) -> None:
    require_adapter()
    path = scene(tmp_path, 'shader = "OrenNayar"', LOD_SCENE)
    session = Session.open(path)
    assert all(actor.lod is not None for actor in session.actors)  # tessellation "auto"
    with Renderer(isolate=False) as renderer:
        raster = renderer.render(session.scene, session.actors, 160, 120, coverage=True)
    with RayTracer(isolate=False, shadows=False, bounces=0) as tracer:
        traced = tracer.render(session.scene, session.actors, 160, 120, coverage=True)
    assert raster.coverage is not None and traced.coverage is not None
    inside = interior(raster.coverage == 1) & interior(traced.coverage == 1)
    assert inside.sum() > 10000
    difference = np.abs(raster.image - traced.image).max(axis=2)[inside]
    # The cone's apex, where a rasterizer and a tracer interpolate its normals apart, is
    # the one place over a step (a pixel or two); the levels' own differences were 177.
    assert difference.max() <= 2 / 255
    assert (difference > 1 / 255).sum() <= 3


@pytest.mark.parametrize("backend", [(), ("--raytrace",)])
def test_stats_report_compile_time_apart(tmp_path: Path, backend: tuple[str, ...]) -> None:
    require_adapter()
    result = wgshlb("render", "assets/scenes/demo.toml", "-o", str(tmp_path / "o.png"),
                    "--size", "48", "20", "--stats", *backend)
    assert_clean(result, 0)
    rows = dict(line.strip().rsplit(None, 1) for line in result.stdout.splitlines()
                if line.startswith("  "))
    assert float(rows["compile ms"]) >= 0


# --------------------------------------------------------------------------- editor


@pytest.mark.parametrize("projection", ["perspective", "parallel"])
def test_a_narrow_viewport_keeps_the_scenes_horizontal_field_of_view(projection: str) -> None:
    camera = Camera(projection=projection, fov=40.0, height=3.0)
    image, panel = 480 / 200, 654 / 576  # demo.toml's image in the editor's panel
    shown = fitted(camera, image, panel)
    # x in clip space per unit of view space: the same across, so nothing is cut.
    assert projection_matrix(shown, panel)[0, 0] == pytest.approx(
        projection_matrix(camera, image)[0, 0], rel=1e-12)
    assert fitted(camera, image, 3.0) == camera  # wider: the vertical one kept
