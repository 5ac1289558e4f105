"""Checks of the float64 reference sphere renderer against closed forms, independent of its
implementation: what a given pixel must be, what must stay dark, and the silhouette's area."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from reference import DEFAULTS, look_at, reference_sphere

from wgshlb.diagnostics import SourceFile
from wgshlb.language.library import parse_source

ROOT = Path(__file__).resolve().parents[1]
SIZE = 101  # odd: the center pixel's ray is the view axis
MID = SIZE // 2
AMBIENT = np.array([0.1, 0.2, 0.3, 0.5])
BACKGROUND = np.array([0.25, 0.5, 0.75, 1.0])
EYE = (0.0, 0.0, 5.0)  # camera on +Z looking at the unit sphere at the origin: center at 4


def perspective(**overrides: Any) -> dict[str, Any]:
    camera: dict[str, Any] = {"projection": "perspective", "fov": 40.0, "position": EYE,
                              "target": (0.0, 0.0, 0.0), "up": (0.0, 1.0, 0.0),
                              "near": 0.1, "far": 100.0}
    camera.update(overrides)
    return camera


def parallel(**overrides: Any) -> dict[str, Any]:
    return perspective(**{"projection": "parallel", "height": 2.5, **overrides})


def directional(direction: tuple[float, float, float] = (0.0, 0.0, -1.0),
                color: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)) -> dict[str, Any]:
    return {"type": "directional", "direction": direction, "color": color}


def point(position: tuple[float, float, float] = EYE, **extra: Any) -> dict[str, Any]:
    return {"type": "point", "position": position, "color": (1.0, 1.0, 1.0, 1.0), **extra}


def render(lights: list[dict[str, Any]], shader: str = "Phong",
           values: dict[str, Any] | None = None, camera: dict[str, Any] | None = None,
           size: int = SIZE, center: tuple[float, float, float] = (0.0, 0.0, 0.0),
           radius: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return reference_sphere(size, size, camera or perspective(), center, radius, lights,
                            AMBIENT, shader, values or {}, BACKGROUND)


def parallel_nz(size: int = SIZE, height: float = 2.5, radius: float = 1.0
                ) -> tuple[np.ndarray, np.ndarray]:
    """For parallel(), a unit sphere at the origin: the pixels that must be hit and the view
    space z of their unit normal, sqrt(1 - rho^2), from the pixel grid alone."""
    coords = ((np.arange(size) + 0.5) / size * 2.0 - 1.0) * height / 2.0
    x, y = np.meshgrid(coords, -coords)
    rho2 = (x * x + y * y) / (radius * radius)
    inside = rho2 <= 1.0
    return inside, np.sqrt(np.where(inside, 1.0 - rho2, 0.0))


PHONG = {"Ambient": (0.5, 0.4, 0.3, 1.0), "Diffuse": (0.3, 0.4, 0.5, 0.25),
         "Spot": (0.0, 0.0, 0.0, 0.0), "Shine": 20.0}


def phong_ambient() -> np.ndarray:
    return np.minimum(AMBIENT * np.array(PHONG["Ambient"]), 1.0)


# --- The view matrix ---------------------------------------------------------------------


def test_look_at_is_a_right_handed_rigid_map_onto_minus_z() -> None:
    eye, target, up = np.array([3.0, -2.0, 7.0]), np.array([-1.0, 4.0, 0.5]), (0.3, 1.0, 0.2)
    view = look_at(eye, target, up)
    rotation = view[:3, :3]
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    np.testing.assert_allclose(view @ np.append(eye, 1.0), [0, 0, 0, 1], atol=1e-12)
    mapped = (view @ np.append(target, 1.0))[:3]
    np.testing.assert_allclose(mapped, [0, 0, -np.linalg.norm(target - eye)], atol=1e-12)
    up_view = rotation @ np.array(up)
    assert up_view[0] == pytest.approx(0.0, abs=1e-12) and up_view[1] > 0
    np.testing.assert_array_equal(view[3], [0, 0, 0, 1])


def test_defaults_match_the_shipped_shlb_files() -> None:
    for name, file in (("Phong", "phong"), ("OrenNayar", "orennayar"), ("Toon", "toon")):
        path = ROOT / "assets" / "shaders" / f"{file}.shlb"
        shaders, diagnostics = parse_source(SourceFile(str(path), path.read_text()))
        assert not diagnostics
        (shader,) = [s for s in shaders if s.name == name]
        parsed = {p.name: tuple(p.default) for p in shader.properties}
        assert set(parsed) == set(DEFAULTS[name]), name
        for key, default in DEFAULTS[name].items():
            assert parsed[key] == pytest.approx(default), (name, key)


# --- Phong ---------------------------------------------------------------------------------


@pytest.mark.parametrize("make_camera", [perspective, parallel])
def test_phong_center_pixel_under_a_head_on_directional_light(make_camera: Any) -> None:
    color = np.array([0.9, 0.8, 0.7, 1.0])
    image, hit, _ = render([directional(color=tuple(color))], values=PHONG,
                           camera=make_camera())
    expected = np.minimum(AMBIENT * PHONG["Ambient"] + np.array(PHONG["Diffuse"]) * color, 1.0)
    assert hit[MID, MID]
    np.testing.assert_allclose(image[MID, MID], expected, rtol=1e-12)
    # With a highlight: at the center R = L, so the specular term is Spot * color.
    spot = np.array([0.2, 0.1, 0.05, 0.1])
    image, _, _ = render([directional(color=tuple(color))], values={**PHONG, "Spot": spot},
                         camera=make_camera())
    np.testing.assert_allclose(image[MID, MID], np.minimum(expected + spot * color, 1.0),
                               rtol=1e-12)


def test_saturation_clamps_each_channel_to_one() -> None:
    image, hit, _ = render([directional(color=(4.0, 4.0, 4.0, 4.0))])
    assert image[hit].max() == 1.0
    assert image[MID, MID].tolist() == [1.0, 1.0, 1.0, 1.0]


def test_misses_are_background() -> None:
    image, hit, _ = render([directional()])
    assert not hit[0, 0] and hit[MID, MID]
    np.testing.assert_array_equal(image[~hit], np.broadcast_to(BACKGROUND, image[~hit].shape))


def test_a_point_light_behind_the_sphere_leaves_only_ambient() -> None:
    behind = [point((0.0, 0.0, -5.0))]
    image, hit, interior = render(behind, values=PHONG)
    assert interior.sum() > 1000
    # N.(light - P) = -5 Nz - 1 < 0 wherever the eye at distance 5 sees (Nz > 1/5).
    np.testing.assert_allclose(image[hit], np.broadcast_to(phong_ambient(), (hit.sum(), 4)),
                               rtol=1e-12)
    # Ds's Phong does not gate the highlight by N.L: near the silhouette R ~ V points towards
    # a light behind the sphere, so a rim highlight shows there, but not at the center.
    image, hit, interior = render(behind, values={**PHONG, "Spot": (1,) * 4})
    np.testing.assert_allclose(image[MID, MID], phong_ambient(), rtol=1e-12)
    rim = np.any(image != phong_ambient(), axis=-1) & hit
    assert rim.any() and not rim[MID - 10:MID + 11, MID - 10:MID + 11].any()


def test_a_spot_aimed_away_lights_nothing() -> None:
    spot = point(type="spot", direction=(0.0, 0.0, 1.0), angle=10.0)
    image, hit, _ = render([spot], values={**PHONG, "Spot": (1,) * 4})
    np.testing.assert_allclose(image[hit], np.broadcast_to(phong_ambient(), (hit.sum(), 4)),
                               rtol=1e-12)


def ray_angles(size: int, fov: float) -> np.ndarray:
    """The angle of each pixel's perspective ray to the view axis (square image)."""
    coords = ((np.arange(size) + 0.5) / size * 2.0 - 1.0) * math.tan(math.radians(fov) / 2)
    x, y = np.meshgrid(coords, coords)
    return np.arctan(np.hypot(x, y))


