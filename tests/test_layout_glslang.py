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
from glslang_oracle import (
    GlslangMember,
    Member,
    compile_count,
    glslang_layouts,
    missing_tools,
)
from hypothesis import Phase, given, settings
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
EXAMPLES = 50
MIN_DISTINCT_LISTS = 2000  # each checked under every rule
_DECLARED = re.compile(r"(\w+)(?:\[(\d+)\])?")

# A property list: (shlb type, array length or 0) per property p0, p1, ...
PropertyList = Sequence[tuple[str, int]]


@pytest.fixture
def glslang_tools() -> None:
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


_PARSED: dict[tuple[tuple[str, int], ...], list[Property]] = {}


def parse_properties(lists: Sequence[PropertyList]) -> list[list[Property]]:
    """wgshlb's parsed properties of each list.

    The lists not seen before are parsed together, as the shaders of one file; results are
    cached, so `minimize` re-parses only the lists it makes.
    """
    keys = [tuple(props) for props in lists]
    new = list(dict.fromkeys(key for key in keys if key not in _PARSED))
    if new:
        shaders, diagnostics = parse_source(SourceFile("layout_cases.shlb", shlb_source(new)))
        assert not diagnostics, [str(d) for d in diagnostics]
        assert len(shaders) == len(new)
        for key, shader in zip(new, shaders, strict=True):
            _PARSED[key] = list(shader.properties)
    return [_PARSED[key] for key in keys]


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


Check = tuple[str, BlockLayout, list[Member]]  # kind ("user", "declared"), layout, block


def checks_for(props: PropertyList, parsed: list[Property], rules: str) -> list[Check]:
    """The glslang blocks to compare one list's layout under `rules` with."""
    layout = layout_block(parsed, rules)
    user = user_members(props)
    declared = declared_members(layout)
    checks: list[Check] = [("user", layout, user)]
    if declared != user:
        checks.append(("declared", layout, declared))
    return checks


def mismatches(kind: str, layout: BlockLayout, glslang: dict[str, GlslangMember]) -> list[str]:
    compare = layout_mismatches if kind == "user" else declared_mismatches
    return list(compare(layout, glslang))


def list_mismatches(props: PropertyList, rules: str) -> list[str]:
    """Every difference from glslang of one list laid out under `rules`."""
    checks = checks_for(props, parse_properties([props])[0], rules)
    results = glslang_layouts([(block, rules) for _, _, block in checks])
    return [
        problem
        for (kind, layout, _), glslang in zip(checks, results, strict=True)
        for problem in mismatches(kind, layout, glslang)
    ]


def simpler_lists(props: PropertyList) -> Iterator[list[tuple[str, int]]]:
    """Lists one step simpler: a property fewer, not an array, shorter, or a float."""
    current = list(props)
    if len(current) > 1:
        for index in range(len(current)):
            yield current[:index] + current[index + 1:]
    for index, (shlb_type, length) in enumerate(current):
        options = [(shlb_type, 0)] if length else []
        options += [(shlb_type, 1)] if length > 1 else []
        options += [("float", length)] if shlb_type != "float" else []
        for option in options:
            yield [*current[:index], option, *current[index + 1:]]


def minimize(props: PropertyList, rules: str, budget: int = 2000) -> list[tuple[str, int]]:
    """A greedily smallest list still laid out differently from glslang under `rules`."""
    current = list(props)
    improved = True
    while improved and budget > 0:
        improved = False
        for candidate in simpler_lists(current):
            budget -= 1
            if list_mismatches(candidate, rules):
                current, improved = candidate, True
                break
            if budget <= 0:
                break
    return current


