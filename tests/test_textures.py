"""Texture properties drawn: a plane seen head-on against its image (nearest exactly,
bilinear and every wrap mode against tests/texture_reference.py's sampler), mip levels
(explicit ones against the numpy chain, automatic selection on a receding plane against
the reference's LOD), sRGB decoding, sharing, and a textured material's life on the GPU."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import texture_reference as ref
from PIL import Image as PilImage

from wgshlb.diagnostics import SourceFile
from wgshlb.language.library import parse_source
from wgshlb.language.model import Shader
from wgshlb.material import Material
from wgshlb.render.renderer import Renderer
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import builtin_mesh
from wgshlb.scene.model import Camera, Scene
from wgshlb.texture.images import mip_chain, srgb_to_linear
from wgshlb.texture.texture import Sampling, Texture

SIZE = 64  # the frame, square
# The plane seen from above, filling the frame: pixel (x, y) reads texture coordinate
# ((x + 0.5) / SIZE, 1 - (y + 0.5) / SIZE), the image upright (tests/test_meshes.py).
HEAD_ON = Scene(camera=Camera(projection="parallel", height=2.0, position=(0.0, 5.0, 0.0),
                              up=(0.0, 0.0, -1.0)), background=(0.0, 0.0, 0.0, 0.0))
SAMPLE = "color MainShader() {{ return {expression}; }}"


def textured(expression: str = "texture(material.map, gTexCoord)",
             properties: str = "sampler2D map", name: str = "Textured",
             folder: Path | None = None) -> Shader:
    text = f"Shader {name} {{ Property {{ {properties} }} Method {{ " \
           f"{SAMPLE.format(expression=expression)} }} }}"
    path = f"{name}.shlb" if folder is None else str(folder / f"{name}.shlb")
    shaders, diagnostics = parse_source(SourceFile(path, text))
    assert not diagnostics, [d.format() for d in diagnostics]
    return shaders[0]


def plane(material: Material, scale: tuple[float, float, float] = (1.0, 1.0, 1.0),
          ) -> RenderActor:
    return RenderActor("plane", builtin_mesh("plane"), "plane:None", material, scale=scale)


def draw(renderer: Renderer, material: Material, scene: Scene = HEAD_ON,
         scale: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> np.ndarray:
    return renderer.render(scene, [plane(material, scale)], SIZE, SIZE).image


def pixel_uv() -> np.ndarray:
    """The texture coordinate each pixel center of HEAD_ON reads, (SIZE, SIZE, 2)."""
    centers = (np.arange(SIZE) + 0.5) / SIZE
    u, v = np.meshgrid(centers, 1.0 - centers)
    return np.stack([u, v], axis=-1)


def random_image(height: int, width: int, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (height, width, 4), dtype=np.uint8)


def with_texture(shader: Shader, pixels: np.ndarray, sampling: Sampling,
                 srgb: bool = False) -> Material:
    material = Material(shader)
    material["map"] = pixels
    current = material["map"]
    material["map"] = Texture(current.image, srgb, sampling)
    return material


def test_nearest_reproduces_the_checker_cells_exactly(renderer: Renderer) -> None:
    picture = random_image(8, 8)
    material = with_texture(textured(), picture, Sampling("nearest", "repeat", False))
    image = draw(renderer, material)
    cells = np.repeat(np.repeat(picture, SIZE // 8, axis=0), SIZE // 8, axis=1)
    assert np.array_equal(np.round(image * 255).astype(np.uint8), cells)
    # Exactly the unorm value, not just the nearest 8-bit step.
    assert np.abs(image - cells / 255.0).max() < 1e-6


# (filter, image side, offset, tolerance): coordinates from -offset to 3 - offset, three
# images across, so every wrap mode's rule is at work. Bilinear within one 8-bit step
# (lavapipe's weights have 8 fractional bits); nearest exact, with the offset keeping every
# pixel center off the texel edges.
FILTERING = [("linear", 8, 1.0, 1 / 255), ("nearest", 4, 1.03, 1e-6)]


@pytest.mark.parametrize("wrap", ["repeat", "clamp", "mirror"])
@pytest.mark.parametrize(("filtering", "side", "offset", "tolerance"), FILTERING)
def test_filtering_and_wrapping_match_the_reference(renderer: Renderer, wrap: str,
                                                    filtering: str, side: int, offset: float,
                                                    tolerance: float) -> None:
    picture = random_image(side, side, seed=side)
    shader = textured(f"texture(material.map, gTexCoord * 3.0 - {offset})")
    material = with_texture(shader, picture, Sampling(filtering, wrap, False))
    image = draw(renderer, material)
    expected = ref.sample_level(picture[::-1] / 255.0, pixel_uv() * 3.0 - offset, filtering,
                                wrap)
    assert np.abs(image - expected).max() <= tolerance


def test_srgb_texels_are_decoded_and_linear_ones_are_not(renderer: Renderer) -> None:
    ramp = np.zeros((1, 64, 4), np.uint8)
    ramp[0, :, :3] = (np.arange(64) * 4 + 1)[:, None]
    ramp[0, :, 3] = 255
    shader = textured()
    decoded = draw(renderer, with_texture(shader, ramp, Sampling("nearest"), srgb=True))
    stored = draw(renderer, with_texture(shader, ramp, Sampling("nearest"), srgb=False))
    levels = ramp[0, :, 0] / 255.0
    # lavapipe decodes with an approximation (measured: at most 1.2e-3 off the exact
    # curve, a third of an 8-bit step); undecoded, the error would be up to 0.21.
    assert np.abs(decoded[:, :, 0] - srgb_to_linear(levels)[None, :]).max() < 0.5 / 255
    assert np.abs(stored[:, :, 0] - levels[None, :]).max() < 1e-6
    assert np.abs(decoded[:, :, 3] - 1.0).max() < 1e-6  # alpha is never decoded


@pytest.mark.parametrize("srgb", [False, True])
def test_texture_lod_reads_each_level_of_the_numpy_chain(renderer: Renderer, srgb: bool) -> None:
    picture = random_image(16, 16, seed=4)
    chain = mip_chain(picture, srgb)
    for level, pixels in enumerate(chain):
        shader = textured(f"textureLod(material.map, gTexCoord, {float(level)})")
        image = draw(renderer, with_texture(shader, picture, Sampling("nearest"), srgb))
        side = pixels.shape[0]
        cells = np.repeat(np.repeat(pixels, SIZE // side, axis=0), SIZE // side, axis=1)
        expected = cells / 255.0
        if srgb:  # decoded by lavapipe's approximation (see the test above)
            expected[..., :3] = srgb_to_linear(expected[..., :3])
        assert np.abs(image - expected).max() < (0.5 if srgb else 0.001) / 255, f"level {level}"


def test_texture_size_reports_the_image_size(renderer: Renderer) -> None:
    shader = textured("vec4(vec2(textureSize(material.map, 0)) / 256.0, "
                      "vec2(textureSize(material.map, 2)) / 256.0)")
    image = draw(renderer, with_texture(shader, random_image(32, 128), Sampling()))
    assert np.allclose(image[SIZE // 2, SIZE // 2], [128 / 256, 32 / 256, 32 / 256, 8 / 256])


def test_receding_plane_selects_mip_levels_as_the_reference(renderer: Renderer) -> None:
    """Level 0 a one-texel checker, every coarser level its mean gray: nearest mip
    filtering shows which level each pixel read. The reference LOD comes from the
    texture coordinates the GPU interpolated (a first pass draws them), differenced
    over each 2x2 quad as the fragment stage does."""
    side = 64
    checker = np.zeros((side, side, 4), np.uint8)
    checker[..., 3] = 255
    checker[((np.indices((side, side)).sum(axis=0)) % 2) == 1, :3] = 255
    receding = Scene(camera=Camera(fov=60.0, position=(0.0, 0.4, 1.2), target=(0.0, 0.0, -1.0)),
                     background=(0.0, 0.0, 0.0, 0.0))
    scale = (1.0, 1.0, 3.0)
    uv_image = draw(renderer, Material(textured("vec4(gTexCoord, 0.0, 1.0)")), receding, scale)
    material = with_texture(textured(), checker, Sampling("nearest", "repeat", True))
    image = draw(renderer, material, receding, scale)

    # Coarse derivatives, one pair a 2x2 quad: [quad y, row in quad, quad x, column, uv].
    quads = uv_image[..., :2].astype(np.float64).reshape(SIZE // 2, 2, SIZE // 2, 2, 2)
    ddx = quads[:, 0, :, 1] - quads[:, 0, :, 0]
    ddy = quads[:, 1, :, 0] - quads[:, 0, :, 0]
    quad_lod = ref.lod(ddx[..., 0], ddx[..., 1], ddy[..., 0], ddy[..., 1], side, side)
    covered = (uv_image[..., 3] > 0.5).reshape(SIZE // 2, 2, SIZE // 2, 2).all(axis=(1, 3))
    lod = np.repeat(np.repeat(quad_lod, 2, axis=0), 2, axis=1)
    whole = np.repeat(np.repeat(covered, 2, axis=0), 2, axis=1)  # quads the plane covers
    gray = np.abs(image[..., 0] - 128 / 255) < 0.01
    level0 = (image[..., 0] < 0.01) | (image[..., 0] > 0.99)
    assert (gray | level0)[whole].all()
    clear = whole & (np.abs(lod - 0.5) > 0.3)  # away from the level 0 / level 1 boundary
    assert gray[clear & (lod > 0.5)].all() and level0[clear & (lod < 0.5)].all()
    assert (clear & (lod > 0.5)).sum() > 100 and (clear & (lod < 0.5)).sum() > 100


def test_materials_naming_one_image_share_one_gpu_texture(tmp_path: Path) -> None:
    path = tmp_path / "shared.png"
    PilImage.fromarray(random_image(8, 8)).save(path)
    shader = textured(properties='sampler2D map {"shared.png"}', folder=tmp_path)
    first, second = Material(shader), Material(shader)
    assert first["map"].image is second["map"].image
    with Renderer(isolate=False) as own:
        frame = own.render(HEAD_ON, [plane(first), plane(second)], SIZE, SIZE)
        assert frame.stats.textures_uploaded == 1
        assert own.gpu_object_counts()["textures"] == 1
        second["map"] = {"srgb": False}  # another color space: its own GPU texture
        frame = own.render(HEAD_ON, [plane(first), plane(second)], SIZE, SIZE)
        assert frame.stats.textures_uploaded == 1
        assert own.gpu_object_counts()["textures"] == 2
        again = own.render(HEAD_ON, [plane(first), plane(second)], SIZE, SIZE)
        assert (again.stats.textures_uploaded, again.stats.texture_bytes) == (0, 0)


def test_a_texture_change_reaches_the_gpu_and_a_switch_keeps_it(renderer: Renderer) -> None:
    red = np.array([[[255, 0, 0, 255]]], np.uint8)
    blue = np.array([[[0, 0, 255, 255]]], np.uint8)
    material = Material(textured())
    assert np.allclose(draw(renderer, material)[0, 0], 1.0)  # omitted default: white
    material["map"] = red
    assert np.allclose(draw(renderer, material)[0, 0], [1, 0, 0, 1])
    material["map"] = blue
    assert np.allclose(draw(renderer, material)[0, 0], [0, 0, 1, 1])
    # Another shader with the same texture property: the texture stays.
    other = textured("texture(material.map, gTexCoord) * material.gain",
                     "float gain {0.5} sampler2D map", name="Other")
    switch = material.switch_shader(other)
    assert "map" in switch.kept
    assert np.allclose(draw(renderer, material)[0, 0], [0, 0, 0.5, 0.5])
