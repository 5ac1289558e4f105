"""Stored-type policies: how a target's uniform block declares the property types its
compiler cannot take as written. A target picks one (glsl/targets.py).

The bytes never change with the policy: a bool is one 4-byte word (0 or 1) in every std140
block, and a 2-row matrix's columns are 16 bytes apart whether it is declared `mat2` or
`vec4[2]`. Only the declared type, and so whether the generated code must rebuild the
value, differs.
"""

from __future__ import annotations

from dataclasses import dataclass

from wgshlb.language.types import PropertyType


@dataclass(frozen=True)
class StoragePolicy:
    name: str
    bool_as_uint: bool  # declare bool as uint (naga: "not host-shareable")
    two_row_matrices_as_columns: bool  # declare mat2 as vec4 columns (naga refuses it)

    def block_type(self, prop_type: PropertyType) -> str:
        """The GLSL type a std140 block declares for a property: `float[4]`, `vec4[2]`."""
        element = prop_type.element
        suffix = f"[{prop_type.array_length}]" if prop_type.array_length else ""
        if self.two_row_matrices_as_columns and element.is_matrix and element.rows == 2:
            return f"vec4[{element.columns * max(prop_type.array_length, 1)}]"
        if self.bool_as_uint and element.scalar == "bool":
            return "uint" + suffix
        return element.glsl + suffix


# naga (the vulkan target) refuses bool and 2-row matrices in uniform blocks. Every target
# can read these declarations, so it is also the default where no target is named.
NAGA_STORAGE = StoragePolicy("naga", bool_as_uint=True, two_row_matrices_as_columns=True)
# GLSL's own std140 takes bool and mat2 as they are (OpenGL 4.6, 7.6.2.2).
GLSL_STORAGE = StoragePolicy("glsl", bool_as_uint=False, two_row_matrices_as_columns=False)
