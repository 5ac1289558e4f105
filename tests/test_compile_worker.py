"""The compile worker's protocol: request ids, background compiles, a timeout that kills
and restarts a hanging worker, and a naga abort that costs only its own request.

Most tests run a fake worker (no GPU needed) that speaks the protocol and does what the
"GLSL" it is sent says: hang, abort, wait at a gate, or reply with a stale id. The
tests marked by `require_adapter` run the real worker, compiling real shaders.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import hang_guard, require_adapter

from wgshlb.diagnostics import SourceFile
from wgshlb.glsl import compile as compile_module
from wgshlb.glsl.assemble import AssembledShader, assemble_fragment
from wgshlb.glsl.compile import CompilerUnavailable, IsolatedCompiler
from wgshlb.language.library import parse_source

ROOT = Path(__file__).resolve().parent.parent

# Fragment "GLSL" for the fake worker: a command, then its argument.
FAKE_WORKER = r"""
import json, os, subprocess, sys

def reply(message):
    print(json.dumps(message), flush=True)

reply({"ready": True})
for line in sys.stdin:
    request = json.loads(line)
    command, _, argument = request["fragment"].partition(" ")
    if command == "hang":  # with a child, which the timeout must kill too
        child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(3600)"])
        with open(argument + ".tmp", "w") as pids:
            pids.write(f"{os.getpid()} {child.pid}")
        os.rename(argument + ".tmp", argument)
        child.wait()
    elif command == "abort":
        os.abort()
    elif command == "gate":  # a FIFO: opening it waits until the test opens the other end
        with open(argument) as gate:
            gate.read()
    elif command == "stale":  # a reply for the request queued behind this one
        reply({"id": request["id"] + 1, "stage": "module", "error": "stale reply"})
        print("a line that native code printed", flush=True)
    elif command == "error":
        reply({"id": request["id"], "stage": "module", "error": argument})
        continue
    reply({"id": request["id"], "ok": True})
"""

# The real worker, but a fragment "hang" hangs it (as naga or the driver might).
REAL_WORKER_THAT_HANGS = """
import time
from wgshlb.glsl import compile_worker

def compile_or_hang(device, vertex, glsl):
    if glsl == "hang":
        time.sleep(3600)
    return compile_worker.compile_fragment(device, vertex, glsl)

compile_worker.main(compile_or_hang)
"""

FAKE_TIMEOUT = 2.0  # the fake answers at once; only "hang" comes near this
REAL_TIMEOUT = 5.0  # a real compile takes well under a second on lavapipe


def shader(name: str, method: str = "color MainShader() { return vec4(0.5); }",
           fragment: str | None = None) -> AssembledShader:
    """An assembled shader whose `Shader` keyword is at line 3, column 3; `fragment`
    replaces its GLSL (a command for the fake worker)."""
    text = f"// {name}\n\n  Shader {name} {{\n  Method {{\n{method}\n  }}\n}}\n"
    (parsed,), diagnostics = parse_source(SourceFile(f"{name}.shlb", text))
    assert not diagnostics, [d.format() for d in diagnostics]
    assembled = assemble_fragment(parsed)
    return assembled if fragment is None else dataclasses.replace(assembled, glsl=fragment)


def fake(command: str) -> AssembledShader:
    return shader("Fake", fragment=command)


def bad(name: str) -> AssembledShader:
    """A real shader with an error at line 6, column 13."""
    return shader(name, "color MainShader() {\n  float x = undefinedThing;\n  return vec4(x);\n}")


def alive(pid: int) -> bool:
    """Whether a process exists and is no zombie (a killed orphan stays one until reaped)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def wait_until_dead(pid: int) -> None:
    with hang_guard():
        while alive(pid):
            time.sleep(0.01)


def wait_for_file(path: Path) -> str:
    with hang_guard():
        while not path.exists():
            time.sleep(0.01)
    return path.read_text()


@pytest.fixture
def fake_compiler() -> Iterator[IsolatedCompiler]:
    with IsolatedCompiler(FAKE_TIMEOUT, [sys.executable, "-c", FAKE_WORKER]) as compiler:
        yield compiler


needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")


def test_replies_are_matched_by_id_and_stale_ones_ignored(
        fake_compiler: IsolatedCompiler) -> None:
    with hang_guard():
        ids = [fake_compiler.submit(fake(c)) for c in ("stale", "error first", "plain",
                                                         "error last")]
        # Collected in another order than they were sent and answered.
        last = fake_compiler.wait(ids[3])
        stale = fake_compiler.wait(ids[0])
        first = fake_compiler.wait(ids[1])
        plain = fake_compiler.wait(ids[2])
    assert stale == [] and plain == []
    # The stale reply named the request behind it: it must not have become its result.
    assert [d.message for d in first] == ["shader is invalid: first"]
    assert [d.message for d in last] == ["shader is invalid: last"]
    assert len(set(ids)) == 4


