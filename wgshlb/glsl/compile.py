"""Compiling assembled shaders through wgpu/naga in an isolated child process.

naga can abort the whole process (gfx-rs/wgpu#4540) or, with a driver, take arbitrarily
long, so user GLSL is compiled in a worker process (`compile_worker.py`) that is
restarted after it dies and killed when a request runs past the timeout. Requests are
queued in this process and given to the worker one at a time: only the request the
worker is running can be lost with it, and everything queued behind it simply goes to
the next worker.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from types import TracebackType

from wgshlb.diagnostics import Diagnostic, at
from wgshlb.glsl.assemble import AssembledShader
from wgshlb.glsl.naga_errors import out_argument_hazard, translate

DEFAULT_TIMEOUT = 60.0  # s per request; lavapipe needs ~1.3 s for a 2000-property shader
# Bringing a worker up (imports, adapter, device) is not the shader's fault, and takes
# seconds on a loaded machine: it gets its own allowance, never less than the timeout.
START_TIMEOUT = 60.0
CLOSE_GRACE = 5.0  # s an idle worker gets to exit by itself before it is killed
WORKER_COMMAND = (sys.executable, "-m", "wgshlb.glsl.compile_worker")


class CompilerUnavailable(RuntimeError):
    """No GPU adapter for the compiler (the message says how to install one)."""


@dataclass(eq=False)
class _Worker:
    process: subprocess.Popen[str]
    started: float  # time.monotonic() at the start
    ready: bool = False  # the worker said its device is up


def _kill(process: subprocess.Popen[str]) -> None:
    """Kill the worker and whatever it started (it leads its own process group)."""
    try:
        if hasattr(os, "killpg"):
            os.killpg(process.pid, signal.SIGKILL)
        else:  # pragma: no cover - no process groups (Windows)
            process.kill()
    except (ProcessLookupError, PermissionError):
        pass  # the group is gone already


class IsolatedCompiler:
    """Compiles in a worker process, with request ids, a timeout and restarts.

    `submit` queues a shader and returns its request id at once; `result` says, without
    waiting, whether it is done; `wait` and `compile` block. Each result is returned
    once: after that (or after `discard` or `close`) the id is unknown and `result` and
    `wait` raise KeyError. Diagnostics are at the user's lines; `[]` means it compiled.

    A request that runs longer than `timeout` seconds in the worker gets a diagnostic at
    its `Shader` line, the worker (and its children) is killed, and the requests queued
    behind it go to a fresh worker. A worker that dies on a request (a naga abort) gives
    that request the out/inout-argument diagnostic and the same fresh start to the rest.
    When the worker finds no GPU adapter, every call raises CompilerUnavailable from
    then on, except for results that were already done.

    `command` replaces the worker's command line (tests start workers that hang); it
    must speak the protocol of `compile_worker.py`.
    """

    def __init__(self, timeout: float = DEFAULT_TIMEOUT,
                 command: list[str] | None = None) -> None:
        self.timeout = timeout
        self._command = list(command or WORKER_COMMAND)
        self._changed = threading.Condition()  # guards everything below; notified on change
        self._next_id = 1
        self._pending: dict[int, AssembledShader] = {}  # queued or running
        self._queue: deque[int] = deque()  # pending and not yet given to a worker, in order
        self._running: int | None = None  # the one request the worker has
        self._running_since = 0.0
        self._results: dict[int, list[Diagnostic]] = {}
        self._worker: _Worker | None = None
        self._fatal: str | None = None
        self._supervisor: threading.Thread | None = None
        self._stopping = False

    def __enter__(self) -> IsolatedCompiler:
        return self

    def __exit__(self, kind: type | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()

    @property
    def worker_pid(self) -> int | None:
        """The current worker's process id (None before the first request)."""
        with self._changed:
            return self._worker.process.pid if self._worker is not None else None

    # The API.

    def compile(self, assembled: AssembledShader) -> list[Diagnostic]:
        """Diagnostics at the user's lines; empty when the shader compiled.

        Blocks for at most the timeout (plus a worker start) once the requests queued
        before this one are done.
        """
        request_id = self.submit(assembled)
        try:
            diagnostics = self.wait(request_id)
        except BaseException:
            # Ctrl-C while waiting: nobody will collect this result, so do not keep it.
            self.discard(request_id)
            raise
        assert diagnostics is not None  # without a timeout, wait returns only a result
        return diagnostics

    def warm_up(self) -> None:
        """Start the worker now, before any request: it imports wgpu and creates its
        device while the caller creates its own. A failure to start is reported at the
        first request."""
        with self._changed:
            if self._worker is None and self._fatal is None:
                try:
                    self._worker = self._start()
                except OSError:
                    return

    def submit(self, assembled: AssembledShader) -> int:
        """Queue a shader for compiling; returns its request id without waiting."""
        with self._changed:
            if self._fatal is not None:
                raise CompilerUnavailable(self._fatal)
            request_id = self._next_id
            self._next_id += 1
            self._pending[request_id] = assembled
            self._queue.append(request_id)
            self._stopping = False
            if self._supervisor is None:
                self._supervisor = threading.Thread(
                    target=self._supervise, name="wgshlb-compile-supervisor", daemon=True)
                self._supervisor.start()
            self._changed.notify_all()
            return request_id

    def result(self, request_id: int) -> list[Diagnostic] | None:
        """The request's diagnostics once it is done (then forgotten), else None."""
        with self._changed:
            return self._take(request_id)

    def wait(self, request_id: int, timeout: float | None = None) -> list[Diagnostic] | None:
        """Like `result`, but waits up to `timeout` seconds (None: until it is done)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._changed:
            while (diagnostics := self._take(request_id)) is None:
                if deadline is None:
                    self._changed.wait()
                elif (remaining := deadline - time.monotonic()) > 0:
                    self._changed.wait(remaining)
                else:
                    return None
            return diagnostics

    def discard(self, request_id: int) -> None:
        """Forget a request whose result is no longer wanted (a running one still runs)."""
        with self._changed:
            self._pending.pop(request_id, None)
            self._results.pop(request_id, None)
            if request_id in self._queue:
                self._queue.remove(request_id)

    def close(self) -> None:
        """Stop the worker and forget every request; the compiler can be used again.

        An idle worker is asked to exit (its stdin closed) and killed after CLOSE_GRACE;
        a busy one is killed at once, since nobody will read what it is working on.
        """
        with self._changed:
            worker = self._worker
            busy = worker is not None and (self._running is not None or not worker.ready)
            self._worker, self._running = None, None
            self._pending.clear()
            self._queue.clear()
            self._results.clear()
            self._stopping = True
            supervisor = self._supervisor
            self._changed.notify_all()
        if worker is not None and busy:
            _kill(worker.process)  # first: the supervisor may be writing to it
        if supervisor is not None:
            supervisor.join(CLOSE_GRACE)
        if worker is None:
            return
        if not busy:
            try:
                worker.process.stdin.close()
                worker.process.wait(CLOSE_GRACE)
                return
            except (OSError, subprocess.TimeoutExpired):
                _kill(worker.process)  # a broken pipe, or a worker that does not exit
        # Killed: it is gone within milliseconds; should the kernel take longer, its
        # reader thread reaps it, and close returns all the same.
        with contextlib.suppress(subprocess.TimeoutExpired):
            worker.process.wait(CLOSE_GRACE)

    # Under the lock.

    def _take(self, request_id: int) -> list[Diagnostic] | None:
        if request_id in self._results:
            return self._results.pop(request_id)
        if self._fatal is not None:
            raise CompilerUnavailable(self._fatal)
        if request_id not in self._pending:
            raise KeyError(f"no compile request {request_id} (never submitted, already "
                           "returned, discarded or closed)")
        return None

    def _finish(self, request_id: int, diagnostics: list[Diagnostic]) -> None:
        """Record a result (unless the request was discarded meanwhile)."""
        if self._pending.pop(request_id, None) is not None:
            self._results[request_id] = diagnostics
        if self._running == request_id:
            self._running = None
        self._changed.notify_all()

    def _retire(self) -> None:
        """Kill the current worker; the supervisor starts another when there is work."""
        if self._worker is not None:
            _kill(self._worker.process)
            self._worker = None

    def _fail_queued(self, reason: str) -> None:
        """The worker could not start: every queued request fails (retrying would only
        repeat it); the next submit tries a new worker."""
        while self._queue:
            request_id = self._queue.popleft()
            shader = self._pending[request_id].shader
            self._finish(request_id, [at(shader.source, shader.offset, (
                f"the shader compiler's worker {reason}; shader '{shader.name}' was not "
                "compiled"))])

    # The background threads.

    def _supervise(self) -> None:
        """Start workers, hand them requests one at a time, and enforce the timeouts."""
        with self._changed:
            try:
                self._supervise_locked()
            except BaseException as error:
                # Nobody would finish the pending requests: make every wait raise
                # instead of blocking forever (the traceback still goes to stderr).
                self._fatal = f"the compile supervisor failed: {error!r}"
                raise
            finally:
                # Cleared here, under the lock, so that a submit after this point
                # starts a new supervisor rather than counting on this one.
                self._supervisor = None
                self._changed.notify_all()

    def _supervise_locked(self) -> None:
        while not self._stopping:
            now = time.monotonic()
            worker = self._worker
            start_allowance = max(START_TIMEOUT, self.timeout)
            if self._fatal is not None or (self._running is None and not self._queue):
                self._changed.wait()
            elif self._running is not None:
                remaining = self._running_since + self.timeout - now
                if remaining > 0:
                    self._changed.wait(remaining)
                else:
                    self._time_out(self._running)
            elif worker is None:
                try:
                    self._worker = self._start()
                except OSError as error:  # a missing or unrunnable command
                    self._fail_queued(f"could not be started ({error})")
            elif not worker.ready:
                remaining = worker.started + start_allowance - now
                if remaining > 0:
                    self._changed.wait(remaining)
                else:
                    self._retire()
                    self._fail_queued(f"did not start within {start_allowance:g} s")
            else:
                self._send(worker, self._queue.popleft())

    def _time_out(self, request_id: int) -> None:
        assembled = self._pending.get(request_id)
        self._retire()
        if assembled is None:  # discarded while it hung: nobody to tell
            self._running = None
            return
        shader = assembled.shader
        self._finish(request_id, [at(shader.source, shader.offset, (
            f"compiling shader '{shader.name}' took longer than {self.timeout:g} s: naga "
            "or the driver hangs; the worker was restarted"))])

    def _send(self, worker: _Worker, request_id: int) -> None:
        """Give the idle, ready worker a request; its clock starts now."""
        self._running, self._running_since = request_id, time.monotonic()
        assembled = self._pending[request_id]
        line = json.dumps({"id": request_id, "fragment": assembled.glsl,
                           "stage": assembled.target.stage})
        # A large shader does not fit the pipe: writing waits for the worker to read it
        # (it is idle, so it does), and submit and result must not wait meanwhile.
        self._changed.release()
        try:
            worker.process.stdin.write(line + "\n")
            worker.process.stdin.flush()
            sent = True
        except (OSError, ValueError):  # the worker is gone (or was closed under us)
            sent = False
        finally:
            self._changed.acquire()
        if not sent and self._worker is worker and self._running == request_id:
            # It died before reading the request, which is therefore not to blame.
            self._running = None
            self._queue.appendleft(request_id)
            self._retire()

    def _start(self) -> _Worker:
        process = subprocess.Popen(
            self._command,
            # naga's panic text goes to stderr; the user gets a located diagnostic instead.
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
            text=True, encoding="utf-8",
            # Its own process group, so a timeout kills whatever it started too.
            start_new_session=True,
        )
        worker = _Worker(process, time.monotonic())
        threading.Thread(target=self._read, args=(worker,), daemon=True,
                         name=f"wgshlb-compile-reader-{process.pid}").start()
        return worker

    def _read(self, worker: _Worker) -> None:
        """Match the worker's replies to the running request, until its output ends."""
        for line in worker.process.stdout:
            try:
                message = json.loads(line)
            except ValueError:
                continue  # not a reply: the worker keeps its stdout for replies only
            if not isinstance(message, dict):
                continue
            with self._changed:
                if self._worker is not worker:
                    continue  # killed or closed: whatever it still says is stale
                if message.get("ready"):
                    worker.ready = True
                    self._changed.notify_all()
                elif "fatal" in message:
                    self._fatal = str(message["fatal"])
                    self._changed.notify_all()
                elif self._running is not None and message.get("id") == self._running:
                    self._finish(self._running, self._diagnostics(self._running, message))
                # Any other id is a reply to a request it no longer has: ignored.
        returncode = worker.process.wait()
        for stream in (worker.process.stdout, worker.process.stdin):
            # A pipe the worker broke fails to flush; one closed already is fine.
            with contextlib.suppress(OSError, ValueError):
                stream.close()
        with self._changed:
            if self._worker is not worker:
                return  # its end was decided here (timeout, close)
            self._worker = None
            if self._fatal is not None:
                pass  # it said why it stopped
            elif self._running is not None:
                # It died on this request: naga's abort is the known cause.
                assembled = self._pending.get(self._running)
                hazard = [out_argument_hazard(assembled.shader)] if assembled else []
                self._finish(self._running, hazard)
            elif not worker.ready:
                self._fail_queued(f"exited with code {returncode} before it was ready")
            self._changed.notify_all()

    def _diagnostics(self, request_id: int, reply: dict) -> list[Diagnostic]:
        if reply.get("ok"):
            return []
        assembled = self._pending.get(request_id)
        if assembled is None:
            return []  # discarded: _finish drops it anyway
        error = str(reply.get("error", reply))
        try:
            diagnostics = translate(assembled, error)
        except Exception:  # noqa: BLE001 - the raw text below beats a dead reader thread
            diagnostics = []
        return diagnostics or [at(assembled.shader.source, assembled.shader.offset,
                                  f"shader does not compile: {error.strip()}")]
