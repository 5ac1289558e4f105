#!/usr/bin/env python3
"""Measure the level-of-detail curve the renderer reads (wgshlb/render/lod_curve.json):
for each built-in mesh that takes a tessellation, and each projected size, the cheapest
level whose picture stays within one 8-bit step of the finest level's.

Each shipped lit shader (Phong, OrenNayar, Toon, at their defaults) draws the mesh under
tests/sphere_scene.py's three lights, through a parallel camera that makes the mesh's
bounding radius exactly R pixels (what the renderer computes for an actor at run time);
the error is the largest difference over the pixels both pictures cover, one pixel in
from either silhouette and away from jumps (a toon band, a spot cone's edge, an inner
contour). The outline and contours themselves must lie within half a pixel of the
smooth surface's (`deviation`). Sizes between two measured ones take the larger one's
level; beyond the largest, the reference level.

Run: `.venv/bin/python scripts/lod_curve.py` (a few minutes on lavapipe); it prints the
table and writes the file.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from wgshlb.language.library import load_library
from wgshlb.material import Material
from wgshlb.render.lod import CURVE_FILE, LOD_MESHES, REFERENCE
from wgshlb.render.renderer import Renderer
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import TORUS_MAJOR_RADIUS, TORUS_MINOR_RADIUS, builtin_mesh
from wgshlb.scene.model import Camera, Scene

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "scripts"))
from bench_language import cpu_name  # noqa: E402
from sphere_scene import AMBIENT, LIGHTS, fair  # noqa: E402

SHADERS = ("Phong", "OrenNayar", "Toon")
RADII = (4, 8, 16, 32, 64, 128, 256, 512)  # projected bounding radius, pixels
THRESHOLD = 1.0  # 8-bit steps
MARGIN = 1.1  # the view is 2 * MARGIN bounding radii high
ROTATION = (25.0, 35.0, 0.0)  # sides and caps both in view


def picture(renderer: Renderer, material: Material, kind: str, level: int,
            radius: int) -> np.ndarray:
    """The mesh at `level` with its bounding radius exactly `radius` pixels."""
    mesh = builtin_mesh(kind, level)
    size = int(2 * MARGIN * radius)
    scene = Scene(camera=Camera(projection="parallel", height=2 * MARGIN * mesh.radius,
                                position=(0.0, 0.0, 6.0)),
                  lights=LIGHTS, ambient=AMBIENT, background=(0.0, 0.0, 0.0, 0.0))
    actor = RenderActor("m", mesh, f"{kind}:{level}", material, rotation=ROTATION)
    return renderer.render(scene, [actor], size, size).image


def error_steps(image: np.ndarray, reference: np.ndarray) -> float:
    """The largest difference, in 8-bit steps, over the pixels fairly compared."""
    mask = fair(reference, image)  # contours excluded: deviation() bounds those
    return float(np.abs(image - reference)[mask][:, :3].max() * 255) if mask.any() else 0.0


def measure(renderer: Renderer, materials: list[Material], kind: str,
            levels: tuple[int, ...]) -> dict[int, dict[int, float]]:
    """The largest error over the shaders, per radius and level."""
    table: dict[int, dict[int, float]] = {radius: dict.fromkeys(levels, 0.0) for radius in RADII}
    for radius in RADII:
        for material in materials:
            reference = picture(renderer, material, kind, REFERENCE[kind], radius)
            for level in levels:
                error = error_steps(picture(renderer, material, kind, level, radius), reference)
                table[radius][level] = max(table[radius][level], error)
    return table


def deviation(kind: str, level: int) -> float:
    """How far the mesh's surface lies inside the smooth one, in bounding radii: the
    outline and inner contours move by this much (the shading error above excludes them)."""
    mesh = builtin_mesh(kind, level)
    if kind == "sphere":  # the faces' planes are the nearest to the center
        corners = mesh.positions.astype(np.float64)[mesh.indices.reshape(-1, 3)]
        normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        chord = 1.0 - np.abs(np.einsum("ij,ij->i", normals, corners[:, 0])).min()
    else:  # a ring of `level` segments around (and the torus's tube of at least 8)
        chord = 1.0 - math.cos(math.pi / level)
        if kind == "torus":
            chord = TORUS_MAJOR_RADIUS * chord + TORUS_MINOR_RADIUS * (
                1.0 - math.cos(math.pi / max(8, level // 2)))
    return chord / mesh.radius


def choose(table: dict[int, dict[int, float]], kind: str, levels: tuple[int, ...]) -> list[int]:
    """Per radius, the cheapest level within THRESHOLD whose contours lie within half a
    pixel of the smooth surface's, never coarser than a smaller radius's (the error
    grows with the size)."""
    chosen: list[int] = []
    for radius in RADII:
        fits = [level for level in levels if table[radius][level] <= THRESHOLD
                and deviation(kind, level) * radius <= 0.5]
        level = min(fits) if fits else levels[-1]
        chosen.append(max([level, *chosen[-1:]]))
    return chosen


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--output", type=Path, default=CURVE_FILE)
    args = parser.parse_args()
    library = load_library([ROOT / "assets/shaders"])
    materials = [Material(library.shaders[name]) for name in SHADERS]
    curve: dict[str, object] = {
        "about": "projected bounding radius (px) -> the cheapest tessellation within one "
                 "8-bit step of the reference's picture; written by scripts/lod_curve.py",
        "machine": f"{cpu_name()}, {os.cpu_count()} cores",
        "radii": list(RADII),
    }
    with Renderer(isolate=False) as renderer:
        curve["adapter"] = renderer.device.adapter.info["device"]
        for kind, levels in LOD_MESHES.items():
            table = measure(renderer, materials, kind, levels)
            chosen = choose(table, kind, levels)
            curve[kind] = {"reference": REFERENCE[kind], "levels": chosen}
            print(f"\n{kind} (reference {REFERENCE[kind]}): largest error in 8-bit steps")
            print(f"{'radius px':>10} " + " ".join(f"{level:>6}" for level in levels)
                  + "  chosen")
            for radius, level in zip(RADII, chosen, strict=True):
                cells = " ".join(f"{table[radius][lv]:>6.2f}" for lv in levels)
                print(f"{radius:>10} {cells}  {level}", flush=True)
    args.output.write_text(json.dumps(curve, indent=2) + "\n")
    print(f"\nwrote {args.output}")


if __name__ == "__main__":
    main()
