"""A fast path for the C types wgpu-py asks cffi for.

wgpu-py builds every descriptor with `ffi.new("WGPUFoo *")`; cffi parses each new type
string with pycparser, inside a preamble that declares every typedef of webgpu.h, about
13 ms a string here. The demo's first picture asks for 67 of them: 0.9 s of its 1.5 s
(measured: tests/test_device.py prints it). Nearly all have the form `NAME *`, `NAME[]`
or `NAME *[]` of a typedef the header declared, or of `char`: for those the type is built
from the declaration cffi already holds, the same model object its parser would build,
so cffi returns the same ctype object (the test compares every such type with the
parser's). Anything else goes to cffi as before. Applied only where cffi has the
internals this relies on (cffi 1.15 to 2.x); elsewhere nothing changes.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

_SIMPLE = re.compile(r"^\s*(\w+)\s*(\*)?\s*(\[\])?\s*$")
_PRIMITIVES = {"char"}


def simple_model(ffi: Any, cdecl: str) -> object | None:
    """cffi's model of `cdecl` when it is a simple form of a declared typedef, else None."""
    from cffi import model

    match = _SIMPLE.match(cdecl)
    if match is None:
        return None
    name, pointer, array = match.groups()
    if name in _PRIMITIVES:
        base: object = model.PrimitiveType(name)
    else:
        declared = ffi._parser._declarations.get(f"typedef {name}")
        if declared is None:
            return None
        base = declared[0]
    if pointer:
        base = model.PointerType(base)
    if array:
        base = model.ArrayType(base, None)
    return base


def install(ffi: Any) -> bool:
    """Give `ffi` the fast path; False where its cffi lacks what it relies on."""
    needed = ("_parser", "_parsed_types", "_get_cached_btype", "_typeof_locked")
    if not all(hasattr(ffi, name) for name in needed) or \
            not hasattr(ffi._parser, "_declarations"):
        return False
    if getattr(ffi._typeof_locked, "wgshlb_fast", False):
        return True
    parse: Callable[[str], tuple] = ffi._typeof_locked

    def typeof_locked(cdecl: str) -> tuple:
        known = ffi._parsed_types.get(cdecl)
        if known is not None:
            return known
        found = simple_model(ffi, cdecl) if isinstance(cdecl, str) else None
        if found is None:
            return parse(cdecl)
        result = ffi._get_cached_btype(found), False
        ffi._parsed_types[cdecl] = result
        return result

    typeof_locked.wgshlb_fast = True  # type: ignore[attr-defined]
    ffi._typeof_locked = typeof_locked
    return True
