"""naga's error text (Rust Debug output with byte spans) turned into user diagnostics."""

from __future__ import annotations

import re
from functools import cache

from wgshlb.diagnostics import Diagnostic, at
from wgshlb.glsl.assemble import AssembledShader
from wgshlb.glsl.targets import VULKAN
from wgshlb.language.method_code import shader_reads
from wgshlb.language.model import Shader

_PARSE_ERROR = re.compile(
    r"Error \{ kind: (?P<kind>.*?), meta: Span \{ start: (?P<start>\d+), end: (?P<end>\d+) \} \}"
)
_INVALID_FUNCTION = re.compile(r"Function \[\d+\] '(?P<name>\w+)' is invalid")
_VALIDATION_REASON = re.compile(r"^\s*= (?P<reason>.+)$", re.M)

_TOKEN_WORDS = {
    "Semicolon": "';'", "Comma": "','", "LeftParen": "'('", "RightParen": "')'",
    "LeftBrace": "'{'", "RightBrace": "'}'", "LeftBracket": "'['", "RightBracket": "']'",
    "Dot": "'.'", "Assign": "'='", "Colon": "':'", "Question": "'?'",
    "Identifier": "a name", "TypeName": "a type", "Return": "'return'",
}

_RETURN_MISMATCH = "does not match the declared return type"
_VALIDATION_MESSAGES = (
    (_RETURN_MISMATCH,
     "a return value does not match the return type of '{name}' (GLSL does not convert "
     "int to float in a return, and every path must return a value)"),
    ("doesn't match the type stored in",
     "a value of the wrong type is assigned in '{name}'"),
    ("doesn't relate to a valid destination for a store",
     "'{name}' writes to something read-only (uniforms such as material and lights "
     "cannot be assigned)"),
)


def _token_words(debug: str) -> str:
    names = re.findall(r"Token\((\w+)", debug) or re.findall(r"(\w+)", debug)
    words = [_TOKEN_WORDS.get(n, n) for n in names]
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " or " + words[-1]


def _parse_message(kind: str, spanned: str) -> str:
    """A sentence for one of naga's GLSL frontend error kinds."""
    if match := re.fullmatch(r'UnknownVariable\("(\w+)"\)', kind):
        return f"unknown variable '{match[1]}'"
    if match := re.fullmatch(r'UnknownType\("(\w+)"\)', kind):
        return f"unknown type '{match[1]}'"
    if match := re.fullmatch(r'UnknownField\("(\w+)"\)', kind):
        return f"unknown field '{match[1]}'"
    if match := re.fullmatch(r"SemanticError\(\"Unknown function '(\w+)'\"\)", kind):
        return (f"no function '{match[1]}' takes these arguments (unknown function, "
                "or wrong number or types of arguments)")
    if match := re.fullmatch(r'SemanticError\("(.*)"\)', kind):
        return match[1].replace('\\"', '"')
    if match := re.fullmatch(r"InvalidToken\((\w+), \[(.*)\]\)", kind):
        found = f"'{spanned}'" if spanned else match[1]
        return f"unexpected {found}, expected {_token_words(match[2])}"
    if kind == "EndOfFile":
        return "unexpected end of code (a brace or parenthesis is not closed?)"
    if match := re.fullmatch(r"(\w+)(?:\((.*)\))?", kind):
        words = re.sub(r"(?<!^)([A-Z])", r" \1", match[1]).lower()
        return f"{words}: {match[2]}" if match[2] else words
    return kind


def _untyped_return(shader: Shader, function_name: str) -> int | None:
    """The offset of the first `return` of a function whose value the checker could not
    type (those it typed fit, or it would have refused them): where naga's return type
    mismatch, which names only the function, is."""
    for function, code in shader_reads(shader):
        if function.name == function_name:
            return next((r.offset for r in code.returns if r.type is None), None)
    return None


