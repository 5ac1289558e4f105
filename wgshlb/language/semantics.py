"""Semantic checks turning parsed declarations into Shader models."""

from __future__ import annotations

import re

from wgshlb.diagnostics import Diagnostic, SourceFile, at
from wgshlb.language.expressions import EvaluationError, Value, evaluate
from wgshlb.language.method_code import Return, function_reads, signature_type
from wgshlb.language.model import (
    Bound,
    Expr,
    Function,
    Number,
    Property,
    Range,
    Reference,
    Shader,
    Text,
    TextureProperty,
    references,
)
from wgshlb.language.parser import PropertyDecl, ShaderDecl
from wgshlb.language.reserved import reserved_reason
from wgshlb.language.rules import NO_TARGET, LanguageRules
from wgshlb.language.types import (
    SAMPLING_FUNCTIONS,
    TEXTURE_TYPES,
    TYPES,
    PropertyType,
    TextureType,
    ValueType,
)
from wgshlb.language.values import ValueRuleError, coerce, float_number, outside

# Types a method signature may use besides the property types.
_SIGNATURE_TYPES = frozenset(
    {"void", "double", "bvec2", "bvec3", "bvec4", "dvec2", "dvec3", "dvec4"}
    | {f"mat{c}x{r}" for c in (2, 3, 4) for r in (2, 3, 4)}
    | {f"dmat{c}x{r}" for c in (2, 3, 4) for r in (2, 3, 4)}
    | {"dmat2", "dmat3", "dmat4"}
    | set(TYPES)
)
_PARAMETER_QUALIFIERS = frozenset({"in", "out", "inout", "const"})
# A std140 array element takes 16 bytes at least, and no target takes a block over 64 KiB.
# The block's size itself is the target's limit, checked by the target (glsl/targets.py).
MAX_ARRAY_LENGTH = 4096
_COLOR = PropertyType(TYPES["color"])
_WHITE = (1.0, 1.0, 1.0, 1.0)
# `material.NAME`, and what comes before it on the line: a sampling call's `texture(`.
_MATERIAL_MEMBER = re.compile(r"\bmaterial\s*\.\s*(\w+)")
_SAMPLING_CALL = re.compile(r"\b(\w+)\s*\(\s*$")


def _default_value(value_type: ValueType) -> tuple[float, ...]:
    """What an omitted default is: 0, identity for matrices, opaque white for color."""
    if value_type.name == "color":
        return (1.0, 1.0, 1.0, 1.0)
    if value_type.is_matrix:
        n = value_type.rows
        return tuple(1.0 if c == r else 0.0 for c in range(n) for r in range(n))
    zero = 0.0 if value_type.scalar == "float" else 0
    return (zero,) * value_type.components


def _value_kind(prop_type: PropertyType) -> str:
    """The expression kind of a property's value: int and uint are both `int`."""
    scalar = prop_type.element.scalar
    return scalar if scalar in ("float", "bool") else "int"


class _AlreadyReported(EvaluationError):
    """A reference to a property whose own error was reported: nothing more to say."""

    def __init__(self) -> None:
        super().__init__(0, "")


