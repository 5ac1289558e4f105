"""The memory budget of a load (wgshlb/budget.py) and each backend's size limits, checked up
front: an item over the budget is refused at its scene key before its memory is taken (the
peak of the refusing process, measured in a fresh subprocess as tests/test_memory.py does,
stays near its baseline), and the estimates the budget charges are upper bounds of what
building the item measurably takes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import require_adapter
from PIL import Image

from wgshlb.budget import MIB, BudgetError, MemoryBudget
from wgshlb.scene.meshes import _BUILD_PEAK, builtin_counts, builtin_mesh, mesh_bytes
from wgshlb.session import Session, SessionError

pytest.importorskip("resource")

ROOT = Path(__file__).resolve().parent.parent
SHADERS = ROOT / "assets/shaders"

# Runs the CLI (argv[1:]) in this process, then prints one JSON line: its exit code, its
# output and this process's peak resident size over what it was before the command ran.
CLI_PEAK = """
import contextlib, io, json, sys
from pathlib import Path
def peak():
    return int(Path("/proc/self/status").read_text().split("VmHWM:")[1].split()[0]) * 1024
from wgshlb.cli import main
import wgshlb.session, wgshlb.render.raytracer, wgshlb.render.gl_renderer  # the baseline
base = peak()
out, err = io.StringIO(), io.StringIO()
with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
    try:
        rc = main(sys.argv[1:])
    except SystemExit as exit:
        rc = exit.code
print(json.dumps({"rc": rc, "stdout": out.getvalue(), "stderr": err.getvalue(),
                  "peak": peak() - base}))
"""

# Builds one built-in mesh (argv[1], argv[2]) and prints the peak it took, in bytes.
BUILD_PEAK = """
import json, sys
from pathlib import Path
def peak():
    return int(Path("/proc/self/status").read_text().split("VmHWM:")[1].split()[0]) * 1024
