"""Hardening of the renderer: a shader without properties, a zero scale, and what the
adapter does with a long loop, each checked against a GPU readback or numpy."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from wgshlb.diagnostics import SourceFile
from wgshlb.language.library import Library, check_file
from wgshlb.language.model import Shader
from wgshlb.material import Material
from wgshlb.render.frame_data import actor_records, look_at, model_matrices, normal_matrices
from wgshlb.render.renderer import Renderer
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import builtin_mesh
from wgshlb.scene.model import Camera, Light, Scene

ROOT = Path(__file__).resolve().parent.parent
ONE_STEP = 1 / 255
PLAIN = ("Shader Plain { Method { color MainShader() "
         "{ return vec4(0.25, 0.5, 0.75, 1.0); } } }\n")
PLAIN_COLOR = [0.25, 0.5, 0.75, 1.0]
FLAT = Scene(camera=Camera(projection="parallel", height=2.0, position=(0.0, 0.0, 5.0)),
             background=(0.0, 0.0, 0.0, 1.0))


def shader_of(text: str) -> Shader:
    result = check_file(SourceFile("test.shlb", text))
    assert not result.diagnostics, [d.format() for d in result.diagnostics]
    (shader,) = result.shaders
    return shader


# --- 1. a shader without a Property block ---


def test_a_shader_without_properties_renders(renderer: Renderer) -> None:
    material = Material(shader_of(PLAIN))
    assert material.layout.size == 0
    actor = RenderActor("box", builtin_mesh("box"), "box:None", material, scale=(0.5, 0.5, 0.5))
    frame = renderer.render(FLAT, [actor], 32, 32)
    image = frame.image
    # The box spans the middle half of the view: its pixels are the shader's colour.
    assert image[10:22, 10:22].reshape(-1, 4).tolist() == [PLAIN_COLOR] * 144
    assert image[:4].reshape(-1, 4).tolist() == [[0.0, 0.0, 0.0, 1.0]] * 128
    assert frame.stats.material_bytes == 0  # an empty block has no bytes to upload
    # A later frame reuses the binding and still draws the colour.
    assert renderer.render(FLAT, [actor], 32, 32).image[16, 16].tolist() == PLAIN_COLOR


def test_cli_renders_a_scene_whose_shader_has_no_properties(tmp_path: Path) -> None:
    (tmp_path / "plain.shlb").write_text(PLAIN)
    scene = tmp_path / "scene.toml"
    scene.write_text(
        'size = [24, 24]\nshaders = ["plain.shlb"]\nbackground = [0.0, 0.0, 0.0, 1.0]\n\n'
        '[camera]\nprojection = "parallel"\nheight = 2.0\nposition = [0.0, 0.0, 5.0]\n\n'
        '[materials.plain]\nshader = "Plain"\n\n'
        '[[actors]]\nmesh = "box"\nmaterial = "plain"\nscale = [0.5, 0.5, 0.5]\n')
    npy = tmp_path / "out.npy"
    result = subprocess.run(
        [sys.executable, "-m", "wgshlb.cli", "render", str(scene), "-o", str(tmp_path / "o.png"),
         "--float", str(npy)],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
        env={**os.environ, "WGSHLB_CACHE_DIR": "off"})
    assert result.returncode == 0, result.stderr
    assert "internal error" not in result.stderr
    values = np.load(npy)
    assert values.shape == (24, 24, 4)
    assert values[12, 12].tolist() == PLAIN_COLOR
    assert values[0, 0].tolist() == [0.0, 0.0, 0.0, 1.0]


# --- 2. normal matrices: the cofactor matrix ---


def random_rotations(rng: np.random.Generator, count: int) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(count, 3, 3)))
    q = q * np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
    q[np.linalg.det(q) < 0, :, 0] *= -1  # proper rotations
    return q


def test_normal_matrices_equal_the_inverse_transpose_where_invertible() -> None:
    rng = np.random.default_rng(7)
    general = rng.normal(size=(500, 3, 3))
    # Rotations with scales from 1e-4 to 1e4, some mirrored: what scenes produce.
    scales = rng.choice([-1.0, 1.0], size=(500, 3)) * 10.0 ** rng.uniform(-4, 4, (500, 3))
    scaled = random_rotations(rng, 500) * scales[:, None, :]
    for matrices in (general, scaled):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            normals = normal_matrices(matrices)
        expected = np.linalg.inv(matrices).transpose(0, 2, 1)
        tolerance = 1e-10 * np.abs(expected).max(axis=(1, 2))[:, None, None]
        assert (np.abs(normals - expected) <= tolerance).all()


def test_normal_matrices_of_singular_matrices_are_finite_and_keep_a_planes_normal() -> None:
    rng = np.random.default_rng(11)
    rotations = random_rotations(rng, 200)
    lengths = rng.uniform(0.1, 10.0, size=(200, 2)) * rng.choice([-1.0, 1.0], size=(200, 2))
    # A plane with normal +Y scaled to zero along Y: it stays a plane.
    flattened = rotations * np.stack(
        [lengths[:, 0], np.zeros(200), lengths[:, 1]], axis=1)[:, None, :]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        normals = normal_matrices(flattened)
    assert np.isfinite(normals).all()
    mapped = normals @ np.array([0.0, 1.0, 0.0])
    # The surface's true normal: the cross product of its two mapped tangents.
    surface = np.cross(flattened[:, :, 0], flattened[:, :, 2])
    cosine = np.einsum("ni,ni->n", mapped, surface) / (
        np.linalg.norm(mapped, axis=1) * np.linalg.norm(surface, axis=1))
    assert (np.abs(np.abs(cosine) - 1.0) < 1e-12).all()
    assert np.allclose(np.abs(normals).max(axis=(1, 2)), 1.0)  # unit largest component
    # Two zero scales, the zero matrix and tiny or huge ones: finite, no warnings.
    degenerate = np.array([np.diag([2.0, 0.0, 0.0]), np.zeros((3, 3)), np.diag([1e-30] * 3),
                           np.diag([1e200, 1e200, 1e-200]), np.diag([1e300, 1.0, 1e-300])])
    with warnings.catch_warnings(), np.errstate(all="raise"):
        warnings.simplefilter("error")
        normals = normal_matrices(degenerate)
    assert np.isfinite(normals).all()
    assert np.abs(normals).max() <= 1.0
    assert normals[3].tolist() == np.diag([0.0, 0.0, 1.0]).tolist()  # the flat Z axis
    float32 = np.abs(normals.astype(np.float32))
    assert np.isfinite(float32).all()


def test_actor_records_of_a_zero_scale_keep_the_planes_normal() -> None:
    view = look_at(np.array([0.0, 3.0, 3.0]), np.zeros(3), np.array([0.0, 1.0, 0.0]))
    models = model_matrices(np.zeros((2, 3)), np.array([[20.0, 30.0, 10.0]] * 2),
                            np.array([[2.0, 0.0, 2.0], [2.0, 1.0, 2.0]]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        records = actor_records(view, models)
    normal = records["normalMatrix"].transpose(0, 2, 1)[:, :3, :3].astype(np.float64)
    flat, unit = normal @ np.array([0.0, 1.0, 0.0])
    assert np.isfinite(flat).all() and np.linalg.norm(flat) > 0.5
    assert np.allclose(flat / np.linalg.norm(flat), unit / np.linalg.norm(unit), atol=1e-6)


@pytest.mark.parametrize("rotation", [(0.0, 0.0, 0.0), (20.0, 30.0, 10.0)])
def test_a_plane_scaled_to_zero_height_shades_as_at_scale_one(
    renderer: Renderer, library: Library, rotation: tuple[float, float, float]
) -> None:
    """Scale 0 along the plane's normal (Y) leaves the same plane: the same pixels."""
    assert builtin_mesh("plane").normals.tolist() == [[0.0, 1.0, 0.0]] * 4
    scene = Scene(
        camera=Camera(position=(0.0, 3.0, 3.5), fov=40.0),
        lights=[Light(type="point", position=(1.0, 2.0, 1.5), color=(0.5, 0.5, 0.4, 1.0)),
                Light(type="directional", direction=(-0.3, -1.0, -0.2),
                      color=(0.3, 0.3, 0.4, 1.0))],
        ambient=(0.1, 0.1, 0.1, 1.0), background=(0.0, 0.0, 0.0, 0.0))
    material = Material(library.shaders["Phong"])
    images = []
    for scale in ((2.0, 1.0, 2.0), (2.0, 0.0, 2.0)):
        actor = RenderActor("plane", builtin_mesh("plane"), "plane:None", material,
                            rotation=rotation, scale=scale)
        images.append(renderer.render(scene, [actor], 96, 96).image.astype(np.float64))
    unit, flat = images
    covered = unit[..., 3] > 0
    assert covered.mean() > 0.2  # the plane covers much of the view
    lit = unit[covered][:, :3].max(axis=1)
    assert lit.max() - lit.min() > 0.1  # and its shading varies: the normal matters
    error = np.abs(flat - unit).max()
    print(f"\nplane {rotation}: max difference {error:.2e} over {covered.sum()} pixels")
    assert error <= ONE_STEP