def test_submit_and_result_do_not_wait(fake_compiler: IsolatedCompiler,
                                       tmp_path: Path) -> None:
    gate = tmp_path / "gate"
    os.mkfifo(gate)
    with hang_guard():
        # The worker cannot answer before the gate opens below: had submit or result
        # waited for the answer, this would hang (and hang_guard fail the test).
        gated = fake_compiler.submit(fake(f"gate {gate}"))
        behind = fake_compiler.submit(fake("plain"))
        assert fake_compiler.result(gated) is None
        assert fake_compiler.result(behind) is None
        assert fake_compiler.wait(gated, timeout=0) is None
        with open(gate, "w"):
            pass
        assert fake_compiler.wait(gated) == []
        assert fake_compiler.wait(behind) == []
    with pytest.raises(KeyError):  # each result is returned once
        fake_compiler.result(gated)


@needs_proc
def test_a_hanging_request_times_out_and_the_worker_restarts(
        fake_compiler: IsolatedCompiler, tmp_path: Path) -> None:
    pids = tmp_path / "pids"
    with hang_guard(30):
        assert fake_compiler.compile(fake("plain")) == []
        first_pid = fake_compiler.worker_pid
        hanging = fake_compiler.submit(fake(f"hang {pids}"))
        behind = fake_compiler.submit(fake("error behind"))
        (diagnostic,) = fake_compiler.wait(hanging)
        # The request queued behind the hanging one was not failed: it was resubmitted.
        assert [d.message for d in fake_compiler.wait(behind)] == ["shader is invalid: behind"]
    assert (diagnostic.path, diagnostic.line, diagnostic.col) == ("Fake.shlb", 3, 3)
    assert diagnostic.message == ("compiling shader 'Fake' took longer than 2 s: naga or "
                                  "the driver hangs; the worker was restarted")
    worker_pid, child_pid = map(int, pids.read_text().split())
    assert worker_pid == first_pid
    assert fake_compiler.worker_pid not in (None, first_pid)
    wait_until_dead(worker_pid)
    wait_until_dead(child_pid)  # its whole process group was killed


def test_an_abort_is_reported_and_the_requests_behind_it_complete(
        fake_compiler: IsolatedCompiler) -> None:
    with hang_guard(30):
        assert fake_compiler.compile(fake("plain")) == []
        first_pid = fake_compiler.worker_pid  # read while nothing is queued to change it
        aborting = fake_compiler.submit(fake("abort"))
        behind = [fake_compiler.submit(fake(c)) for c in ("plain", "error behind")]
        (diagnostic,) = fake_compiler.wait(aborting)
        assert fake_compiler.wait(behind[0]) == []
        assert [d.message for d in fake_compiler.wait(behind[1])] == [
            "shader is invalid: behind"]
    assert (diagnostic.line, diagnostic.col) == (3, 3)  # it has no out/inout call to blame
    assert "naga) aborted while writing SPIR-V" in diagnostic.message
    assert fake_compiler.worker_pid not in (None, first_pid)


@needs_proc
def test_close_while_a_request_hangs_returns(tmp_path: Path) -> None:
    pids = tmp_path / "pids"
    compiler = IsolatedCompiler(command=[sys.executable, "-c", FAKE_WORKER])  # 60 s
    hanging = compiler.submit(fake(f"hang {pids}"))
    worker_pid, child_pid = map(int, wait_for_file(pids).split())
    with hang_guard():  # well before the 60 s timeout could end it
        compiler.close()
    wait_until_dead(worker_pid)
    wait_until_dead(child_pid)
    with pytest.raises(KeyError):
        compiler.result(hanging)
    with hang_guard():  # closed is not broken: it starts a new worker
        assert compiler.compile(fake("plain")) == []
    compiler.close()


def test_no_adapter_raises_compiler_unavailable() -> None:
    worker = 'import json; print(json.dumps({"fatal": "no Vulkan adapter: install one"}))'
    with IsolatedCompiler(FAKE_TIMEOUT, [sys.executable, "-c", worker]) as compiler:
        with hang_guard(), pytest.raises(CompilerUnavailable, match="install one"):
            compiler.compile(fake("plain"))
        with pytest.raises(CompilerUnavailable):
            compiler.submit(fake("plain"))