from wgshlb.scene.meshes import builtin_mesh
base = peak()
mesh = builtin_mesh(sys.argv[1], int(sys.argv[2]))
print(json.dumps({"peak": peak() - base}))
"""

needs_proc = pytest.mark.skipif(not Path("/proc/self/status").exists(),
                                reason="peak memory is read from /proc/self/status")


def run_cli(*args: str, timeout: float = 300) -> dict:
    done = subprocess.run([sys.executable, "-c", CLI_PEAK, *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


def assert_refused(result: dict, code: int, *needles: str) -> None:
    assert result["rc"] == code, result
    for needle in needles:
        assert needle in result["stderr"], result["stderr"]
    assert "Traceback" not in result["stderr"]
    assert "internal error" not in result["stderr"]
    assert "wrote" not in result["stdout"]


def scene(folder: Path, body: str, size: str = "[32, 32]") -> Path:
    path = folder / "scene.toml"
    path.write_text(f'size = {size}\nshaders = ["{SHADERS}"]\n\n{body}')
    return path


def actor(mesh: str, tessellation: int | None = None, material: str = "m") -> str:
    line = f"tessellation = {tessellation}\n" if tessellation is not None else ""
    return f'[[actors]]\nmaterial = "{material}"\nmesh = "{mesh}"\n{line}\n'


PHONG = '[materials.m]\nshader = "Phong"\n\n'


# --------------------------------------------------------------------------- the budget


def test_an_item_over_the_budget_is_refused_naming_the_largest_items() -> None:
    budget = MemoryBudget(100 * MIB)
    budget.reserve("a", "image a.png", 40 * MIB)
    budget.reserve("b", "mesh b", 30 * MIB)
    budget.reserve("a", "image a.png", 40 * MIB)  # the same item again: counted once
    assert budget.held == 70 * MIB
    with pytest.raises(BudgetError) as error:
        budget.reserve("c", "mesh c", 20 * MIB, building=20 * MIB)
    text = str(error.value)
    assert "mesh c needs 40.0 MiB (20.0 MiB kept, 20.0 MiB more while it is built)" in text
    assert "image a.png (40.0 MiB), mesh b (30.0 MiB)" in text
    assert "--memory-budget" in text
    assert budget.held == 70 * MIB  # nothing of the refused item was counted


@pytest.mark.parametrize(("kind", "levels"), [
    ("sphere", range(9)), ("cylinder", [3, 4, 5, 100, 4096]), ("cone", [3, 7, 4096]),
    ("torus", [3, 15, 16, 17, 33, 1000]), ("box", [None]), ("plane", [None])])
def test_the_counts_the_budget_charges_bound_the_built_meshes(kind: str, levels: list) -> None:
    for level in levels:
        mesh = builtin_mesh(kind, level)
        vertices, triangles = builtin_counts(kind, level)
        assert mesh.vertex_count <= vertices
        assert mesh.indices.size // 3 == triangles


@needs_proc
@pytest.mark.parametrize(("kind", "level"), [("sphere", 7), ("torus", 2048), ("cone", 4096)])
def test_the_build_peak_the_budget_charges_bounds_the_measured_one(kind: str, level: int) -> None:
    done = subprocess.run([sys.executable, "-c", BUILD_PEAK, kind, str(level)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, check=True)
    measured = json.loads(done.stdout)["peak"]
    vertices, triangles = builtin_counts(kind, level)
    arrays = vertices * 32 + triangles * 12
    print(f"\n{kind}:{level}: build peak {measured / arrays:.2f}x its arrays "
          f"(charged {_BUILD_PEAK[kind]}x)")
    # 1 MiB for the allocator's granularity: a cone's largest mesh is 0.5 MB.
    assert measured <= _BUILD_PEAK[kind] * arrays + MIB


# --------------------------------------------------------------------------- scenes


@needs_proc
def test_two_large_tori_are_refused_before_they_are_built(tmp_path: Path) -> None:
    path = scene(tmp_path, PHONG + actor("torus", 4096) + actor("torus", 4095))
    result = run_cli("render", str(path), "-o", str(tmp_path / "out.png"))
    assert_refused(result, 1, f"{path}:9:1: error: actors[0].mesh: mesh torus:4096 needs",
                   f"{path}:14:1: error: actors[1].mesh: mesh torus:4095 needs",
                   "memory budget of 2048 MiB")
    print(f"\npeak of the refusing process: {result['peak'] / MIB:.0f} MiB")
    assert result["peak"] < 100 * MIB  # before: 3.5 GB


@needs_proc
def test_images_past_the_budget_are_refused_at_their_key_before_decoding(
        tmp_path: Path) -> None:
    materials = ""
    for index in range(3):
        # Different content, so the image cache cannot share them.
        pixels = np.zeros((4096, 4096, 3), np.uint8)
        pixels[0, 0] = index
        Image.fromarray(pixels).save(tmp_path / f"black{index}.png")
        materials += (f'[materials.m{index}]\nshader = "TexturedPhong"\n'
                      f'albedoMap = "black{index}.png"\n\n')
    actors = "".join(actor("plane", material=f"m{index}") for index in range(3))
    path = scene(tmp_path, materials + actors)
    budget = 400
    result = run_cli("render", str(path), "-o", str(tmp_path / "out.png"),
                     "--memory-budget", str(budget))
    # Each 4096^2 image keeps 1.75x its 85 MiB mip chain and takes 0.5x more while made:
    # two fit in 400 MiB, the third does not.
    assert_refused(result, 1, f"{path}:14:1: error: materials.m2.albedoMap: image "
                              f"black2.png needs",
                   "memory budget of 400 MiB", "image black0.png (")
    assert "materials.m0.albedoMap" not in result["stderr"]
    assert "materials.m1.albedoMap" not in result["stderr"]
    print(f"\npeak: {result['peak'] / MIB:.0f} MiB of a {budget} MiB budget")
    assert result["peak"] < budget * MIB


@needs_proc
def test_a_traced_frame_too_large_to_cast_is_refused_before_its_buffers(
        tmp_path: Path) -> None:
    require_adapter()
    path = scene(tmp_path, PHONG + actor("sphere"), size="[20000, 20000]")
    result = run_cli("render", str(path), "-o", str(tmp_path / "out.png"), "--raytrace")
    assert_refused(result, 1, f"{path}:1:1: error: size: 20000 x 20000 is too large: "
                              "this adapter's images are at most")
    assert result["peak"] < 300 * MIB  # before: MemoryError after 3.3 GB
    small = scene(tmp_path, PHONG + actor("sphere"))
    result = run_cli("render", str(small), "-o", str(tmp_path / "out.png"), "--raytrace",
                     "--size", "2100", "2000")
    assert_refused(result, 2, "--size 2100 2000: the ray tracer casts at most 4194240 rays "
                              "a frame (4200000 asked, msaa 1)")
    result = run_cli("render", str(small), "-o", str(tmp_path / "out.png"), "--raytrace",
                     "--size", "1200", "1000", "--msaa", "4")
    assert_refused(result, 2, "(4800000 asked, msaa 4)")


@needs_proc
def test_a_frame_whose_buffers_pass_the_budget_is_refused(tmp_path: Path) -> None:
    require_adapter()
    path = scene(tmp_path, PHONG + actor("sphere"))
    result = run_cli("render", str(path), "-o", str(tmp_path / "out.png"),
                     "--size", "8000", "8000")
    assert_refused(result, 2, "--size 8000 8000: a frame of 8000 x 8000 (msaa 1) needs",
                   "memory budget of 2048 MiB")
    assert result["peak"] < 300 * MIB


@pytest.mark.parametrize(("command", "message"), [
    (("render", "--backend", "gl"), "this OpenGL driver's framebuffers are at most"),
    (("compare",), "this adapter's images are at most"),
])
def test_each_backend_checks_its_size_limit_up_front(tmp_path: Path, command: tuple,
                                                     message: str) -> None:
    require_adapter()
    path = scene(tmp_path, PHONG + actor("sphere"))
    result = run_cli(command[0], str(path), "-o", str(tmp_path / "out.png"), *command[1:],
                     "--size", "100000", "1")
    assert_refused(result, 2, f"--size 100000 1: {message}")


def test_a_bvh_over_the_budget_is_refused_naming_it(tmp_path: Path) -> None:
    require_adapter()
    # The level-8 sphere keeps ~85 MiB; its BVH keeps 150 and takes 200 bytes more a
    # triangle while built (1.31M triangles: ~440 MiB) past a 450 MiB budget.
    path = scene(tmp_path, PHONG + actor("sphere", 8))
    result = run_cli("render", str(path), "-o", str(tmp_path / "out.png"), "--raytrace",
                     "--memory-budget", "450")
    assert_refused(result, 1, "the BVH of a mesh of 1310720 triangles needs",
                   "memory budget of 450 MiB", "mesh sphere:8 (")


def test_memory_budget_must_be_a_positive_number() -> None:
    for value in ("0", "-5", "lots"):
        result = run_cli("render", "assets/scenes/demo.toml", "-o", "/tmp/never.png",
                         "--memory-budget", value)
        assert_refused(result, 2, "argument --memory-budget:")


def test_a_session_edit_past_the_budget_is_refused_and_changes_nothing(
        tmp_path: Path) -> None:
    path = scene(tmp_path, PHONG + actor("sphere", 2))
    session = Session.open(path, memory_budget=512 * MIB)
    before = session.actors[0].mesh
    with pytest.raises(SessionError, match=r"actor '.*'\.mesh: mesh torus:4096 needs"):
        session.set_mesh(0, "torus", 4096)
    assert session.actors[0].mesh is before
    assert not session.undo_labels
    # What the scene holds counts: a second large mesh fits alone but not beside the first.
    session.set_mesh(0, "torus", 1024)
    held = mesh_bytes(*builtin_counts("torus", 1024))
    assert held < 512 * MIB
    session.add_actor("other", "sphere", "m")
    session.set_mesh(1, "torus", 1000)  # ~ as large again: fits beside it
    with pytest.raises(SessionError, match="already held"):
        session.set_mesh(1, "torus", 2048)