class _ShaderChecker:
    def __init__(self, source: SourceFile, decl: ShaderDecl, rules: LanguageRules) -> None:
        self.source = source
        self.decl = decl
        self.rules = rules
        self.diagnostics: list[Diagnostic] = []
        self.types: dict[str, PropertyType] = {}
        self.texture_types: dict[str, TextureType] = {}
        self.decls: dict[str, PropertyDecl] = {}
        self.values: dict[str, Value | None] = {}  # None: the default has errors
        self.failed: set[str] = set()
        self.graph: dict[str, tuple[str, ...]] = {}  # property -> the properties it names

    def error(self, offset: int, message: str) -> None:
        self.diagnostics.append(at(self.source, offset, message))

    def report(self, error: EvaluationError) -> None:
        if not isinstance(error, _AlreadyReported):
            self.error(error.offset, error.message)

    def dependency_order(self) -> list[str]:
        """Property names, each after the properties its default and bounds name (Kahn's
        algorithm: no recursion, however long the chain). Properties in a cycle are
        reported once per cycle and left out, as are those depending on them."""
        graph = self.graph = {
            name: tuple(dict.fromkeys(r.name for e in (decl.initializer or []) + (decl.range or [])
                                      for r in references(e) if r.name in self.decls))
            for name, decl in self.decls.items()
        }
        waiting = {name: len(dependencies) for name, dependencies in graph.items()}
        dependents: dict[str, list[str]] = {name: [] for name in graph}
        for name, dependencies in graph.items():
            for dependency in dependencies:
                dependents[dependency].append(name)
        ready = [name for name in graph if not waiting[name]]
        order: list[str] = []
        while ready:
            name = ready.pop()
            order.append(name)
            for dependent in dependents[name]:
                waiting[dependent] -= 1
                if not waiting[dependent]:
                    ready.append(dependent)
        blocked = [name for name in graph if waiting[name]]
        self.failed.update(blocked)
        reported: set[str] = set()
        for start in blocked:
            path, node = [start], start
            while True:  # follow blocked dependencies until one repeats: a cycle
                node = min(d for d in graph[node] if waiting[d])
                if node in path or node in reported:
                    break
                path.append(node)
            if node in reported:
                reported.update(path)
                continue
            cycle = path[path.index(node):] + [node]
            reported.update(path)
            self.error(self.decls[cycle[0]].name_offset,
                       f"properties depend on each other: {' -> '.join(cycle)}")
        return order

    # --- properties ---

    def declare(self, decl: PropertyDecl) -> None:
        reason = reserved_reason(decl.name, self.rules)
        if reason:
            self.error(decl.name_offset, f"property name {reason}")
        if decl.name in self.decls:
            first = self.source.position(self.decls[decl.name].name_offset)
            self.error(
                decl.name_offset,
                f"duplicate property '{decl.name}' (first declared at {first[0]}:{first[1]})",
            )
            return
        self.decls[decl.name] = decl
        if decl.type_name in TEXTURE_TYPES:
            self.declare_texture(decl)
            return
        element = TYPES.get(decl.type_name)
        if element is None:
            self.failed.add(decl.name)
            self.error(
                decl.type_offset,
                f"unknown type '{decl.type_name}'; property types are "
                f"{', '.join([*TYPES, *TEXTURE_TYPES])}",
            )
            return
        length = 0
        if decl.array_length is not None:
            if decl.array_length < 1:
                self.failed.add(decl.name)
                self.error(decl.array_offset, "an array needs at least one element")
                return
            if decl.array_length > MAX_ARRAY_LENGTH:
                self.failed.add(decl.name)
                self.error(decl.array_offset, f"an array in a uniform block holds at most "
                                              f"{MAX_ARRAY_LENGTH} elements")
                return
            length = decl.array_length
        self.types[decl.name] = PropertyType(element, length)

    def declare_texture(self, decl: PropertyDecl) -> None:
        texture_type = TEXTURE_TYPES[decl.type_name]
        if decl.array_length is not None:
            self.failed.add(decl.name)
            self.error(decl.array_offset, f"a {texture_type.name} property cannot be an array")
        if decl.range is not None:
            self.failed.add(decl.name)
            self.error(decl.range_offset, f"{texture_type.name} '{decl.name}' takes no range")
        self.texture_types[decl.name] = texture_type

    def resolve(self, name: str, ref: Reference) -> Value:
        """The default of property `name`, for another property's expression."""
        if name not in self.decls:
            raise EvaluationError(ref.offset, f"unknown property '{name}'")
        if name in self.texture_types:
            raise EvaluationError(ref.offset, f"'{name}' is a texture: it has no value "
                                              "to use in an expression")
        if name in self.failed or name not in self.types:
            raise _AlreadyReported()
        value = self.evaluate_default(name)
        if value is None:
            raise _AlreadyReported()
        return value

    def _evaluate(self, expr: Expr) -> Value:
        return evaluate(expr, lambda ref: self.resolve(ref.name, ref))

    def evaluate_default(self, name: str) -> Value | None:
        if name in self.values:
            return self.values[name]
        decl, prop_type = self.decls[name], self.types[name]
        value: Value | None
        try:
            if decl.initializer is None:
                value = Value(_default_value(prop_type.element) * max(prop_type.array_length, 1),
                              _value_kind(prop_type))
            else:
                parts = [self._evaluate(e) for e in decl.initializer]
                value = self.shape_default(decl, prop_type, parts)
        except EvaluationError as error:
            self.report(error)
            value = None
        if value is None:
            self.failed.add(name)
        self.values[name] = value
        return value

    def shape_default(
        self, decl: PropertyDecl, prop_type: PropertyType, parts: list[Value]
    ) -> Value | None:
        """Fit an initializer's values to the property's type, or report why not."""
        # true/false stay booleans, so that a number property refuses them.
        components = [bool(c) if p.kind == "bool" else c for p in parts for c in p.components]
        offset = decl.initializer_offset
        if not parts:
            self.error(offset, f"empty default for {prop_type.shlb} '{decl.name}'")
            return None
        try:
            return Value(coerce(prop_type, components), _value_kind(prop_type))
        except ValueRuleError as error:
            self.error(offset, f"default of '{decl.name}': {error}")
            return None

    def bound(self, expr: Expr) -> Bound | None:
        try:
            value = self._evaluate(expr)
        except EvaluationError as error:
            self.report(error)
            return None
        if not value.is_scalar or value.kind == "bool":
            self.error(expr.offset, "a range bound must be a single number")
            return None
        try:
            return Bound(float_number(value.components[0]), expr)
        except ValueRuleError as error:
            self.error(expr.offset, f"a range bound: {error}")
            return None

    def property_range(self, decl: PropertyDecl, prop_type: PropertyType) -> Range | None:
        element = prop_type.element
        if decl.range is None:
            if element.name == "color":
                zero, one = Number(0.0, "0", decl.name_offset), Number(1.0, "1", decl.name_offset)
                return Range(Bound(0.0, zero), Bound(1.0, one), implicit=True)
            return None
        if element.scalar == "bool":
            self.error(decl.range_offset, f"bool '{decl.name}' takes no range")
            return None
        exprs = decl.range
        if len(exprs) == 1:  # `(max)`: from zero to max
            exprs = [Number(0, "0", decl.range_offset), exprs[0]]
        low, high = (self.bound(e) for e in exprs)
        if low is None or high is None:
            return None
        if low.value > high.value:
            self.error(
                decl.range_offset,
                f"range of '{decl.name}' has min {low.value:g} > max {high.value:g}",
            )
            return None
        return Range(low, high)

    def check_in_range(self, decl: PropertyDecl, value: Value, prop_range: Range) -> bool:
        low, high = prop_range.min.value, prop_range.max.value
        refused = outside(value.components, low, high)
        if refused:
            where = decl.initializer_offset if decl.initializer is not None else decl.name_offset
            self.error(
                where,
                f"default of '{decl.name}' ({refused[0]:g}) is outside its range "
                f"{low:g}..{high:g}",
            )
            return False
        return True

    def build_property(self, decl: PropertyDecl) -> Property | None:
        if decl.name in self.failed or decl.name not in self.types:
            return None
        value = self.evaluate_default(decl.name)
        prop_type = self.types[decl.name]
        prop_range = self.property_range(decl, prop_type)
        if value is None:
            return None
        if prop_range is not None and not self.check_in_range(decl, value, prop_range):
            return None
        return Property(
            name=decl.name,
            type=prop_type,
            default=value.components,
            default_exprs=tuple(decl.initializer) if decl.initializer is not None else None,
            range=prop_range,
            offset=decl.type_offset,
            name_offset=decl.name_offset,
        )

    def build_texture(self, decl: PropertyDecl) -> TextureProperty | None:
        """A texture property: its default is one image file (a string) or a color."""
        if decl.name in self.failed or decl.name not in self.texture_types:
            return None
        texture_type = self.texture_types[decl.name]
        file, color = None, _WHITE
        exprs = decl.initializer
        texts = [e for e in exprs or () if isinstance(e, Text)]
        if exprs is None:
            pass
        elif not exprs:
            self.error(decl.initializer_offset, f"empty default for {texture_type.name} "
                                                f"'{decl.name}'")
            return None
        elif texts:
            if len(exprs) != 1:
                self.error(decl.initializer_offset, f"the default of '{decl.name}' is one "
                                                    "image file, or a color")
                return None
            file = texts[0].value
            if not file.strip():
                self.error(texts[0].offset, "an empty image file name")
                return None
        else:
            color = self.texture_color(decl, exprs)
            if color is None:
                return None
        return TextureProperty(decl.name, texture_type, file, color,
                               tuple(exprs) if exprs is not None else None, decl.type_offset,
                               decl.name_offset)

    def texture_color(self, decl: PropertyDecl, exprs: list[Expr]) -> tuple[float, ...] | None:
        """The solid color of `{rgba(...)}`: a color value, each component within 0..1
        (the 8-bit texel it becomes)."""
        try:
            parts = [self._evaluate(e) for e in exprs]
        except EvaluationError as error:
            self.report(error)
            return None
        components = [bool(c) if p.kind == "bool" else c for p in parts for c in p.components]
        try:
            color = coerce(_COLOR, components)
        except ValueRuleError as error:
            self.error(decl.initializer_offset, f"default of '{decl.name}': {error}")
            return None
        refused = outside(color, 0.0, 1.0)
        if refused:
            self.error(decl.initializer_offset, f"the color of texture '{decl.name}' "
                                                f"({refused[0]:g}) is outside 0..1")
            return None
        return tuple(float(c) for c in color)

    # --- functions ---

    def check_texture_uses(self, function: Function) -> None:
        """A texture property in method code can only be sampled: the first argument of
        texture(), textureLod()... (the assembler turns it into a sampler2D there)."""
        text = self.source.text
        body = text[function.body_offset:function.end]
        for match in _MATERIAL_MEMBER.finditer(body):
            if match[1] not in self.texture_types:
                continue
            start = function.body_offset + match.start()
            line_start = text.rfind("\n", 0, start) + 1
            call = _SAMPLING_CALL.search(text, line_start, start)
            if call is None or call[1] not in SAMPLING_FUNCTIONS:
                self.error(start, f"texture '{match[1]}' can only be sampled: pass it as the "
                                  "first argument of texture(), textureLod(), textureSize() "
                                  "or another sampling function")

    def check_type_name(self, name: str, offset: int, what: str) -> None:
        if name not in _SIGNATURE_TYPES:
            self.error(offset, f"unknown {what} type '{name}'")

    def check_function(self, function: Function, seen: dict[str, Function]) -> None:
        reason = reserved_reason(function.name, self.rules)
        if reason:
            self.error(function.name_offset, f"function name {reason}")
        if function.name in seen:
            line, col = self.source.position(seen[function.name].name_offset)
            self.error(
                function.name_offset,
                f"duplicate function '{function.name}' (first defined at {line}:{col})",
            )
        else:
            seen[function.name] = function
        if function.name in self.decls:
            self.error(
                function.name_offset,
                f"function '{function.name}' has the name of a property of this shader",
            )
        self.check_type_name(function.return_type, function.return_type_offset, "return")
        for param in function.parameters:
            if not param.name:
                self.error(param.type_offset, "a parameter needs a type and a name")
                continue
            for qualifier in param.qualifiers:
                if qualifier not in _PARAMETER_QUALIFIERS:
                    self.error(param.type_offset, f"unknown parameter qualifier '{qualifier}'")
            self.check_type_name(param.type_name, param.type_offset, "parameter")
            if param.type_name == "void":
                self.error(param.type_offset, "a parameter cannot be void")

    def check_main_shader(self) -> None:
        mains = [f for f in self.decl.functions if f.name == "MainShader"]
        if not mains:
            self.error(
                self.decl.name_offset,
                f"shader '{self.decl.name}' has no 'color MainShader()' in its Method blocks",
            )
            return
        main = mains[0]
        if main.return_type != "color":
            self.error(
                main.return_type_offset,
                f"MainShader must return color, not {main.return_type}",
            )
        if main.parameters:
            self.error(main.parameters[0].type_offset, "MainShader takes no parameters")

    def run(self) -> Shader | None:
        for decl in self.decl.properties:
            self.declare(decl)
        order = self.dependency_order()
        for name in order:  # so no default is evaluated by recursion
            if name in self.types:
                self.evaluate_default(name)
        properties = tuple(p for p in (self.build_property(d) for d in self.decl.properties) if p)
        textures = tuple(t for t in (self.build_texture(d) for d in self.decl.properties) if t)
        seen: dict[str, Function] = {}
        for function in self.decl.functions:
            self.check_function(function, seen)
            self.check_texture_uses(function)
        read_types = {name: t.glsl for name, t in self.types.items()}
        read_types.update((name, t.name) for name, t in self.texture_types.items())
        self.diagnostics += method_code_problems(self.source, tuple(self.decl.functions),
                                                 read_types)
        self.check_main_shader()
        if self.diagnostics:
            return None
        return Shader(
            self.decl.name, self.source, self.decl.offset, self.decl.name_offset, properties,
            tuple(self.decl.functions),
            tuple((name, self.graph[name]) for name in order if name in self.types),
            textures,
        )


