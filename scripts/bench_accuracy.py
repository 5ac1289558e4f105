#!/usr/bin/env python3
"""Accuracy against cost: one sphere per shipped shader (the scene of tests/test_render.py,
perspective camera) rendered at every sphere tessellation, MSAA and image size, each
setting's median frame time against its error to the float64 analytic reference of
tests/reference.py.

The interior error is over the pixels well inside the silhouette that have no jump (toon
band, spot cone edge) in their 3x3 neighbourhood of the reference, as tests/test_render.py
checks them; the whole-image error is over every pixel against a supersampled reference
(the mean of s x s sub-pixel rays), since MSAA resolves a coverage average at the
silhouette. Also printed: the float32-versus-float64 difference of the reference itself,
the floor a float32 GPU cannot go below. Writes out/bench_accuracy.png (needs matplotlib).

Run: `.venv/bin/python scripts/bench_accuracy.py [--quick]`."""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from wgshlb.language.library import load_library
from wgshlb.material import Material
from wgshlb.render.renderer import Renderer
from wgshlb.scene.build import RenderActor
from wgshlb.scene.meshes import MeshData, builtin_mesh
from wgshlb.scene.model import Scene

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from reference import reference_sphere  # noqa: E402
from sphere_scene import AMBIENT, BACKGROUND, CAMERAS, LIGHTS, continuous  # noqa: E402

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

ONE_STEP = 1 / 255  # one 8-bit step
MAX_FRAMES = 50
SHADERS = ("Phong", "OrenNayar", "Toon")
CAMERA = CAMERAS["perspective"]
SCENE = Scene(camera=CAMERA, lights=LIGHTS, ambient=AMBIENT, background=BACKGROUND)


@dataclass(frozen=True)
class Sweep:
    levels: tuple[int, ...]
    msaa: tuple[int, ...]
    sizes: tuple[int, ...]
    frames: int  # timed frames per setting at least, after one warm-up frame ...
    seconds: float  # ... and more, up to MAX_FRAMES, until this much time is spent
    samples: int  # s: the whole-image reference averages s x s rays per pixel


FULL = Sweep(levels=tuple(range(8)), msaa=(1, 4), sizes=(128, 256, 512), frames=5, seconds=0.3,
              samples=8)
QUICK = Sweep(levels=(0, 2, 4, 6), msaa=(1, 4), sizes=(128, 256), frames=3, seconds=0.1,
               samples=4)


@dataclass
class Errors:
    max_abs: float
    rmse: float
    over_step: int  # pixels with a value off by more than one 8-bit step

    @property
    def psnr(self) -> float:  # dB, peak 1.0
        return math.inf if self.rmse == 0.0 else -20.0 * math.log10(self.rmse)


def errors(actual: npt.NDArray[Any], expected: FloatArray,
           mask: BoolArray | None = None) -> Errors:
    """Over the RGBA values of the pixels in `mask` (all pixels without one)."""
    difference = actual.astype(np.float64) - expected.astype(np.float64)
    if mask is not None:
        difference = difference[mask]
    worst = np.abs(difference).max(axis=-1)  # per pixel
    return Errors(float(worst.max()), float(np.sqrt(np.mean(difference ** 2))),
                  int((worst > ONE_STEP).sum()))


@dataclass
class Row:
    shader: str
    level: int
    triangles: int
    msaa: int
    size: int
    ms: float
    frames: int
    interior: Errors
    whole: Errors
    front_interior: bool = False  # on the Pareto front of time vs interior max error
    front_whole: bool = False  # ... of time vs whole-image RMSE


def reference(size: int, shader: str, values: dict[str, Any], samples: int = 1,
              dtype: npt.DTypeLike = np.float64) -> tuple[FloatArray, BoolArray, BoolArray]:
    return reference_sphere(size, size, asdict(CAMERA), (0.0, 0.0, 0.0), 1.0,
                            [asdict(light) for light in LIGHTS], SCENE.ambient, shader, values,
                            SCENE.background, samples=samples, dtype=dtype)


def pareto(points: Sequence[tuple[float, float]]) -> list[bool]:
    """Which (cost, error) points no other point beats in one and matches in the other."""
    return [not any(c <= cost and e <= error and (c < cost or e < error) for c, e in points)
            for cost, error in points]


def cpu_name() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.machine()


def usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def measure(renderer: Renderer, actor: RenderActor, size: int, msaa: int,
            sweep: Sweep) -> tuple[float, int, npt.NDArray[np.float32]]:
    """(median seconds of renderer.render after one warm-up frame, frames timed, the last
    image)."""
    image = renderer.render(SCENE, [actor], size, size, msaa).image
    times: list[float] = []
    while len(times) < sweep.frames or (sum(times) < sweep.seconds
                                        and len(times) < MAX_FRAMES):
        start = time.perf_counter()
        image = renderer.render(SCENE, [actor], size, size, msaa).image
        times.append(time.perf_counter() - start)
    return statistics.median(times), len(times), image


