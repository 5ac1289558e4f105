"""Child process that compiles shaders with wgpu: naga can abort the whole process on
some valid GLSL (gfx-rs/wgpu#4540), so user code is never compiled in the caller's.

Protocol: one JSON request a line on stdin, `{"fragment": GLSL}`; one JSON reply a line
on stdout, `{"ok": true}` or `{"stage": "module" | "pipeline", "error": TEXT}`.
"""

from __future__ import annotations

import signal

if __name__ == "__main__":
    # Ctrl-C reaches the whole process group; the parent handles it and closes our stdin,
    # at whose end we exit. Set before the slow imports, so none is interrupted with a
    # traceback (and only when run as the worker, never when merely imported).
    signal.signal(signal.SIGINT, signal.SIG_IGN)

import json  # noqa: E402
import sys  # noqa: E402

import wgpu  # noqa: E402

from wgshlb.glsl.pipeline_state import create_material_pipeline, vertex_module  # noqa: E402
from wgshlb.gpu.device import NoAdapterError, request_device  # noqa: E402


def _compile(device: wgpu.GPUDevice, vertex: wgpu.GPUShaderModule, glsl: str) -> dict:
    try:
        fragment = device.create_shader_module(code=glsl, label="material_frag")
    except wgpu.GPUValidationError as error:
        return {"stage": "module", "error": str(error)}
    try:
        create_material_pipeline(device, vertex, fragment, "rgba8unorm", 1)
    except wgpu.GPUValidationError as error:
        return {"stage": "pipeline", "error": str(error)}
    return {"ok": True}


def main() -> None:
    try:
        device = request_device()
    except NoAdapterError as error:
        print(json.dumps({"fatal": str(error)}), flush=True)
        return
    vertex = vertex_module(device)
    for line in sys.stdin:
        request = json.loads(line)
        print(json.dumps(_compile(device, vertex, request["fragment"])), flush=True)


if __name__ == "__main__":
    main()
