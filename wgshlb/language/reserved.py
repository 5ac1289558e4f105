"""Names a .shlb author may not give to a property or function."""

from __future__ import annotations

import re
from functools import cache

from wgshlb.glsl.templates import TEMPLATE_NAMES, template_text

# GLSL 4.50 keywords and reserved words (spec section 3.6).
GLSL_KEYWORDS = frozenset(
    """
    attribute const uniform varying buffer shared coherent volatile restrict readonly
    writeonly atomic_uint layout centroid flat smooth noperspective patch sample break
    continue do for while switch case default if else subroutine in out inout float double
    int void bool true false invariant precise discard return mat2 mat3 mat4 dmat2 dmat3
    dmat4 mat2x2 mat2x3 mat2x4 dmat2x2 dmat2x3 dmat2x4 mat3x2 mat3x3 mat3x4 dmat3x2 dmat3x3
    dmat3x4 mat4x2 mat4x3 mat4x4 dmat4x2 dmat4x3 dmat4x4 vec2 vec3 vec4 ivec2 ivec3 ivec4
    bvec2 bvec3 bvec4 dvec2 dvec3 dvec4 uint uvec2 uvec3 uvec4 lowp mediump highp precision
    sampler1D sampler2D sampler3D samplerCube sampler1DShadow sampler2DShadow
    samplerCubeShadow sampler1DArray sampler2DArray sampler1DArrayShadow
    sampler2DArrayShadow isampler1D isampler2D isampler3D isamplerCube isampler1DArray
    isampler2DArray usampler1D usampler2D usampler3D usamplerCube usampler1DArray
    usampler2DArray sampler2DRect sampler2DRectShadow isampler2DRect usampler2DRect
    samplerBuffer isamplerBuffer usamplerBuffer samplerCubeArray samplerCubeArrayShadow
    isamplerCubeArray usamplerCubeArray sampler2DMS isampler2DMS usampler2DMS
    sampler2DMSArray isampler2DMSArray usampler2DMSArray image1D iimage1D uimage1D image2D
    iimage2D uimage2D image3D iimage3D uimage3D image2DRect iimage2DRect uimage2DRect
    imageCube iimageCube uimageCube imageBuffer iimageBuffer uimageBuffer image1DArray
    iimage1DArray uimage1DArray image2DArray iimage2DArray uimage2DArray imageCubeArray
    iimageCubeArray uimageCubeArray image2DMS iimage2DMS uimage2DMS image2DMSArray
    iimage2DMSArray uimage2DMSArray struct texture1D texture2D texture3D textureCube
    texture2DArray sampler samplerShadow
    common partition active asm class union enum typedef template this resource goto inline
    noinline public static extern external interface long short half fixed unsigned
    superp input output hvec2 hvec3 hvec4 fvec2 fvec3 fvec4 sampler3DRect filter sizeof
    cast namespace using
    """.split()
)

_IDENTIFIER = re.compile(r"[A-Za-z_]\w*|[{}()]")
# Comments, preprocessor lines and the $placeholders of string.Template declare nothing.
_NOT_DECLARATIONS = re.compile(r"//[^\n]*|/\*.*?\*/|^\s*#[^\n]*|\$\w+", re.S | re.M)


def _declared_names(glsl: str) -> set[str]:
    """Global names a template declares: functions, globals, blocks and block members.

    naga puts the members of a uniform block in global scope even when the block has an
    instance name, so those are taken too; struct members and locals are not.
    """
    names: set[str] = set()
    braces = parens = 0
    in_uniform_block = False
    recent: list[str] = []  # the identifiers since the last brace or parenthesis
    for token in _IDENTIFIER.findall(_NOT_DECLARATIONS.sub(" ", glsl)):
        if token in "{}()":
            if token == "{" and braces == 0 and "uniform" in recent:
                in_uniform_block = True
            braces += {"{": 1, "}": -1}.get(token, 0)
            parens += {"(": 1, ")": -1}.get(token, 0)
            if braces == 0:
                in_uniform_block = False
            recent = []
        else:
            recent.append(token)
            if parens == 0 and (braces == 0 or (braces == 1 and in_uniform_block)):
                names.add(token)
    return names - GLSL_KEYWORDS


@cache
def template_declared_names() -> frozenset[str]:
    names: set[str] = set()
    for name in TEMPLATE_NAMES:
        names |= _declared_names(template_text(name))
    return frozenset(names - {"MainShader"})


def reserved_reason(name: str) -> str | None:
    """Why `name` cannot be a property or function name, or None when it can."""
    if name in GLSL_KEYWORDS:
        return f"'{name}' is a GLSL keyword"
    if name.startswith("gl_"):
        return f"'{name}' starts with 'gl_', reserved by GLSL"
    if "__" in name:
        return f"'{name}' contains '__', reserved by GLSL"
    if name.startswith("wgshlb_"):
        return f"'{name}' starts with 'wgshlb_', reserved for the generated code"
    if name in template_declared_names():
        return f"'{name}' is declared by the shader template"
    return None
