#!/usr/bin/env python3
"""Parse, assemble and compile times of the shipped shaders and of a generated file with
2,000 properties. Prints a table; run from the repository root (scripts/run.sh sets up)."""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import wgpu

from wgshlb.diagnostics import SourceFile
from wgshlb.glsl.assemble import assemble_fragment
from wgshlb.glsl.pipeline_state import create_material_pipeline, vertex_module
from wgshlb.gpu.device import choose_adapter
from wgshlb.language.library import parse_source

ROOT = Path(__file__).resolve().parent.parent
TYPES = ("float", "vec2", "vec3", "vec4", "color", "int", "uint", "bool", "mat3", "mat4",
         "mat2", "float[4]")


def generated_source(count: int) -> str:
    """A shader of `count` properties cycling through the types, with defaults and ranges."""
    lines = ["Shader Generated", "{", "    Property", "    {"]
    for i in range(count):
        kind = TYPES[i % len(TYPES)]
        base, _, array = kind.partition("[")
        name = f"p{i}" + (f"[{array}" if array else "")
        extra = " {0.5} (0, 1)" if kind == "float" else ""
        lines.append(f"        {base} {name}{extra}")
    lines += ["    }", "    Method", "    {", "        color MainShader()", "        {",
              "            return vec4(material.p0, material.p12, 0.0, 1.0);", "        }",
              "    }", "}"]
    return "\n".join(lines) + "\n"


def cpu_name() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.machine()


def median_ms(function: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--properties", type=int, default=2000)
    args = parser.parse_args()

    adapter = choose_adapter()
    device = adapter.request_device_sync()
    vertex = vertex_module(device)
    inputs = [(p.name, p.read_text()) for p in sorted((ROOT / "assets/shaders").glob("*.shlb"))]
    inputs.append((f"generated ({args.properties} properties)", generated_source(args.properties)))

    print(f"machine: {cpu_name()}, {os.cpu_count()} cores, "
          f"adapter: {adapter.info['device']}; median of {args.repeats} runs")
    header = f"{'file':<30} {'lines':>6} {'parse ms':>9} {'assemble ms':>12} "
    header += f"{'module ms':>10} {'pipeline ms':>12} {'GLSL bytes':>11}"
    print(header)
    print("-" * len(header))
    for name, text in inputs:
        print(measure(device, vertex, name, text, args.repeats))


def measure(device: wgpu.GPUDevice, vertex: wgpu.GPUShaderModule, name: str, text: str,
            repeats: int) -> str:
    """One table row: median parse, assemble, shader module and pipeline times."""
    source = SourceFile(name, text)
    shaders, diagnostics = parse_source(source)
    assert not diagnostics, [d.format() for d in diagnostics]
    glsl = [assemble_fragment(s).glsl for s in shaders]
    modules = [device.create_shader_module(code=g, label="bench_frag") for g in glsl]
    parse = median_ms(lambda: parse_source(source), repeats)
    assemble = median_ms(lambda: [assemble_fragment(s) for s in shaders], repeats)
    module = median_ms(
        lambda: [device.create_shader_module(code=g, label="bench_frag") for g in glsl], repeats)
    pipeline = median_ms(
        lambda: [create_material_pipeline(device, vertex, m, "rgba8unorm", 1) for m in modules],
        repeats)
    return (f"{name:<30} {text.count(chr(10)):>6} {parse:>9.2f} {assemble:>12.2f} "
            f"{module:>10.2f} {pipeline:>12.2f} {sum(len(g) for g in glsl):>11}")


if __name__ == "__main__":
    main()
