"""A numpy float64 reference renderer of one analytic sphere, to check the GPU renderer with.

It mirrors the GLSL the GPU runs, line by line: the Ds lighting helpers of
`wgshlb/shaders/lighting.glsl` (viewVector, shadingNormal, lightVector, lightColor, all in
view space) and the MainShader of `assets/shaders/{phong,orennayar,toon}.shlb`. Only the
geometry differs: the sphere is intersected analytically, where the GPU rasterizes the flat
triangles of an icosphere with interpolated normals; `interior` marks the pixels where both
agree closely.

Everything is vectorized over the hit pixels, as arrays of shape (n, 3) or (n, 4).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
ArrayLike = npt.ArrayLike

PROJECTIONS = ("perspective", "parallel")  # index = camera.projectionType
LIGHT_TYPES = ("directional", "point", "spot")  # index = Light.type
FALLOFFS = ("constant", "linear", "quadratic")  # index = Light.falloff
MAX_LIGHTS = 8  # Light props[8]
INTERIOR_COSINE = 0.3  # interior: cos(normal, direction to the eye) above this

# The Property defaults of the shipped shaders (`rgb(...)` has alpha 1), by shader name.
DEFAULTS: dict[str, dict[str, tuple[float, ...]]] = {
    "Phong": {
        "Ambient": (0.2, 0.2, 0.2, 1.0),
        "Diffuse": (0.8, 0.8, 0.8, 1.0),
        "Spot": (0.5, 0.5, 0.5, 1.0),
        "Shine": (20.0,),
    },
    "OrenNayar": {
        "roughness": (0.3,),
        "albedo": (0.9,),
    },
    "Toon": {
        "Base": (0.9, 0.45, 0.2, 1.0),
        "fullIntensity": (1.0,),
        "partialIntensity": (0.5,),
        "fullThreshold": (0.8,),
        "partialThreshold": (0.3,),
    },
}

# The defaults of wgshlb.scene.model.Camera / Light, for keys a dict leaves out.
CAMERA_DEFAULTS: dict[str, Any] = {
    "projection": "perspective",
    "fov": 45.0,
    "height": 2.0,
    "position": (0.0, 0.0, 5.0),
    "target": (0.0, 0.0, 0.0),
    "up": (0.0, 1.0, 0.0),
    "near": 0.1,
    "far": 100.0,
}
LIGHT_DEFAULTS: dict[str, Any] = {
    "type": "point",
    "color": (1.0, 1.0, 1.0, 1.0),
    "position": (0.0, 0.0, 0.0),
    "direction": (0.0, 0.0, -1.0),
    "falloff": "constant",
    "range": 0.0,
    "angle": 60.0,
    "on": True,
}


def _vec(value: ArrayLike, size: int) -> FloatArray:
    array = np.asarray(value, dtype=np.float64).reshape(-1)
    if array.shape != (size,):
        raise ValueError(f"expected {size} components, got {array.shape[0]}")
    return array


def _normalize(v: FloatArray) -> FloatArray:
    length = float(np.linalg.norm(v))
    if length == 0.0:
        raise ValueError("cannot normalize a zero vector")
    return v / length


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    """Row-wise dot product of (n, k) arrays (either may be a single (k,) vector)."""
    return np.sum(a * b, axis=-1)


def look_at(position: ArrayLike, target: ArrayLike, up: ArrayLike) -> FloatArray:
    """The 4x4 world -> view matrix of gluLookAt: right-handed, the eye at the origin
    looking down -Z, `up` projected to +Y."""
    eye = _vec(position, 3)
    f = _normalize(_vec(target, 3) - eye)
    s = _normalize(np.cross(f, _vec(up, 3)))
    u = np.cross(s, f)
    matrix = np.eye(4)
    matrix[0, :3] = s
    matrix[1, :3] = u
    matrix[2, :3] = -f
    matrix[:3, 3] = -matrix[:3, :3] @ eye
    return matrix


# --- The view-space light block, as the GPU receives it -----------------------------------


class _Light:
    """One entry of `lights.props`, in view space (the GLSL `Light` struct)."""

    def __init__(self, light: Mapping[str, Any], view: FloatArray,
                 dtype: npt.DTypeLike = np.float64) -> None:
        spec = {**LIGHT_DEFAULTS, **light}
        unknown = set(spec) - set(LIGHT_DEFAULTS)
        if unknown:
            raise ValueError(f"unknown light keys {sorted(unknown)}")
        self.type = LIGHT_TYPES.index(spec["type"])
        self.falloff = FALLOFFS.index(spec["falloff"])
        # Computed in float64, then rounded to `dtype`, as the renderer uploads them.
        self.color = _vec(spec["color"], 4).astype(dtype)
        self.position = (view @ np.append(_vec(spec["position"], 3), 1.0))[:3].astype(dtype)
        self.direction = (view[:3, :3] @ _normalize(_vec(spec["direction"], 3))).astype(dtype)
        self.range = float(spec["range"])
        self.angle = float(spec["angle"])


def _light_vector(light: _Light, P: FloatArray) -> tuple[BoolArray, FloatArray, FloatArray]:
    """lightVector(i, P, out L, out d), per row of P: (lit, L, d)."""
    n = P.shape[0]
    if light.type == 0:
        return np.ones(n, dtype=bool), np.broadcast_to(-light.direction, P.shape).copy(), \
            np.zeros(n, P.dtype)
    L = light.position - P
    d = np.linalg.norm(L, axis=-1)
    lit = ~((d == 0.0) | ((light.range > 0.0) & (d > light.range)))
    L = L / np.where(lit, d, 1.0)[:, None]  # rows not lit are never used
    if light.type == 2:
        half_angle = math.radians(min(max(light.angle, 1.0), 179.0)) * 0.5
        lit &= _dot(light.direction, -L) >= math.cos(half_angle)
    return lit, L, d


def _light_color(light: _Light, d: FloatArray, lit: BoolArray) -> FloatArray:
    """lightColor(i, d), per row: (n, 4); rows not lit are 0 (the GLSL `continue`)."""
    if light.type == 0 or light.falloff == 0:
        f = np.ones_like(d)
    elif light.range == 0.0:
        safe = np.where(lit, d, 1.0)
        f = 1.0 / safe if light.falloff == 1 else 1.0 / (safe * safe)
    else:
        f = 1.0 - d / light.range
        f = f if light.falloff == 1 else f * f
    return np.where(lit[:, None], light.color * f[:, None], 0.0)


def _view_vector(projection_type: int, P: FloatArray) -> FloatArray:
    """viewVector(P): normalize(P) for perspective, camera.viewDir = (0, 0, -1) for parallel."""
    if projection_type == 0:
        return P / np.linalg.norm(P, axis=-1, keepdims=True)
    return np.broadcast_to(np.array([0.0, 0.0, -1.0], P.dtype), P.shape).copy()


def _shading_normal(g_normal: FloatArray, V: FloatArray) -> FloatArray:
    """shadingNormal(V): the unit gNormal facing the viewer, -V for a zero normal."""
    length = np.linalg.norm(g_normal, axis=-1, keepdims=True)
    N = np.where(length > 0.0, g_normal / np.where(length > 0.0, length, 1.0), -V)
    return np.where((_dot(N, V) > 0.0)[:, None], -N, N)


def _reflect(incident: FloatArray, N: FloatArray) -> FloatArray:
    return incident - 2.0 * _dot(N, incident)[:, None] * N


# --- The MainShaders -----------------------------------------------------------------------


def _phong(m: dict[str, FloatArray], P: FloatArray, V: FloatArray, N: FloatArray,
           lights: list[_Light], ambient: FloatArray) -> FloatArray:
    R = _reflect(V, N)
    color = np.broadcast_to(ambient * m["Ambient"], (P.shape[0], 4)).copy()
    shine = float(m["Shine"][0])
    for light in lights:
        lit, L, d = _light_vector(light, P)
        I = _light_color(light, d, lit)  # noqa: E741 (the GLSL name)
        color += I * m["Diffuse"] * np.maximum(_dot(N, L), 0.0)[:, None]
        RdotL = _dot(R, L)
        positive = RdotL > 0.0
        specular = np.where(positive, np.power(np.where(positive, RdotL, 1.0), shine), 0.0)
        color += I * m["Spot"] * specular[:, None]
    return np.minimum(color, 1.0)


def _oren_nayar_brightness(L: FloatArray, E: FloatArray, N: FloatArray, roughness: float,
                           albedo: float) -> FloatArray:
    NdotL = _dot(N, L)
    front = NdotL > 0.0  # `if (NdotL <= 0.0) return 0.0;`
    NdotE = _dot(N, E)
    s = _dot(L, E) - NdotL * NdotE
    t = np.where(s >= 0.0, np.maximum(NdotL, NdotE), 1.0)  # mix(1, max(..), step(0, s))
    sigma2 = roughness * roughness
    A = 1.0 + sigma2 * (albedo / (sigma2 + 0.13) + 0.5 / (sigma2 + 0.33))
    B = 0.45 * sigma2 / (sigma2 + 0.09)
    value = albedo * NdotL * (A + B * s / np.where(front, t, 1.0)) / 3.14159265
    return np.where(front, value, 0.0)


def _orennayar(m: dict[str, FloatArray], P: FloatArray, V: FloatArray, N: FloatArray,
               lights: list[_Light], ambient: FloatArray) -> FloatArray:
    roughness = float(m["roughness"][0])
    albedo = float(m["albedo"][0])
    color = np.broadcast_to(ambient[:3] * albedo, (P.shape[0], 3)).copy()
    for light in lights:
        lit, L, d = _light_vector(light, P)
        brightness = _oren_nayar_brightness(L, -V, N, roughness, albedo)
        color += _light_color(light, d, lit)[:, :3] * brightness[:, None]
    return np.concatenate([np.minimum(color, 1.0), np.ones((P.shape[0], 1), P.dtype)], axis=1)


def _toon(m: dict[str, FloatArray], P: FloatArray, V: FloatArray, N: FloatArray,
          lights: list[_Light], ambient: FloatArray) -> FloatArray:
    base = m["Base"]
    full, partial = float(m["fullIntensity"][0]), float(m["partialIntensity"][0])
    full_threshold = float(m["fullThreshold"][0])
    partial_threshold = float(m["partialThreshold"][0])
    color = np.broadcast_to(ambient[:3] * base[:3], (P.shape[0], 3)).copy()
    for light in lights:
        lit, L, d = _light_vector(light, P)
        NdotL = _dot(N, L)
        intensity = np.where(NdotL > full_threshold, full,
                             np.where(NdotL > partial_threshold, partial, 0.0))
        color += _light_color(light, d, lit)[:, :3] * base[:3] * intensity[:, None]
    alpha = np.full((P.shape[0], 1), base[3], P.dtype)
    return np.concatenate([np.minimum(color, 1.0), alpha], axis=1)


SHADERS = {"Phong": _phong, "OrenNayar": _orennayar, "Toon": _toon}


def material_values(shader: str, values: Mapping[str, ArrayLike]) -> dict[str, FloatArray]:
    """The shader's property values: `values` over the .shlb defaults. A color may be given
    as RGB (alpha 1, like `rgb()`) or RGBA."""
    if shader not in DEFAULTS:
        raise ValueError(f"unknown shader {shader!r}; expected one of {sorted(DEFAULTS)}")
    defaults = DEFAULTS[shader]
    unknown = set(values) - set(defaults)
    if unknown:
        raise ValueError(f"{shader} has no properties {sorted(unknown)}")
    result: dict[str, FloatArray] = {}
    for name, default in defaults.items():
        value = np.asarray(values.get(name, default), dtype=np.float64).reshape(-1)
        if len(default) == 4 and value.shape == (3,):
            value = np.append(value, 1.0)
        result[name] = _vec(value, len(default))
    return result


# --- Geometry --------------------------------------------------------------------------------


def _rays(width: int, height: int, camera: Mapping[str, Any],
          offset: tuple[float, float] = (0.5, 0.5), dtype: npt.DTypeLike = np.float64
          ) -> tuple[int, FloatArray, FloatArray]:
    """(projectionType, origins, unit directions), view space, shape (H, W, 3): one ray per
    pixel through the point `offset` (right, down) from its top left corner, in pixels."""
    projection_type = PROJECTIONS.index(camera["projection"])
    aspect = width / height
    ndc_x = ((np.arange(width) + offset[0]) / width * 2.0 - 1.0).astype(dtype)
    ndc_y = (1.0 - (np.arange(height) + offset[1]) / height * 2.0).astype(dtype)
    x, y = np.meshgrid(ndc_x, ndc_y)  # (H, W), row 0 at the top
    origins = np.zeros((height, width, 3), dtype)
    directions = np.zeros((height, width, 3), dtype)
    if projection_type == 0:
        half = math.tan(math.radians(float(camera["fov"])) / 2.0)
        directions[..., 0] = x * half * aspect
        directions[..., 1] = y * half
        directions[..., 2] = -1.0
        directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
    else:
        view_height = float(camera["height"])
        origins[..., 0] = x * view_height * aspect / 2.0
        origins[..., 1] = y * view_height / 2.0
        directions[..., 2] = -1.0
    return projection_type, origins, directions


def _intersect(origins: FloatArray, directions: FloatArray, center: FloatArray, radius: float,
               near: float, far: float) -> tuple[BoolArray, FloatArray]:
    """The nearest ray/sphere intersection whose view depth -z lies in [near, far] (the
    GPU's clip volume): (hit, t). Where the near plane cuts off the front surface, the back
    surface is seen, as the rasterizer (both sides lit) would show it."""
    oc = center - origins
    b = _dot(directions, oc)
    c = _dot(oc, oc) - radius * radius
    disc = b * b - c
    root = np.sqrt(np.maximum(disc, 0.0))
    hit = np.zeros(b.shape, dtype=bool)
    t = np.zeros(b.shape, b.dtype)
    for candidate in (b - root, b + root):
        depth = -(origins[..., 2] + candidate * directions[..., 2])
        ok = ~hit & (disc >= 0.0) & (candidate > 0.0) & (depth >= near) & (depth <= far)
        t = np.where(ok, candidate, t)
        hit |= ok
    return hit, t


def _erode(mask: BoolArray) -> BoolArray:
    """Pixels of `mask` whose 8 neighbours are all in it (outside the image counts as not)."""
    padded = np.pad(mask, 1, constant_values=False)
    height, width = mask.shape
    result = mask.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            result &= padded[1 + dy:1 + dy + height, 1 + dx:1 + dx + width]
    return result


def _trace(width: int, height: int, camera: Mapping[str, Any], offset: tuple[float, float],
           center: FloatArray, radius: float, dtype: np.dtype[Any]
           ) -> tuple[int, BoolArray, FloatArray, FloatArray, FloatArray]:
    """One ray per pixel through `offset`: (projectionType, hit (H, W), gPosition and
    gNormal of the hit pixels (n, 3), facing (H, W): cos(normal, direction to the eye))."""
    projection_type, origins, directions = _rays(width, height, camera, offset, dtype)
    hit, t = _intersect(origins, directions, center, radius,
                        float(camera["near"]), float(camera["far"]))
    P = origins[hit] + t[hit][:, None] * directions[hit]  # gPosition
    g_normal = (P - center) / radius  # gNormal
    facing = np.zeros((height, width), dtype)
    facing[hit] = _dot(g_normal, -directions[hit])
    return projection_type, hit, P, g_normal, facing


def reference_sphere(width: int, height: int, camera: Mapping[str, Any], center: ArrayLike,
                     radius: float, lights: Sequence[Mapping[str, Any]], ambient: ArrayLike,
                     shader: str, values: Mapping[str, ArrayLike], background: ArrayLike,
                     samples: int = 1, dtype: npt.DTypeLike = np.float64
                     ) -> tuple[FloatArray, BoolArray, BoolArray]:
    """Render one sphere (world `center`, `radius`) as the GPU's MainShader would shade it.

    Returns (image (H, W, 4), hit (H, W), interior (H, W)): `hit` where a pixel's ray meets
    the sphere, `interior` the hit pixels well inside the silhouette (cos(normal, direction
    to the eye) > 0.3 and all 8 neighbours hit). Pixels that miss hold `background`.

    With `samples` s > 1, each pixel is the mean of an s x s grid of sub-pixel rays (a box
    filter: at the silhouette, the sphere's area coverage of the pixel blended with the
    background); `hit` and `interior` stay those of the pixel centers. `dtype` is the float
    type of the per-pixel arithmetic and of the image: the view matrix, light, material and
    camera values are computed in float64 and rounded to it, as the renderer uploads them.
    """
    if isinstance(samples, bool) or not isinstance(samples, int | np.integer) or samples < 1:
        raise ValueError(f"samples must be a positive integer, got {samples!r}")
    dt = np.dtype(dtype)
    if dt.kind != "f":
        raise ValueError(f"dtype must be a floating point type, got {dt}")
    camera = {**CAMERA_DEFAULTS, **camera}
    view = look_at(camera["position"], camera["target"], camera["up"])
    on = [light for light in lights if light.get("on", True)]  # only lights that are on
    if len(on) > MAX_LIGHTS:
        raise ValueError(f"at most {MAX_LIGHTS} lights are sent, got {len(on)}")
    view_lights = [_Light(light, view, dt) for light in on]
    material = {name: value.astype(dt)
                for name, value in material_values(shader, values).items()}
    ambient_color = _vec(ambient, 4).astype(dt)
    background_color = _vec(background, 4).astype(dt)
    view_center = (view @ np.append(_vec(center, 3), 1.0))[:3].astype(dt)

    image: FloatArray | None = None
    steps = [(i + 0.5) / samples for i in range(samples)]
    for offset in [(x, y) for y in steps for x in steps]:
        projection_type, hit, P, g_normal, facing = _trace(
            width, height, camera, offset, view_center, float(radius), dt)
        V = _view_vector(projection_type, P)
        N = _shading_normal(g_normal, V)
        colors = SHADERS[shader](material, P, V, N, view_lights, ambient_color)
        layer = np.empty((height, width, 4), dt)
        layer[...] = background_color
        layer[hit] = colors
        image = layer if image is None else image + layer
    assert image is not None
    if samples > 1:
        image /= samples * samples
        _, hit, _, _, facing = _trace(width, height, camera, (0.5, 0.5), view_center,
                                      float(radius), dt)
    interior = _erode(hit) & (facing > INTERIOR_COSINE)
    return image, hit, interior
