"""Names a .shlb author may not give to a property or function."""

from __future__ import annotations

from pathlib import Path

from wgshlb.language.rules import NO_TARGET, LanguageRules

_KEYWORDS_FILE = Path(__file__).with_name("glsl_keywords.txt")
GLSL_KEYWORDS = frozenset(
    word
    for line in _KEYWORDS_FILE.read_text().splitlines()
    if not line.startswith("#")
    for word in line.split()
)


def reserved_reason(name: str, rules: LanguageRules = NO_TARGET) -> str | None:
    """Why `name` cannot be a property or function name under `rules`, or None."""
    if name in GLSL_KEYWORDS:
        return f"'{name}' is a GLSL keyword"
    if name.startswith("gl_"):
        return f"'{name}' starts with 'gl_', reserved by GLSL"
    if "__" in name:
        return f"'{name}' contains '__', reserved by GLSL"
    if name.startswith("wgshlb_"):
        return f"'{name}' starts with 'wgshlb_', reserved for the generated code"
    if name in rules.reserved_names:
        return f"'{name}' is declared by {rules.reserved_by}"
    return None