def noise_floor(shader: str, values: dict[str, Any], size: int) -> str:
    """The float32 reference against the float64 one, same analytic geometry: the floor of
    a float32 GPU; and the float64 reference rounded to float16: the floor of the MSAA
    path, whose multisampled target is rgba16float."""
    expected, hit, interior = reference(size, shader, values)
    compared = interior & continuous(expected)
    single, single_hit, _ = reference(size, shader, values, dtype=np.float32)
    inner, whole = errors(single, expected, compared), errors(single, expected)
    half = errors(expected.astype(np.float16), expected, compared)
    flips = int((single_hit != hit).sum())
    return (f"  {size:>4}: float32 interior max {inner.max_abs:.2e} RMSE {inner.rmse:.2e}, "
            f"whole max {whole.max_abs:.2e} RMSE {whole.rmse:.2e} ({flips} hit flips); "
            f"rounded once to float16 (the MSAA targets' rgba16float): interior max "
            f"{half.max_abs:.2e} RMSE {half.rmse:.2e}")


def sweep_shader(renderer: Renderer, material: Material, meshes: dict[int, MeshData],
                 sweep: Sweep) -> list[Row]:
    shader = material.shader.name
    values = {p.name: material[p.name] for p in material.shader.properties}
    rows: list[Row] = []
    for size in sweep.sizes:
        expected, _, interior = reference(size, shader, values)
        compared = interior & continuous(expected)
        supersampled, _, _ = reference(size, shader, values, samples=sweep.samples)
        group: list[Row] = []
        for level in sweep.levels:
            mesh = meshes[level]
            actor = RenderActor("sphere", mesh, f"sphere:{level}", material)
            for msaa in sweep.msaa:
                seconds, frames, image = measure(renderer, actor, size, msaa, sweep)
                group.append(Row(shader, level, len(mesh.indices) // 3, msaa, size,
                                 seconds * 1000, frames, errors(image, expected, compared),
                                 errors(image, supersampled)))
        for row, mark in zip(group, pareto([(r.ms, r.interior.max_abs) for r in group]),
                             strict=True):
            row.front_interior = mark
        for row, mark in zip(group, pareto([(r.ms, r.whole.rmse) for r in group]), strict=True):
            row.front_whole = mark
        rows += group
    return rows


def print_table(shader: str, rows: list[Row], sweep: Sweep) -> None:
    header = (f"{'level':>5} {'triangles':>9} {'msaa':>4} {'size':>4} {'median ms':>9} "
              f"{'n':>3} | {'int max':>8} {'int RMSE':>8} {'int PSNR':>8} {'int>1/255':>9} | "
              f"{'all max':>8} {'all RMSE':>8} {'all PSNR':>8} | {'pareto':>6}")
    print(f"\n{shader}: n = frames timed; int = interior & continuous pixels vs the float64 "
          f"reference, int>1/255 = how many of them are off by more than 1/255; all = every "
          f"pixel vs the {sweep.samples}x{sweep.samples} supersampled reference; errors over "
          "RGBA, PSNR in dB for peak 1.0; pareto, per size: I = on the front of time vs "
          "interior max, W = of time vs whole-image RMSE")
    print(header)
    print("-" * len(header))
    for size in sweep.sizes:
        for r in (r for r in rows if r.size == size):
            marks = ("I" if r.front_interior else "-") + ("W" if r.front_whole else "-")
            print(f"{r.level:>5} {r.triangles:>9} {r.msaa:>4} {r.size:>4} {r.ms:>9.2f} "
                  f"{r.frames:>3} | {r.interior.max_abs:>8.2e} {r.interior.rmse:>8.2e} "
                  f"{r.interior.psnr:>8.2f} {r.interior.over_step:>9} | "
                  f"{r.whole.max_abs:>8.2e} {r.whole.rmse:>8.2e} "
                  f"{r.whole.psnr:>8.2f} | {marks:>6}")
    print(f"cheapest setting with interior max error within one 8-bit step (1/255 = "
          f"{ONE_STEP:.2e}):")
    for size in sweep.sizes:
        good = [r for r in rows if r.size == size and r.interior.max_abs <= ONE_STEP]
        if not good:
            print(f"  {size:>4}: none")
            continue
        best = min(good, key=lambda r: r.ms)
        print(f"  {size:>4}: level {best.level} ({best.triangles} triangles), msaa {best.msaa}: "
              f"{best.ms:.2f} ms, interior max {best.interior.max_abs / ONE_STEP:.2f} steps, "
              f"whole-image RMSE {best.whole.rmse:.2e}")