def translate(assembled: AssembledShader, error_text: str) -> list[Diagnostic]:
    """Diagnostics at the user's lines for a naga GPUValidationError's text."""
    glsl_bytes = assembled.glsl.encode("utf-8")
    diagnostics = []
    for match in _PARSE_ERROR.finditer(error_text):
        start, end = int(match["start"]), int(match["end"])
        spanned = glsl_bytes[start:end].decode("utf-8", "replace")
        diagnostics.append(assembled.locate(start, _parse_message(match["kind"], spanned)))
    if diagnostics:
        return diagnostics
    invalid = _INVALID_FUNCTION.search(error_text)
    reasons = _VALIDATION_REASON.findall(error_text)
    reason = re.sub(r" ?(Some\()?\[\d+\]\)?", "", reasons[-1]).strip() if reasons else ""
    if invalid:
        name = invalid["name"]
        message = next((m.format(name=name) for key, m in _VALIDATION_MESSAGES
                        if key in error_text), f"'{name}' is invalid: {reason}")
        if _RETURN_MISMATCH in error_text:
            returned = _untyped_return(assembled.shader, name)
            if returned is not None:
                return [at(assembled.shader.source, returned, message)]
        return [assembled.function_diagnostic(name, message)]
    summary = reason or error_text.strip().splitlines()[-1].strip()
    return [at(assembled.shader.source, assembled.shader.offset, f"shader is invalid: {summary}")]


def _split_arguments(text: str) -> list[str]:
    """Top-level comma-separated arguments of a call's text (after its '(')."""
    arguments, depth, current = [], 0, ""
    for char in text:
        if char in "([":
            depth += 1
        elif char in ")]":
            if depth == 0:
                break
            depth -= 1
        if char == "," and depth == 0:
            arguments.append(current)
            current = ""
        else:
            current += char
    arguments.append(current)
    return [a.strip() for a in arguments]


_SIGNATURE = re.compile(r"^\w+\s+(\w+)\s*\(([^)]*)\)\s*\{", re.M)


@cache
def _template_out_parameters() -> dict[str, set[int]]:
    """The template functions with out/inout parameters (lightVector...), by index."""
    outs = {}
    for match in _SIGNATURE.finditer(VULKAN.scope_text):  # naga compiles only that target
        parameters = [p.split() for p in match[2].split(",") if p.strip()]
        indices = {i for i, words in enumerate(parameters) if {"out", "inout"} & set(words)}
        if indices:
            outs[match[1]] = indices
    return outs


def out_argument_hazard(shader: Shader) -> Diagnostic:
    """Where naga's SPIR-V writer aborts: an out/inout argument that is not a plain local.

    naga panics (gfx-rs/wgpu#4540) when a struct member, array element or swizzle is
    passed to an out or inout parameter; the compile runs in a separate process so this
    cannot take the caller down, and this points the user at the call.
    """
    outs = dict(_template_out_parameters())
    for function in shader.functions:
        indices = {i for i, p in enumerate(function.parameters)
                   if {"out", "inout"} & set(p.qualifiers)}
        if indices:
            outs[function.name] = indices
    text = shader.source.text
    for function in shader.functions:
        for call in function.calls(shader.source):
            if call[1] not in outs:
                continue
            arguments = _split_arguments(text[call.end() : function.end])
            for index in outs[call[1]]:
                if index < len(arguments) and re.search(r"[.\[]", arguments[index]):
                    return at(shader.source, call.start(), (
                        f"argument {index + 1} of '{call[1]}' is an out/inout parameter "
                        f"given '{arguments[index]}': naga aborts on a struct member, array "
                        "element or swizzle there (gfx-rs/wgpu#4540); pass a local variable "
                        "and copy it afterwards"))
    return at(shader.source, shader.offset, (
        "the shader compiler (naga) aborted while writing SPIR-V; its known cause is an "
        "out/inout argument that is a struct member, array element or swizzle "
        "(gfx-rs/wgpu#4540)"))