def _return_problem(function: Function, returned: Return) -> str | None:
    """Why a return's value does not fit its function's return type (None: it fits, or
    its type cannot be told; the compiler decides then)."""
    expected, declared = signature_type(function.return_type), function.return_type
    if expected != declared:
        declared += f" ({expected})"
    if returned.type is None or returned.type == expected:
        return None
    if returned.type == "void":
        return f"this return has no value, but '{function.name}' returns {declared}"
    if expected == "void":
        return f"this return gives a {returned.type}, but '{function.name}' returns void"
    why = ("GLSL does not convert int to float in a return; "
           if returned.type in ("int", "uint") and expected == "float" else "")
    return (f"the value returned is {returned.type}, but '{function.name}' returns "
            f"{declared}: {why}convert it, as {expected}(...) does")


def method_code_problems(source: SourceFile, functions: tuple[Function, ...],
                         properties: dict[str, str]) -> list[Diagnostic]:
    """Method code's errors every backend would otherwise see differently: a property read
    without `material.` (naga's per-material module resolves a block member globally and
    draws it, the batched array and GL do not: so it is an error everywhere), and a
    return whose value's type differs from the function's."""
    problems = []
    for function, code in function_reads(source, functions, properties):
        problems += [at(source, use.offset, f"'{use.text}' is a property: read it as "
                                            f"material.{use.text}") for use in code.bare_uses]
        for returned in code.returns:
            problem = _return_problem(function, returned)
            if problem:
                problems.append(at(source, returned.offset, problem))
    return problems


def check_shader(source: SourceFile, decl: ShaderDecl, rules: LanguageRules = NO_TARGET,
                 ) -> tuple[Shader | None, list[Diagnostic]]:
    """The checked Shader of one declaration (None if it has errors) and every error.
    `rules` names what the target's templates declare (see language/rules.py)."""
    checker = _ShaderChecker(source, decl, rules)
    shader = checker.run()
    # One report per position: a failed property is named by each expression using it.
    unique = list({(d.line, d.col, d.message): d for d in checker.diagnostics}.values())
    return shader, sorted(unique, key=lambda d: (d.line, d.col))
