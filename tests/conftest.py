"""Fixtures shared by the GPU tests: one Renderer and the shipped shader library."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType

import pytest

from wgshlb.diagnostics import SourceFile
from wgshlb.gpu.device import NoAdapterError, choose_adapter
from wgshlb.language.library import Library, load_library, parse_source
from wgshlb.language.model import Shader
from wgshlb.render.renderer import Renderer

ROOT = Path(__file__).resolve().parent.parent
# The shipped shaders, one a file: what `wgshlb check` with no paths checks.
SHIPPED_SHADERS = len(list((ROOT / "assets/shaders").glob("*.shlb")))
MAIN = "Method { color MainShader() { return vec4(1.0); } }"


def shader_with(properties: str, name: str = "S") -> Shader:
    """A valid shader of the given Property block text (and a trivial MainShader)."""
    shaders, diagnostics = parse_source(SourceFile(f"{name}.shlb", f"Shader {name} {{ "
                                                   f"Property {{ {properties} }} {MAIN} }}"))
    assert not diagnostics, [d.format() for d in diagnostics]
    return shaders[0]


class Hang(Exception):
    pass


@contextmanager
def hang_guard(seconds: float = 10.0) -> Iterator[None]:
    """Raise Hang if the block runs longer than `seconds` (a guard, not a benchmark)."""
    if not hasattr(signal, "setitimer"):
        yield
        return

    def expired(signum: int, frame: FrameType | None) -> None:
        raise Hang(f"still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def require_adapter() -> None:
    """Skip, saying why, where no Vulkan adapter is installed."""
    try:
        choose_adapter()
    except NoAdapterError as error:
        print(f"\nskipped: {error}")
        pytest.skip(str(error))


@pytest.fixture(scope="session")
def renderer() -> Iterator[Renderer]:
    require_adapter()
    with Renderer(isolate=False) as shared:  # shipped shaders: checked by test_compile
        yield shared


@pytest.fixture(scope="session")
def per_material_renderer() -> Iterator[Renderer]:
    """A renderer binding each material on its own (render --binding per-material)."""
    require_adapter()
    with Renderer(isolate=False, binding="per-material") as own:
        yield own


@pytest.fixture(params=["batched", "per-material"])
def any_renderer(request: pytest.FixtureRequest) -> Renderer:
    """Each binding mode's renderer in turn."""
    name = "renderer" if request.param == "batched" else "per_material_renderer"
    return request.getfixturevalue(name)


@pytest.fixture(scope="session")
def library() -> Library:
    return load_library([ROOT / "assets/shaders"])
