#!/usr/bin/env python3
"""Library load time, cold and from the parse cache, for the shipped shaders and for 200
generated ones; and first-frame latency of the demo scene with Mesa's shader cache off
and on (lavapipe JIT-compiles each pipeline at its first draw)."""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from wgshlb.language.cache import ParseCache
from wgshlb.language.library import load_library

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
from bench_language import cpu_name  # noqa: E402
from bench_pygfx import pygfx_python  # noqa: E402

GENERATED_SHADER = """Shader Generated{index}
{{
    Property
    {{
        color tint {{rgb(0.{index:03d}, 0.5, 0.25)}}
        float roughness {{0.5}} (0, 1)
        float weights[4] {{1, 2, 3, 4}}
        vec3 offset {{vec(1, 2, 3) * 0.5}}
        mat3 basis
        bool enabled {{true}}
        int steps {{4}} (1, 16)
        float partial {{0.3}} (0, 1)
        float full {{0.8}} (partial, 1)
    }}
    Method
    {{
        float shade(vec3 N, vec3 L) {{ return max(dot(N, L), 0.0) * material.roughness; }}
    }}
    Method
    {{
        color MainShader()
        {{
            vec3 V = viewVector(gPosition);
            vec3 N = shadingNormal(V);
            float sum = 0.0;
            for (int i = 0; i < material.steps; i++) {{ sum += material.weights[i % 4]; }}
            return material.tint * shade(N, -V) * sum;
        }}
    }}
}}
"""

FIRST_FRAME = """
import json, time
start = time.perf_counter()
from wgshlb.render.renderer import FrameStats, Renderer
from wgshlb.scene.build import build_scene
from wgshlb.scene.scene_file import load_scene
imported = time.perf_counter()
built = build_scene(load_scene(__import__("pathlib").Path("assets/scenes/demo.toml")))
renderer = Renderer(isolate=False)
ready = time.perf_counter()
plan = renderer.prepare(built.file.scene, built.actors, 480, 200)
target = renderer.offscreen_target(480, 200)
renderer.draw_commands(plan, target, FrameStats())  # creates the pipelines
prepared = time.perf_counter()
renderer.execute(plan, target)
renderer.read_back(target)
first = time.perf_counter()
renderer.render(built.file.scene, built.actors, 480, 200)
second = time.perf_counter()
print(json.dumps({"import": imported - start, "device+scene": ready - imported,
                  "pipelines": prepared - ready, "first draw": first - prepared,
                  "second frame": second - first}))
"""


def median_ms(times: list[float]) -> float:
    return statistics.median(times) * 1000


def library_load(paths: list[Path], repeats: int) -> tuple[float, float, float]:
    """(no cache, cold cache, warm cache) median milliseconds."""
    plain, cold, warm = [], [], []
    for _ in range(repeats):
        start = time.perf_counter()
        load_library(paths)
        plain.append(time.perf_counter() - start)
        with tempfile.TemporaryDirectory() as folder:
            cache = ParseCache(Path(folder))
            start = time.perf_counter()
            load_library(paths, cache)
            cold.append(time.perf_counter() - start)
            cache = ParseCache(Path(folder))
            start = time.perf_counter()
            load_library(paths, cache)
            warm.append(time.perf_counter() - start)
            assert cache.misses == 0
    return median_ms(plain), median_ms(cold), median_ms(warm)


def first_frame(environment: dict[str, str]) -> dict[str, float]:
    result = subprocess.run([sys.executable, "-c", FIRST_FRAME], cwd=ROOT, env=environment,
                            capture_output=True, text=True, check=True, timeout=300)
    return json.loads(result.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--generated", type=int, default=200)
    args = parser.parse_args()
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores; median of {args.repeats} runs")

    with tempfile.TemporaryDirectory() as folder:
        generated = Path(folder)
        for index in range(args.generated):
            (generated / f"g{index:03d}.shlb").write_text(GENERATED_SHADER.format(index=index))
        print(f"\n{'library':<28} {'no cache ms':>12} {'cold cache ms':>14} {'cached ms':>10}")
        for name, paths in (("shipped (3 files)", [ROOT / "assets/shaders"]),
                            (f"generated ({args.generated} files)", [generated])):
            plain, cold, warm = library_load(paths, args.repeats)
            print(f"{name:<28} {plain:>12.1f} {cold:>14.1f} {warm:>10.1f}")

    print("\nfirst frame of assets/scenes/demo.toml (480x200, 3 shaders), in a new process, "
          "seconds:")
    base = {k: v for k, v in os.environ.items() if not k.startswith("MESA_SHADER_CACHE")}
    with tempfile.TemporaryDirectory() as mesa_cache:
        runs = {
            "Mesa shader cache off": {**base, "MESA_SHADER_CACHE_DISABLE": "true"},
            "Mesa shader cache on (warm)": {**base, "MESA_SHADER_CACHE_DIR": mesa_cache},
        }
        first_frame(runs["Mesa shader cache on (warm)"])  # fills the cache
        columns = ("import", "device+scene", "pipelines", "first draw", "second frame")
        print(f"{'':<30}" + "".join(f"{c:>14}" for c in columns))
        for name, environment in runs.items():
            samples = [first_frame(environment) for _ in range(max(args.repeats // 2, 1))]
            medians = [statistics.median(s[c] for s in samples) for c in columns]
            print(f"{name:<30}" + "".join(f"{m:>14.3f}" for m in medians))
    cold_start(args.repeats)


def process_seconds(command: list[str], environment: dict[str, str]) -> float:
    """One whole process, in seconds."""
    start = time.perf_counter()
    subprocess.run(command, cwd=ROOT, env=environment, capture_output=True, check=True,
                   timeout=300)
    return time.perf_counter() - start


def cold_start(repeats: int) -> None:
    """The whole command, first run (empty parse cache, proven-shader store and Mesa
    shader cache) and run again (all three warm); pygfx drawing a like scene (three
    spheres, two lights, 960x400) once, first with an empty Mesa cache and again."""
    print(f"\nthe first picture, end to end (960x400), seconds, median of {repeats}:")
    base = {k: v for k, v in os.environ.items()  # PYTHONPATH: keep the venvs apart
            if not k.startswith("MESA_SHADER_CACHE") and k not in ("WGSHLB_CACHE_DIR",
                                                                    "PYTHONPATH")}
    python = pygfx_python()
    commands = {"wgshlb render demo.toml": lambda folder: [
        sys.executable, "-m", "wgshlb", "render", "assets/scenes/demo.toml", "-o",
        f"{folder}/demo.png"]}
    if isinstance(python, Path):
        commands["pygfx, 3 spheres"] = lambda folder: [
            str(python), "scripts/bench_pygfx.py", "--worker", "--picture", f"{folder}/p.npy"]
    print(f"{'':<26}{'first run':>10}{'run again':>10}")
    for name, command in commands.items():
        first, again = [], []
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as folder:
                environment = {**base, "WGSHLB_CACHE_DIR": f"{folder}/wgshlb",
                               "MESA_SHADER_CACHE_DIR": f"{folder}/mesa"}
                first.append(process_seconds(command(folder), environment))
                again.append(process_seconds(command(folder), environment))
        print(f"{name:<26}{statistics.median(first):>10.2f}{statistics.median(again):>10.2f}",
              flush=True)
    if isinstance(python, str):
        print(f"pygfx: {python}")


if __name__ == "__main__":
    main()
