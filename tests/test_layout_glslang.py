"""wgshlb's Python block layouts (std140, std430, scalar) against glslang's SPIR-V.

Each .shlb property list is laid out by `layout_block` and declared as a GLSL block that
glslang compiles; every member's offset, array stride and matrix stride must match the
decorations glslang emits. A trailing `float` sentinel member shows where glslang thinks
the last member ends. For std140, the block as wgshlb declares it for naga (bool as uint,
mat2 as vec4 columns, see `MemberLayout.glsl_type`) is compiled too and must put every
member at the same offset.

Run with `-s` to see how many property lists and members were checked.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterator, Sequence

import pytest
from glslang_oracle import GlslangMember, Member, glslang_layouts, missing_tools
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wgshlb.diagnostics import SourceFile
from wgshlb.language.library import parse_source
from wgshlb.language.model import Property
from wgshlb.language.types import TYPES
from wgshlb.layout.block import RULES, BlockLayout, MemberLayout, layout_block

SHLB_TYPES = (
    "float", "int", "uint", "bool",
    "vec2", "vec3", "vec4", "ivec2", "ivec3", "ivec4", "uvec2", "uvec3", "uvec4",
    "color", "mat2", "mat3", "mat4",
)  # fmt: skip
USER_GLSL = {"color": "vec4"}  # the GLSL type a .shlb type is to the shader author
SENTINEL = "sentinel_end"
LISTS_PER_EXAMPLE = 50
EXAMPLES = 45
MIN_LISTS_PER_RULE = 2000
_DECLARED = re.compile(r"(\w+)(?:\[(\d+)\])?")

# A property list: (shlb type, array length or 0) per property p0, p1, ...
PropertyList = Sequence[tuple[str, int]]


@pytest.fixture
def glslang() -> None:
    """Skip, saying why, where glslangValidator or spirv-dis is not installed."""
    reason = missing_tools()
    if reason is not None:
        print(f"\nskipping glslang layout test: {reason}")
        pytest.skip(reason)


def test_every_property_type_is_covered() -> None:
    assert set(SHLB_TYPES) == set(TYPES), "update SHLB_TYPES to the types .shlb supports"


def shlb_source(lists: Sequence[PropertyList]) -> str:
    """One .shlb file with shader `S{i}` declaring the i-th property list."""
    shaders = []
    for index, props in enumerate(lists):
        lines = [
            f"    {shlb_type} p{position}" + (f"[{length}]" if length else "")
            for position, (shlb_type, length) in enumerate(props)
        ]
        body = "\n".join(lines)
        shaders.append(
            f"Shader S{index} {{\n  Property {{\n{body}\n  }}\n"
            "  Method { color MainShader() { return vec4(1.0); } }\n}\n"
        )
    return "\n".join(shaders)


def parse_properties(lists: Sequence[PropertyList]) -> list[list[Property]]:
    shaders, diagnostics = parse_source(SourceFile("layout_cases.shlb", shlb_source(lists)))
    assert not diagnostics, [str(d) for d in diagnostics]
    assert len(shaders) == len(lists)
    return [list(shader.properties) for shader in shaders]


def user_members(props: PropertyList) -> list[Member]:
    """The block in user-facing GLSL types (bool, mat2, color as vec4), plus the sentinel."""
    members: list[Member] = [
        (USER_GLSL.get(shlb_type, shlb_type), f"p{position}", length)
        for position, (shlb_type, length) in enumerate(props)
    ]
    return [*members, ("float", SENTINEL, 0)]


def declared_members(layout: BlockLayout) -> list[Member]:
    """The block as wgshlb declares it (`glsl_type`), plus the sentinel."""
    members: list[Member] = []
    for member in layout.members:
        match = _DECLARED.fullmatch(member.glsl_type)
        assert match, f"unexpected glsl_type '{member.glsl_type}'"
        members.append((match[1], member.name, int(match[2] or 0)))
    return [*members, ("float", SENTINEL, 0)]


def _end(layout: BlockLayout) -> int:
    last = layout.members[-1]
    return last.offset + last.size


def _round_up(value: int, multiple: int) -> int:
    return (value + multiple - 1) // multiple * multiple


def _describe(member: MemberLayout) -> str:
    return f"{member.name}: {member.type.shlb}"


def layout_mismatches(layout: BlockLayout, glslang: dict[str, GlslangMember]) -> Iterator[str]:
    """How `layout` differs from glslang's user-facing block (expected = glslang)."""
    for member in layout.members:
        expected = glslang[member.name]
        actual = GlslangMember(member.offset, member.array_stride, member.matrix_stride)
        if actual != expected:
            yield f"{_describe(member)}: glslang {expected}, wgshlb {actual}"
    if _end(layout) != glslang[SENTINEL].offset:
        yield (f"end of last member: glslang puts the next float at {glslang[SENTINEL].offset},"
               f" wgshlb ends it at {_end(layout)}")
    if layout.size != _round_up(_end(layout), 16):
        yield f"size {layout.size} is not the end {_end(layout)} rounded up to 16"