@pytest.mark.parametrize(("angle", "half"), [(20.0, 10.0), (0.0, 0.5), (300.0, 89.5)])
def test_a_spot_at_the_eye_lights_its_cone_of_half_the_aperture(angle: float,
                                                                half: float) -> None:
    spot = point(type="spot", direction=(0.0, 0.0, -1.0), angle=angle)
    image, hit, _ = render([spot], values=PHONG)
    lit = np.any(np.abs(image - phong_ambient()) > 1e-9, axis=-1) & hit
    assert lit[MID, MID]
    angles = ray_angles(SIZE, 40.0)
    margin = math.radians(1e-6)
    np.testing.assert_array_equal(lit[angles < math.radians(half) - margin],
                                  hit[angles < math.radians(half) - margin])
    assert not lit[angles > math.radians(half) + margin].any()


def center_pixel(light: dict[str, Any]) -> np.ndarray:
    image, _, _ = render([light], values=PHONG)
    return image[MID, MID]


def test_range_cuts_off_a_point_light() -> None:
    # The center pixel is 4 from the eye, where the light sits.
    np.testing.assert_allclose(center_pixel(point(range=3.9)), phong_ambient(), rtol=1e-12)
    lit = phong_ambient() + np.array(PHONG["Diffuse"])
    np.testing.assert_allclose(center_pixel(point(range=4.1)), np.minimum(lit, 1), rtol=1e-12)
    np.testing.assert_allclose(center_pixel(point(range=0.0)), np.minimum(lit, 1), rtol=1e-12)
    image, hit, _ = render([point(range=3.9)], values=PHONG)
    np.testing.assert_allclose(image[hit], np.broadcast_to(phong_ambient(), (hit.sum(), 4)))