def check_lists(lists: Sequence[PropertyList], stats: Counter[str]) -> None:
    """Lay out every list under every rule and compare all of them to one glslang compile.

    On a difference, the failure names the smallest failing list `minimize` finds.
    """
    properties = parse_properties(lists)
    checks: list[tuple[PropertyList, str, Check]] = [
        (props, rules, check)
        for props, parsed in zip(lists, properties, strict=True)
        for rules in RULES
        for check in checks_for(props, parsed, rules)
    ]
    results = glslang_layouts([(block, rules) for _, rules, (_, _, block) in checks])
    failures: list[tuple[PropertyList, str, str, list[str]]] = []
    for (props, rules, (kind, layout, _)), glslang in zip(checks, results, strict=True):
        problems = mismatches(kind, layout, glslang)
        if problems:
            failures.append((props, rules, kind, problems))
        stats[f"{rules} {kind} blocks"] += 1
        if kind == "user":
            stats[f"{rules} lists"] += 1
            stats[f"{rules} members"] += len(props)
    if failures:
        props, rules, _, _ = failures[0]
        smallest = minimize(props, rules)
        lines = [
            f"wgshlb layout differs from glslang in {len(failures)} block(s).",
            f"Smallest failing {rules} list found: {smallest}",
            *(f"    {problem}" for problem in list_mismatches(smallest, rules)),
            "First failures as generated:",
        ]
        for props, rules, kind, problems in failures[:3]:
            lines.append(f"  {rules} {kind} block of {list(props)}:")
            lines += [f"    {problem}" for problem in problems]
        pytest.fail("\n".join(lines), pytrace=False)


def report(title: str, stats: Counter[str]) -> None:
    print(f"\n{title}:")
    for key in sorted(stats):
        print(f"  {key}: {stats[key]}")


def test_every_type_scalar_and_array_matches_glslang(glslang_tools: None) -> None:
    props: list[tuple[str, int]] = []
    for shlb_type in SHLB_TYPES:
        # A float after each member shows where glslang lets the next member start.
        props += [(shlb_type, 0), ("float", 0), (shlb_type, 3), ("float", 0)]
    # Mixed orders too: every type after a lone float, after a vec3 and after an array.
    for shlb_type in SHLB_TYPES:
        props += [("vec3", 0), (shlb_type, 2), ("float", 1), (shlb_type, 0), ("bool", 0)]
    stats: Counter[str] = Counter()
    compiles = compile_count()
    check_lists([props, list(reversed(props))], stats)
    stats["glslang compiles"] = compile_count() - compiles
    report("glslang layout, every type", stats)


# One draw per property: a type, as an array of 1..5 half of the time (shrinks to `float`).
PROPERTY_CHOICES = [(t, 0) for t in SHLB_TYPES] * 5 + [
    (t, length) for t in SHLB_TYPES for length in range(1, 6)
]


@st.composite
def property_lists(draw: st.DrawFn) -> list[tuple[str, int]]:
    # Uniform lengths: st.integers favours small and boundary values, so lists repeat.
    count = draw(st.sampled_from(range(1, 41)))
    member = st.sampled_from(PROPERTY_CHOICES)
    return draw(st.lists(member, min_size=count, max_size=count))


def test_random_property_lists_match_glslang(glslang_tools: None) -> None:
    stats: Counter[str] = Counter()
    distinct: set[tuple[tuple[str, int], ...]] = set()

    # No shrinking: hypothesis takes minutes to shrink a batch of 50 lists, one compile a
    # step; check_lists minimizes the failing list itself, in about a second.
    @settings(
        max_examples=EXAMPLES,
        deadline=None,
        database=None,
        phases=(Phase.explicit, Phase.generate),
    )
    @given(st.lists(property_lists(), min_size=LISTS_PER_EXAMPLE, max_size=LISTS_PER_EXAMPLE,
                    unique_by=tuple))
    def check_batch(lists: list[list[tuple[str, int]]]) -> None:
        check_lists(lists, stats)
        distinct.update(tuple(props) for props in lists)

    compiles = compile_count()
    check_batch()
    stats["glslang compiles"] = compile_count() - compiles
    stats["distinct lists, each checked under every rule"] = len(distinct)
    report("glslang layout, random property lists", stats)
    assert len(distinct) >= MIN_DISTINCT_LISTS, stats