def plot(rows: list[Row], sweep: Sweep, path: Path) -> str:
    try:
        import matplotlib
    except ImportError:
        return "plot skipped: matplotlib is not installed (pip install matplotlib)"
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    metrics = (("interior max abs", lambda r: r.interior.max_abs, "front_interior"),
               ("whole-image RMSE", lambda r: r.whole.rmse, "front_whole"))
    shaders = [s for s in SHADERS if any(r.shader == s for r in rows)]
    colors = plt.get_cmap("viridis")(np.linspace(0.0, 0.9, len(sweep.levels)))
    color_of = dict(zip(sweep.levels, colors, strict=True))
    markers = dict(zip(sweep.msaa, "os^D", strict=False))
    figure, axes = plt.subplots(len(shaders) * len(metrics), len(sweep.sizes), squeeze=False,
                                figsize=(4.6 * len(sweep.sizes), 3.2 * len(shaders) * 2))
    for i, shader in enumerate(shaders):
        for j, (label, value, front) in enumerate(metrics):
            for k, size in enumerate(sweep.sizes):
                ax = axes[i * len(metrics) + j, k]
                group = [r for r in rows if r.shader == shader and r.size == size]
                for r in group:
                    ax.scatter(r.ms, max(value(r), 1e-9), color=color_of[r.level],
                               marker=markers[r.msaa], s=36, edgecolors="black",
                               linewidths=0.4, zorder=3)
                on_front = sorted((r for r in group if getattr(r, front)), key=lambda r: r.ms)
                ax.plot([r.ms for r in on_front], [max(value(r), 1e-9) for r in on_front],
                        color="crimson", linestyle="--", linewidth=1.0, drawstyle="steps-post",
                        zorder=2)
                ax.axhline(ONE_STEP, color="gray", linewidth=0.8, linestyle=":")
                ax.set_xscale("log")
                ax.set_yscale("log")
                ax.grid(True, which="both", linewidth=0.3, alpha=0.5)
                ax.set_title(f"{shader} {size}x{size}: {label}", fontsize=9)
                ax.set_xlabel("median frame ms", fontsize=8)
                ax.tick_params(labelsize=7)
    handles: list[Any] = [Line2D([], [], color=color_of[level], marker="o", linestyle="",
                                 label=f"level {level}") for level in sweep.levels]
    handles += [Line2D([], [], color="black", marker=markers[m], linestyle="",
                       markerfacecolor="white", label=f"MSAA {m}") for m in sweep.msaa]
    handles += [Line2D([], [], color="crimson", linestyle="--", label="Pareto front"),
                Line2D([], [], color="gray", linestyle=":", label="1/255")]
    figure.legend(handles=handles, loc="upper center", ncol=min(len(handles), 7), fontsize=8)
    figure.tight_layout(rect=(0.0, 0.0, 1.0, 0.97))
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return f"plot written to {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}"


def main(argv: Iterable[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true",
                        help="fewer levels, sizes and frames, a 4x4 supersampled reference")
    parser.add_argument("--plot", type=Path, default=ROOT / "out/bench_accuracy.png")
    args = parser.parse_args(None if argv is None else list(argv))
    sweep = QUICK if args.quick else FULL
    started = time.perf_counter()

    renderer = Renderer(isolate=False)
    info = renderer.device.adapter.info
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores ({usable_cores()} usable), "
          f"adapter: {info['device']} ({info.get('backend_type', '?')}); numpy "
          f"{np.__version__}")
    print(f"sweep: sphere levels {list(sweep.levels)}, MSAA {list(sweep.msaa)}, sizes "
          f"{list(sweep.sizes)}; median frame time of renderer.render (with readback) over "
          f">= {sweep.frames} frames and >= {sweep.seconds} s (<= {MAX_FRAMES} frames) after "
          f"1 warm-up; whole-image reference {sweep.samples}x{sweep.samples} supersampled")
    library = load_library([ROOT / "assets/shaders"])
    meshes = {level: builtin_mesh("sphere", level) for level in sweep.levels}
    all_rows: list[Row] = []
    for shader in SHADERS:
        material = Material(library.shaders[shader])
        values = {p.name: material[p.name] for p in material.shader.properties}
        print(f"\n{shader} float noise floor: the reference itself computed in float32 vs "
              "float64 on the same exact sphere (interior & continuous pixels, and whole "
              "image; hit flips = pixels hit in one and not the other):")
        for size in sweep.sizes:
            print(noise_floor(shader, values, size), flush=True)
        rows = sweep_shader(renderer, material, meshes, sweep)
        print_table(shader, rows, sweep)
        all_rows += rows
    renderer.close()
    print()
    print(plot(all_rows, sweep, args.plot))
    print(f"total {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
