"""An independent texture sampler in numpy, for tests: the texel filtering of the Vulkan
specification (chapter "Image Operations": "Wrapping Operation", "Texel Filtering",
"Level-of-Detail Operation", "Image Level(s) Selection"), on float texels. It shares no
code with wgshlb.texture, so a test can hold the renderer's output against it.

Texel arrays are in texture space: row j holds texture coordinate v in [j/H, (j+1)/H),
texel centers are at (i + 0.5) / size. The renderer uploads a picture bottom row first,
so a test passes `picture[::-1]`.
"""

from __future__ import annotations

import numpy as np

WRAP_MODES = ("repeat", "clamp", "mirror")


def wrap(i: np.ndarray, size: int, mode: str) -> np.ndarray:
    """Integer texel coordinates `i` wrapped into 0..size-1 as the spec's wrapping
    operation does: REPEAT, CLAMP_TO_EDGE or MIRRORED_REPEAT."""
    i = np.asarray(i, dtype=np.int64)
    if mode == "repeat":
        return np.mod(i, size)  # the spec's "i mod size", toward -infinity
    if mode == "clamp":
        return np.clip(i, 0, size - 1)
    if mode == "mirror":
        # (size - 1) - mirror((i mod (2 * size)) - size), mirror(n) = n >= 0 ? n : -(1 + n)
        n = np.mod(i, 2 * size) - size
        return (size - 1) - np.where(n >= 0, n, -(1 + n))
    raise ValueError(f"unknown wrap mode {mode!r} (known: {', '.join(WRAP_MODES)})")


def sample_level(texels: np.ndarray, uv: np.ndarray, filter: str, wrap_mode: str,
                 ) -> np.ndarray:
    """One mip level (H, W, 4) sampled at normalized coordinates uv (..., 2): (..., 4)."""
    texels = np.asarray(texels, dtype=np.float64)
    uv = np.asarray(uv, dtype=np.float64)
    height, width = texels.shape[:2]
    u = uv[..., 0] * width  # unnormalized texel coordinates
    v = uv[..., 1] * height
    if filter == "nearest":
        i = wrap(np.floor(u).astype(np.int64), width, wrap_mode)
        j = wrap(np.floor(v).astype(np.int64), height, wrap_mode)
        return texels[j, i]
    if filter != "linear":
        raise ValueError(f"unknown filter {filter!r} (known: nearest, linear)")
    # i0 = floor(u - 0.5), alpha = frac(u - 0.5): the four texels around the sample point.
    u0 = np.floor(u - 0.5)
    v0 = np.floor(v - 0.5)
    alpha = (u - 0.5 - u0)[..., None]
    beta = (v - 0.5 - v0)[..., None]
    i0 = wrap(u0.astype(np.int64), width, wrap_mode)
    i1 = wrap(u0.astype(np.int64) + 1, width, wrap_mode)
    j0 = wrap(v0.astype(np.int64), height, wrap_mode)
    j1 = wrap(v0.astype(np.int64) + 1, height, wrap_mode)
    return ((1 - alpha) * (1 - beta) * texels[j0, i0] + alpha * (1 - beta) * texels[j0, i1]
            + (1 - alpha) * beta * texels[j1, i0] + alpha * beta * texels[j1, i1])


def sample(levels: list[np.ndarray], uv: np.ndarray, lod: np.ndarray | float, filter: str,
           mipmap_filter: str, wrap_mode: str) -> np.ndarray:
    """A mip chain (level 0 first) sampled at uv (..., 2) with level of detail `lod` (a
    number or an array broadcast against uv's points): (..., 4)."""
    uv = np.asarray(uv, dtype=np.float64)
    top = len(levels) - 1
    d = np.clip(np.broadcast_to(np.asarray(lod, dtype=np.float64), uv.shape[:-1]), 0, top)
    per_level = np.stack([sample_level(level, uv, filter, wrap_mode) for level in levels])

    def at(level: np.ndarray) -> np.ndarray:
        index = level.astype(np.int64)[None, ..., None]
        return np.take_along_axis(per_level, index, axis=0)[0]

    if mipmap_filter == "nearest":
        # The spec's nearest level: ceil(d + 0.5) - 1, so a lod of exactly n + 0.5 picks n.
        return at(np.clip(np.ceil(d + 0.5) - 1, 0, top))
    if mipmap_filter != "linear":
        raise ValueError(f"unknown mipmap filter {mipmap_filter!r} (known: nearest, linear)")
    low = np.floor(d)
    delta = (d - low)[..., None]
    return (1 - delta) * at(low) + delta * at(np.minimum(low + 1, top))


def lod(dudx: np.ndarray, dvdx: np.ndarray, dudy: np.ndarray, dvdy: np.ndarray, width: int,
        height: int) -> np.ndarray:
    """The unbiased level of detail log2(rho_max) from the derivatives of the normalized
    coordinates: rho_x = |(width * du/dx, height * dv/dx)|, rho_y alike, rho_max the
    larger (the spec's preferred, non-approximated form)."""
    rho_x = np.hypot(width * np.asarray(dudx, np.float64), height * np.asarray(dvdx, np.float64))
    rho_y = np.hypot(width * np.asarray(dudy, np.float64), height * np.asarray(dvdy, np.float64))
    with np.errstate(divide="ignore"):  # no change of coordinates: -infinity, clamped later
        return np.log2(np.maximum(rho_x, rho_y))


def srgb_decode(codes: np.ndarray) -> np.ndarray:
    """8-bit sRGB codes to linear values: the exact EOTF of IEC 61966-2-1 on c / 255."""
    c = np.asarray(codes, dtype=np.float64) / 255
    low = c / 12.92
    high = ((c + 0.055) / 1.055) ** 2.4
    return np.where(c <= 0.04045, low, high)
