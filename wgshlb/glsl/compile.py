"""Compiling assembled shaders through wgpu/naga in an isolated child process."""

from __future__ import annotations

import json
import subprocess
import sys
from types import TracebackType

from wgshlb.diagnostics import Diagnostic, at
from wgshlb.glsl.assemble import AssembledShader
from wgshlb.glsl.naga_errors import out_argument_hazard, translate


class CompilerUnavailable(RuntimeError):
    """No GPU adapter for the compiler (the message says how to install one)."""


class IsolatedCompiler:
    """Compiles in a worker process, restarted after naga aborts one."""

    def __init__(self) -> None:
        self._process: subprocess.Popen[str] | None = None

    def __enter__(self) -> IsolatedCompiler:
        return self

    def __exit__(self, kind: type | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        if self._process is not None:
            self._process.stdin.close()
            self._process.wait(timeout=30)
            self._process = None

    def _worker(self) -> subprocess.Popen[str]:
        if self._process is None or self._process.poll() is not None:
            self._process = subprocess.Popen(
                [sys.executable, "-m", "wgshlb.glsl.compile_worker"],
                # naga's panic text goes to stderr; the user gets a located diagnostic instead.
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                text=True,
            )
        return self._process

    def _request(self, glsl: str) -> dict | None:
        """The worker's reply, or None when it died on this request."""
        worker = self._worker()
        try:
            worker.stdin.write(json.dumps({"fragment": glsl}) + "\n")
            worker.stdin.flush()
        except BrokenPipeError:
            return None
        line = worker.stdout.readline()
        if not line:
            worker.wait()
            return None
        reply = json.loads(line)
        if "fatal" in reply:
            raise CompilerUnavailable(reply["fatal"])
        return reply

    def compile(self, assembled: AssembledShader) -> list[Diagnostic]:
        """Diagnostics at the user's lines; empty when the shader compiled."""
        reply = self._request(assembled.glsl)
        if reply is None:
            return [out_argument_hazard(assembled.shader)]
        if reply.get("ok"):
            return []
        diagnostics = translate(assembled, reply["error"])
        return diagnostics or [at(assembled.shader.source, assembled.shader.offset,
                                  f"shader does not compile: {reply['error'].strip()}")]
