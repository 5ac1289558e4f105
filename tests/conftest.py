"""Fixtures shared by the GPU tests: one Renderer and the shipped shader library."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from wgshlb.gpu.device import NoAdapterError, choose_adapter
from wgshlb.language.library import Library, load_library
from wgshlb.render.renderer import Renderer

ROOT = Path(__file__).resolve().parent.parent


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
def library() -> Library:
    return load_library([ROOT / "assets/shaders"])