def declared_mismatches(layout: BlockLayout, glslang: dict[str, GlslangMember]) -> Iterator[str]:
    """How glslang lays out wgshlb's declared block differently from `layout`."""
    for member in layout.members:
        expected = glslang[member.name]
        # mat2 is declared as an array of vec4 columns: the column stride is its array stride.
        as_columns = member.type.element.is_matrix and member.glsl_type.startswith("vec")
        stride = member.matrix_stride if as_columns else member.array_stride
        if (member.offset, stride) != (expected.offset, expected.array_stride):
            yield (f"{_describe(member)} declared as {member.glsl_type}: glslang offset "
                   f"{expected.offset} stride {expected.array_stride}, wgshlb offset "
                   f"{member.offset} stride {stride}")
    if _end(layout) != glslang[SENTINEL].offset:
        yield (f"declared block ends at {glslang[SENTINEL].offset} for glslang, at "
               f"{_end(layout)} for wgshlb")


def check_lists(lists: Sequence[PropertyList], stats: Counter[str]) -> None:
    """Lay out every list under every rule and compare all of them to one glslang compile."""
    properties = parse_properties(lists)
    blocks: list[tuple[Sequence[Member], str]] = []
    checks: list[tuple[str, BlockLayout, PropertyList, str]] = []  # kind, layout, list, rules
    for props, parsed in zip(lists, properties, strict=True):
        for rules in RULES:
            layout = layout_block(parsed, rules)
            user = user_members(props)
            blocks.append((user, rules))
            checks.append(("user", layout, props, rules))
            declared = declared_members(layout)
            if declared != user:
                blocks.append((declared, rules))
                checks.append(("declared", layout, props, rules))
    failures: list[str] = []
    for (kind, layout, props, rules), glslang in zip(
        checks, glslang_layouts(blocks), strict=True
    ):
        compare = layout_mismatches if kind == "user" else declared_mismatches
        problems = list(compare(layout, glslang))
        if problems:
            failures.append(f"{rules} {kind} block {list(props)}:\n    " + "\n    ".join(problems))
        stats[f"{rules} {kind} blocks"] += 1
        if kind == "user":
            stats[f"{rules} lists"] += 1
            stats[f"{rules} members"] += len(props)
    stats["glslang compiles"] += 1
    assert not failures, "wgshlb layout differs from glslang:\n" + "\n".join(failures)


def report(title: str, stats: Counter[str]) -> None:
    print(f"\n{title}:")
    for key in sorted(stats):
        print(f"  {key}: {stats[key]}")


def test_every_type_scalar_and_array_matches_glslang(glslang: None) -> None:
    props: list[tuple[str, int]] = []
    for shlb_type in SHLB_TYPES:
        # A float after each member shows where glslang lets the next member start.
        props += [(shlb_type, 0), ("float", 0), (shlb_type, 3), ("float", 0)]
    # Mixed orders too: every type after a lone float, after a vec3 and after an array.
    for shlb_type in SHLB_TYPES:
        props += [("vec3", 0), (shlb_type, 2), ("float", 1), (shlb_type, 0), ("bool", 0)]
    stats: Counter[str] = Counter()
    check_lists([props, list(reversed(props))], stats)
    report("glslang layout, every type", stats)


# One draw per property: a type, as an array of 1..5 half of the time (shrinks to `float`).
PROPERTY_CHOICES = [(t, 0) for t in SHLB_TYPES] * 5 + [
    (t, length) for t in SHLB_TYPES for length in range(1, 6)
]


@st.composite
def property_lists(draw: st.DrawFn) -> list[tuple[str, int]]:
    count = draw(st.integers(1, 40))
    member = st.sampled_from(PROPERTY_CHOICES)
    return draw(st.lists(member, min_size=count, max_size=count))


def test_random_property_lists_match_glslang(glslang: None) -> None:
    stats: Counter[str] = Counter()

    @settings(
        max_examples=EXAMPLES,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(st.lists(property_lists(), min_size=LISTS_PER_EXAMPLE, max_size=LISTS_PER_EXAMPLE))
    def check_batch(lists: list[list[tuple[str, int]]]) -> None:
        check_lists(lists, stats)

    check_batch()
    report("glslang layout, random property lists", stats)
    for rules in RULES:
        assert stats[f"{rules} lists"] >= MIN_LISTS_PER_RULE, stats