@pytest.mark.parametrize(("falloff", "light_range", "factor"), [
    ("constant", 0.0, 1.0), ("linear", 0.0, 1 / 4), ("quadratic", 0.0, 1 / 16),
    ("linear", 8.0, 0.5), ("quadratic", 8.0, 0.25), ("constant", 8.0, 1.0)])
def test_falloff_at_the_center_pixel(falloff: str, light_range: float, factor: float) -> None:
    expected = phong_ambient() + np.array(PHONG["Diffuse"]) * factor
    np.testing.assert_allclose(center_pixel(point(falloff=falloff, range=light_range)),
                               np.minimum(expected, 1.0), rtol=1e-12)


def test_lights_add_up() -> None:
    a = directional((0.0, 0.0, -1.0), (0.3, 0.2, 0.1, 0.1))
    b = point((2.0, 3.0, 4.0), color=(0.2, 0.1, 0.3, 0.1), falloff="linear")
    image_a, hit, _ = render([a], values=PHONG)
    image_b, _, _ = render([b], values=PHONG)
    image_ab, _, _ = render([a, b], values=PHONG)
    np.testing.assert_allclose(image_ab[hit], image_a[hit] + image_b[hit] - phong_ambient(),
                               atol=1e-12)
    image_off, _, _ = render([a, {**b, "on": False}], values=PHONG)
    np.testing.assert_array_equal(image_off, image_a)


def test_parallel_view_vector_is_minus_z() -> None:
    """Phong under a head-on directional light: with V = (0, 0, -1) everywhere,
    R.L = 2 Nz^2 - 1 and N.L = Nz, from the pixel grid alone."""
    shine = 7.0
    values = {"Ambient": (0, 0, 0, 0), "Diffuse": (0.5, 0, 0, 0), "Spot": (0, 0.5, 0, 0),
              "Shine": shine}
    image, hit, _ = render([directional()], values=values, camera=parallel())
    inside, nz = parallel_nz()
    np.testing.assert_array_equal(hit, inside)
    np.testing.assert_allclose(image[hit][:, 0], 0.5 * nz[hit], atol=1e-12)
    rdotl = 2 * nz[hit] ** 2 - 1
    np.testing.assert_allclose(image[hit][:, 1], 0.5 * np.where(rdotl > 0, rdotl, 0) ** shine,
                               atol=1e-12)
    # A perspective camera sees the highlight off the view axis differently.
    perspective_image, _, _ = render([directional()], values=values)
    assert not np.allclose(perspective_image[hit][:, 1], image[hit][:, 1])