@pytest.mark.parametrize(("command", "reason"), [
    ([sys.executable, "-c", "raise SystemExit(3)"], "exited with code 3 before it was ready"),
    (["/nonexistent/wgshlb-worker"], "could not be started ("),
])
def test_a_worker_that_cannot_start_fails_the_request(command: list[str], reason: str) -> None:
    with IsolatedCompiler(FAKE_TIMEOUT, command) as compiler, hang_guard():
        (diagnostic,) = compiler.compile(fake("plain"))
    assert (diagnostic.line, diagnostic.col) == (3, 3)
    assert reason in diagnostic.message and "'Fake' was not compiled" in diagnostic.message


def test_a_worker_that_never_gets_ready_is_given_up(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(compile_module, "START_TIMEOUT", 0.5)  # then the 1 s timeout rules
    command = [sys.executable, "-c", "import time; time.sleep(3600)"]
    with IsolatedCompiler(1.0, command) as compiler, hang_guard():
        (diagnostic,) = compiler.compile(fake("plain"))
    assert "did not start within 1 s" in diagnostic.message


def test_a_discarded_request_gives_no_result(fake_compiler: IsolatedCompiler) -> None:
    with hang_guard():
        dropped = fake_compiler.submit(fake("plain"))
        fake_compiler.discard(dropped)
        assert fake_compiler.compile(fake("error kept")) != []
    with pytest.raises(KeyError):
        fake_compiler.result(dropped)


# The real worker.


def test_several_real_compiles_in_flight_are_matched_by_id() -> None:
    require_adapter()
    with IsolatedCompiler(REAL_TIMEOUT) as compiler, hang_guard(60):
        ids = [compiler.submit(s) for s in (shader("A"), bad("B"), shader("C"), bad("D"))]
        results = {i: compiler.wait(i) for i in reversed(ids)}
    assert results[ids[0]] == [] and results[ids[2]] == []
    for request_id, path in ((ids[1], "B.shlb"), (ids[3], "D.shlb")):
        (diagnostic,) = results[request_id]
        assert (diagnostic.path, diagnostic.line, diagnostic.col) == (path, 6, 13)
        assert "unknown variable 'undefinedThing'" in diagnostic.message


def test_a_compile_that_never_returns_times_out_and_the_worker_restarts() -> None:
    require_adapter()
    command = [sys.executable, "-c", REAL_WORKER_THAT_HANGS]
    with IsolatedCompiler(REAL_TIMEOUT, command) as compiler, hang_guard(120):
        assert compiler.compile(shader("First")) == []
        first_pid = compiler.worker_pid
        hanging = compiler.submit(shader("Hang", fragment="hang"))
        behind = compiler.submit(bad("Behind"))
        (diagnostic,) = compiler.wait(hanging)
        (error,) = compiler.wait(behind)  # really compiled, by the new worker
        assert compiler.compile(shader("Next")) == []
        assert compiler.worker_pid not in (None, first_pid)
    assert (diagnostic.path, diagnostic.line, diagnostic.col) == ("Hang.shlb", 3, 3)
    assert diagnostic.message == ("compiling shader 'Hang' took longer than 5 s: naga or "
                                  "the driver hangs; the worker was restarted")
    assert (error.path, error.line, error.col) == ("Behind.shlb", 6, 13)
    assert "unknown variable 'undefinedThing'" in error.message


def test_a_naga_abort_costs_only_its_request() -> None:
    require_adapter()
    path = ROOT / "tests/crash_scene/crash.shlb"
    (crash,), diagnostics = parse_source(SourceFile(str(path), path.read_text()))
    assert not diagnostics
    with IsolatedCompiler(REAL_TIMEOUT) as compiler, hang_guard(120):
        assert compiler.compile(shader("Before")) == []
        first_pid = compiler.worker_pid
        aborting = compiler.submit(assemble_fragment(crash))
        behind = [compiler.submit(s) for s in (shader("Fine"), bad("Bad"))]
        (diagnostic,) = compiler.wait(aborting)
        fine, error = (compiler.wait(i) for i in behind)
        assert compiler.worker_pid not in (None, first_pid)
    assert (diagnostic.line, diagnostic.col) == (11, 13)
    assert "naga aborts" in diagnostic.message and "'p.y'" in diagnostic.message
    assert fine == []
    assert [(e.path, e.line, e.col) for e in error] == [("Bad.shlb", 6, 13)]
