"""Child process that compiles shaders with wgpu: naga can abort the whole process on
some valid GLSL (gfx-rs/wgpu#4540), so user code is never compiled in the caller's.

Protocol, one JSON object a line. The worker first says `{"ready": true}` once its device
is up, or `{"fatal": TEXT}` (no adapter) and exits. Then for each request on stdin,
`{"id": N, "fragment": GLSL}` (with `"stage": "compute"`: a compute kernel, the trace
target's), it writes one reply on stdout carrying the same id:
`{"id": N, "ok": true}` or `{"id": N, "stage": "module" | "pipeline", "error": TEXT}`.
Requests are handled one at a time, in order; the worker exits at the end of stdin.
The parent (`wgshlb.glsl.compile.IsolatedCompiler`) enforces the timeouts: a worker
that hangs is killed, not asked to stop.
"""

from __future__ import annotations

import signal

if __name__ == "__main__":
    # The parent handles Ctrl-C and closes our stdin, at whose end we exit. It starts us in
    # a session of our own (so that a timeout kills our whole group), where a terminal's
    # Ctrl-C does not reach us; run any other way, we ignore it still. Set before the slow
    # imports, so none is interrupted with a traceback (and only when run as the worker,
    # never when merely imported).
    signal.signal(signal.SIGINT, signal.SIG_IGN)

import json  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402
from collections.abc import Callable  # noqa: E402
from typing import TextIO  # noqa: E402

import wgpu  # noqa: E402

from wgshlb.glsl.pipeline_state import create_material_pipeline, vertex_module  # noqa: E402
from wgshlb.gpu.device import NoAdapterError, request_device  # noqa: E402

# (device, vertex module, fragment GLSL) -> the reply without its id.
CompileFunction = Callable[[wgpu.GPUDevice, wgpu.GPUShaderModule, str], dict]


def compile_fragment(device: wgpu.GPUDevice, vertex: wgpu.GPUShaderModule, glsl: str) -> dict:
    try:
        fragment = device.create_shader_module(code=glsl, label="material_frag")
    except wgpu.GPUValidationError as error:
        return {"stage": "module", "error": str(error)}
    try:
        create_material_pipeline(device, vertex, fragment, "rgba8unorm", 1)
    except wgpu.GPUValidationError as error:
        return {"stage": "pipeline", "error": str(error)}
    return {"ok": True}


def compile_compute(device: wgpu.GPUDevice, glsl: str) -> dict:
    try:
        module = device.create_shader_module(code=glsl, label="material_comp")
    except wgpu.GPUValidationError as error:
        return {"stage": "module", "error": str(error)}
    try:
        device.create_compute_pipeline(layout="auto",
                                       compute={"module": module, "entry_point": "main"})
    except wgpu.GPUValidationError as error:
        return {"stage": "pipeline", "error": str(error)}
    return {"ok": True}


def _protocol_stream() -> TextIO:
    """The replies' own copy of stdout; fd 1 then points at stderr.

    Native code (the Vulkan driver, wgpu-native) may print to fd 1; such a line in the
    reply stream would be mistaken for a reply, so it is sent where diagnostics go.
    """
    stream = os.fdopen(os.dup(sys.stdout.fileno()), "w", encoding="utf-8")
    sys.stdout.flush()
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    return stream


def main(compile_one: CompileFunction = compile_fragment) -> None:
    """Serve requests until stdin ends; `compile_one` is replaceable so that tests can
    run a worker that hangs on purpose (tests/test_compile_worker.py)."""
    replies = _protocol_stream()

    def reply(message: dict) -> None:
        replies.write(json.dumps(message) + "\n")
        replies.flush()

    try:
        device = request_device()
    except NoAdapterError as error:
        reply({"fatal": str(error)})
        return
    vertex = vertex_module(device)
    reply({"ready": True})
    for line in sys.stdin:
        request = json.loads(line)
        answer = (compile_compute(device, request["fragment"])
                  if request.get("stage") == "compute"
                  else compile_one(device, vertex, request["fragment"]))
        reply({"id": request["id"], **answer})


if __name__ == "__main__":
    main()