def test_the_image_is_invariant_under_a_rigid_motion_of_the_whole_scene() -> None:
    angle = 0.7
    c, s = math.cos(angle), math.sin(angle)
    rotation = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ np.array(
        [[1, 0, 0], [0, c, -s], [0, s, c]])
    shift = np.array([3.0, -1.0, 2.0])

    def move(p: Any) -> tuple[float, ...]:
        return tuple(rotation @ np.asarray(p, dtype=float) + shift)

    def turn(v: Any) -> tuple[float, ...]:
        return tuple(rotation @ np.asarray(v, dtype=float))

    lights = [point((1.0, 2.0, 3.0), falloff="quadratic", range=9.0),
              {"type": "spot", "position": (0.5, -0.5, 4.0), "direction": (0.0, 0.1, -1.0),
               "angle": 25.0, "color": (0.5, 0.5, 0.2, 1.0)},
              directional((1.0, -1.0, -1.0), (0.2, 0.3, 0.4, 1.0))]
    moved = [{**light, "position": move(light.get("position", (0, 0, 0))),
              "direction": turn(light.get("direction", (0, 0, -1)))} for light in lights]
    for shader in ("Phong", "OrenNayar", "Toon"):
        for make_camera in (perspective, parallel):
            image, hit, interior = render(lights, shader, camera=make_camera(),
                                          center=(0.2, 0.1, 0.0))
            camera = make_camera(position=move(EYE), target=move((0, 0, 0)), up=turn((0, 1, 0)))
            image2, hit2, interior2 = render(moved, shader, camera=camera,
                                             center=move((0.2, 0.1, 0.0)))
            np.testing.assert_array_equal(hit, hit2)
            np.testing.assert_array_equal(interior, interior2)
            np.testing.assert_allclose(image, image2, atol=1e-9)


# --- Oren-Nayar --------------------------------------------------------------------------


def test_oren_nayar_with_zero_roughness_is_lambert() -> None:
    albedo, color = 0.8, np.array([0.9, 0.7, 0.5, 1.0])
    image, hit, _ = render([directional(color=tuple(color))], "OrenNayar",
                           {"roughness": 0.0, "albedo": albedo}, camera=parallel())
    inside, nz = parallel_nz()
    np.testing.assert_array_equal(hit, inside)
    expected = AMBIENT[:3] * albedo + color[:3] * albedo * nz[hit][:, None] / math.pi
    np.testing.assert_allclose(image[hit][:, :3], np.minimum(expected, 1.0), rtol=1e-8)
    np.testing.assert_array_equal(image[hit][:, 3], 1.0)


def test_oren_nayar_center_pixel_with_roughness() -> None:
    """At the center under a head-on light L = E = N: s = 0, t = 1, brightness albedo A/pi."""
    roughness, albedo = 0.6, 0.7
    sigma2 = roughness**2
    a = 1 + sigma2 * (albedo / (sigma2 + 0.13) + 0.5 / (sigma2 + 0.33))
    image, _, _ = render([directional(color=(0.5, 0.5, 0.5, 1.0))], "OrenNayar",
                         {"roughness": roughness, "albedo": albedo})
    expected = AMBIENT[:3] * albedo + 0.5 * albedo * a / math.pi
    np.testing.assert_allclose(image[MID, MID, :3], expected, rtol=1e-8)


def test_oren_nayar_behind_the_light_is_ambient() -> None:
    image, hit, _ = render([directional((0.0, 0.0, 1.0))], "OrenNayar", {"albedo": 0.5})
    expected = np.append(AMBIENT[:3] * 0.5, 1.0)
    np.testing.assert_allclose(image[hit], np.broadcast_to(expected, (hit.sum(), 4)))


# --- Toon ------------------------------------------------------------------------------------


def test_toon_has_three_levels_at_its_thresholds() -> None:
    base = np.array([0.9, 0.45, 0.2, 0.6])
    image, hit, _ = render([directional()], "Toon", {"Base": base}, camera=parallel())
    inside, nz = parallel_nz()
    np.testing.assert_array_equal(hit, inside)
    intensity = np.where(nz > 0.8, 1.0, np.where(nz > 0.3, 0.5, 0.0))[hit]
    expected = np.minimum(AMBIENT[:3] * base[:3] + base[:3] * intensity[:, None], 1.0)
    np.testing.assert_allclose(image[hit][:, :3], expected, rtol=1e-12)
    np.testing.assert_array_equal(image[hit][:, 3], 0.6)
    levels = np.unique(np.round(image[hit][:, :3] - AMBIENT[:3] * base[:3], 12), axis=0)
    assert len(levels) == 3