# --- 4. long loops ---

LOOPS = """Shader Loops {
    Property { int N {100000} int M {0} }
    Method {
        color MainShader() {
            float first = 0.0;
            float second = 0.0;
            for (int i = 0; i < material.N; i++)
                first += 1.0;
            for (int j = 0; j < material.M; j++)
                second += 1.0;
            return vec4(first / 1e6, second / 1e6, 0.0, 1.0);
        }
    }
}
"""
# lavapipe's (llvmpipe's) loop limiter: one budget of 65,535 loop iterations a shader
# invocation (a SIMD group of fragments), across all its loops. Every pass through a loop's
# end takes one, the pass that exits included; at 0 the loop running is left as by
# `break`, and each loop after it runs its body once. Nothing reports it.
LLVMPIPE_BUDGET = 65535


def loop_counts(renderer: Renderer, n: int, m: int) -> tuple[int, int]:
    material = Material(shader_of(LOOPS))
    material["N"], material["M"] = n, m
    actor = RenderActor("box", builtin_mesh("box"), "box:None", material)
    pixel = renderer.render(FLAT, [actor], 8, 8).image[4, 4]
    counts = np.round(pixel[:2].astype(np.float64) * 1e6)
    assert np.allclose(counts, pixel[:2].astype(np.float64) * 1e6, atol=1e-3)  # exact
    return int(counts[0]), int(counts[1])


def is_llvmpipe(renderer: Renderer) -> bool:
    info = renderer.device.adapter.info
    return "llvmpipe" in f"{info.get('device', '')} {info.get('description', '')}".lower()


@pytest.mark.parametrize(("n", "m"), [(1000, 0), (65535, 0), (100000, 0), (40000, 40000),
                                      (10, 70000), (70000, 70000)])
def test_loop_iterations_match_the_adapter(renderer: Renderer, n: int, m: int) -> None:
    counts = loop_counts(renderer, n, m)
    if is_llvmpipe(renderer):
        first = min(n, LLVMPIPE_BUDGET)
        left = LLVMPIPE_BUDGET - (n + 1)  # the pass that ends the first loop counts too
        second = min(m, left) if left > 0 else min(m, 1)
        expected = (first, second)
    else:
        expected = (n, m)
    print(f"\n{renderer.device.adapter.info.get('device')}: loops of {n} and {m} "
          f"ran {counts[0]} and {counts[1]} times")
    assert counts == expected