# --- Robustness and geometry -------------------------------------------------------------


@pytest.mark.parametrize("shader", ["Phong", "OrenNayar", "Toon"])
@pytest.mark.parametrize("make_camera", [perspective, parallel])
def test_no_nan_for_degenerate_lights(shader: str, make_camera: Any) -> None:
    lights = [
        point((0.0, 0.0, 1.0), falloff="quadratic"),  # on the surface at the center pixel
        point((0.0, 0.0, 1.0), type="spot", direction=(0.0, 0.0, -1.0), falloff="linear"),
        point((0.0, 0.0, -5.0), falloff="linear", range=20.0),  # behind
        directional((1.0, 0.0, 0.0)),  # grazing: perpendicular to the view axis
        directional((0.0, 0.0, 1.0)),  # from behind
        point((0.0, 0.0, 0.0), falloff="quadratic"),  # at the center of the sphere
    ]
    values = {"Shine": 0.0} if shader == "Phong" else {}
    image, hit, _ = render(lights, shader, values, camera=make_camera())
    assert np.isfinite(image).all()
    assert hit[MID, MID]


def test_a_light_on_the_surface_skips_only_its_own_point() -> None:
    """The center pixel's point is (0, 0, 1) exactly (parallel camera): d = 0 there."""
    image, _, _ = render([point((0.0, 0.0, 1.0), falloff="quadratic")], values=PHONG,
                         camera=parallel())
    np.testing.assert_allclose(image[MID, MID], phong_ambient(), rtol=1e-12)


def test_silhouette_area_perspective() -> None:
    width, height, fov, distance, radius = 400, 300, 30.0, 6.0, 1.3
    camera = perspective(fov=fov, position=(0.0, 0.0, distance))
    _, hit, interior = reference_sphere(width, height, camera, (0, 0, 0), radius, [], AMBIENT,
                                        "Phong", {}, BACKGROUND)
    r_pixels = math.tan(math.asin(radius / distance)) * height / (2 * math.tan(math.radians(
        fov) / 2))
    assert hit.sum() == pytest.approx(math.pi * r_pixels**2, rel=0.02)
    assert interior.sum() > 0.8 * hit.sum() * 0.91 * 0.9


def test_silhouette_area_parallel_and_interior() -> None:
    width, height, view_height, radius = 400, 300, 3.0, 1.2
    camera = parallel(height=view_height)
    _, hit, interior = reference_sphere(width, height, camera, (0.3, -0.2, 0.0), radius, [],
                                        AMBIENT, "Toon", {}, BACKGROUND)
    r_pixels = radius * height / view_height
    assert hit.sum() == pytest.approx(math.pi * r_pixels**2, rel=0.02)
    # Interior: cos > 0.3 is rho < r sqrt(0.91) for a parallel camera, and the disk is convex
    # and far from the border, so the erosion takes nothing more off.
    assert interior.sum() == pytest.approx(math.pi * r_pixels**2 * 0.91, rel=0.02)
    assert not (interior & ~hit).any()
    padded = np.pad(hit, 1)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            assert padded[1 + dy:height + 1 + dy, 1 + dx:width + 1 + dx][interior].all()


def test_interior_erodes_at_the_image_border() -> None:
    """A sphere filling the whole view: every pixel is hit, but the border is not interior."""
    _, hit, interior = render([], camera=parallel(height=0.5))
    assert hit.all()
    assert not interior[0].any() and not interior[-1].any()
    assert not interior[:, 0].any() and not interior[:, -1].any()
    assert interior[1:-1, 1:-1].all()


def test_near_and_far_clip() -> None:
    _, hit, _ = render([], camera=perspective(far=3.9))
    assert not hit.any()
    # The near plane cuts the front cap off: the back of the sphere shows there, lit from
    # inside with a flipped normal, never interior.
    image, hit, interior = render([directional()], camera=perspective(near=4.5))
    assert hit[MID, MID] and not interior[MID, MID]
    assert np.isfinite(image).all()


def test_unknown_names_are_rejected() -> None:
    with pytest.raises(ValueError):
        render([], values={"Shininess": 3.0})
    with pytest.raises(ValueError):
        render([], shader="Lambert")
    with pytest.raises(ValueError):
        render([{"type": "area"}])
