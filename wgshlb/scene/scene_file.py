"""Scene files in TOML: loading with errors at file:line:col, saving losslessly, and
property values in the form a scene file writes them. The rules for a camera and a light
(`read_camera`, `read_light`) also judge the Session's camera and light edits."""

from __future__ import annotations

import math
import os
import re
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from wgshlb import files
from wgshlb.diagnostics import Diagnostic, DiagnosticError, SourceFile
from wgshlb.language.types import TYPES, PropertyType
from wgshlb.language.values import FLOAT32_MAX, ValueRuleError, coerce, float_number
from wgshlb.scene.model import (
    FALLOFFS,
    LIGHT_TYPES,
    PROJECTIONS,
    Actor,
    Camera,
    Light,
    MaterialSpec,
    Scene,
)
from wgshlb.texture.texture import (
    SETTINGS,
    Sampling,
    Texture,
    TextureValueError,
    texture_value,
)

KeyPath = tuple[str | int, ...]
# Where a problem is and its message: a scene file makes it an error at that key, a
# Session collects the messages into a SessionError.
Report = Callable[[KeyPath, str], None]
_TABLE_ARRAY = re.compile(r"\[\[\s*([^\]]+?)\s*\]\]")
_TABLE = re.compile(r"\[\s*([^\]]+?)\s*\]")
_KEY = re.compile(r"(\"[^\"]+\"|[\w-]+)\s*=")


class KeyLocator:
    """Where each table and key of a TOML text is, by its path (("lights", 0, "range"))."""

    def __init__(self, text: str) -> None:
        self.positions: dict[KeyPath, tuple[int, int]] = {}
        counts: dict[str, int] = {}
        table: KeyPath = ()
        for number, line in enumerate(text.splitlines(), 1):
            stripped = line.lstrip()
            col = len(line) - len(stripped) + 1
            if match := _TABLE_ARRAY.match(stripped):
                name = match[1]
                table = (name, counts.get(name, 0))
                counts[name] = counts.get(name, 0) + 1
                self.positions.setdefault(table, (number, col))
            elif match := _TABLE.match(stripped):
                table = tuple(part.strip().strip('"') for part in match[1].split("."))
                self.positions.setdefault(table, (number, col))
            elif match := _KEY.match(stripped):
                self.positions.setdefault(table + (match[1].strip('"'),), (number, col))

    def find(self, path: KeyPath) -> tuple[int, int]:
        """The position of `path`, or of the nearest enclosing table that is written."""
        for end in range(len(path), 0, -1):
            if path[:end] in self.positions:
                return self.positions[path[:end]]
        return 1, 1


@dataclass
class SceneFile:
    """A loaded scene with what is needed to report later errors at their keys."""

    scene: Scene
    source: SourceFile
    locator: KeyLocator
    diagnostics: list[Diagnostic] = field(default_factory=list)
    warnings: list[Diagnostic] = field(default_factory=list)  # reported, not refused

    @property
    def folder(self) -> Path:
        return Path(self.source.path).resolve().parent

    def _at(self, path: KeyPath, message: str, severity: str) -> Diagnostic:
        line, col = self.locator.find(path)
        return Diagnostic(self.source.path, line, col, message, severity,
                          source_line=self.source.line_text(line))

    def error(self, path: KeyPath, message: str) -> None:
        self.diagnostics.append(self._at(path, message, "error"))

    def warn(self, path: KeyPath, message: str) -> None:
        self.warnings.append(self._at(path, message, "warning"))

    def raise_errors(self) -> None:
        if self.diagnostics:
            raise DiagnosticError(self.diagnostics)


def _name(path: KeyPath) -> str:
    """A key path as the user wrote it: lights[0].range, materials.red.Shine."""
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else part)
    return text


class _Reader:
    """Typed reads of one table's values, each failure reported at its key; a refused
    value reads as the default."""

    def __init__(self, report: Report, table: Mapping[str, Any], path: KeyPath) -> None:
        self.report, self.table, self.path = report, table, path

    def _fail(self, key: str, message: str) -> None:
        self.report(self.path + (key,), f"{_name(self.path + (key,))}: {message}")

    def number(self, key: str, default: float, positive: bool = False) -> float:
        try:
            value = float_number(self.table.get(key, default))
        except ValueRuleError as error:
            self._fail(key, str(error))
            return default
        if positive and value <= 0:
            self._fail(key, f"must be greater than 0, got {value}")
            return default
        return value

    def vector(self, key: str, default: tuple, size: int, color: bool = False) -> tuple:
        """A vec2, vec3 or color, by the rule of property values (a color of 3 gets alpha
        1; one number fills every component)."""
        value_type = PropertyType(TYPES["color" if color else f"vec{size}"])
        try:
            return coerce(value_type, self.table.get(key, default))
        except ValueRuleError as error:
            self._fail(key, str(error))
            return default

    def choice(self, key: str, default: str, choices: tuple[str, ...]) -> str:
        value = self.table.get(key, default)
        if value not in choices:
            self._fail(key, f"expected one of {', '.join(choices)}, got {value!r}")
            return default
        return value

    def string(self, key: str, default: str | None = None) -> str | None:
        value = self.table.get(key, default)
        if value is None:
            self._fail(key, "is required")
            return None
        if not isinstance(value, str):
            self._fail(key, f"expected a string, got {value!r}")
            return default
        return value

    def flag(self, key: str, default: bool) -> bool:
        value = self.table.get(key, default)
        if not isinstance(value, bool):
            self._fail(key, f"expected true or false, got {value!r}")
            return default
        return value

    def integer(self, key: str, default: int | None) -> int | None:
        value = self.table.get(key, default)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)):
            self._fail(key, f"expected an integer, got {value!r}")
            return default
        return value

    def only(self, known: tuple[str, ...]) -> None:
        for key in self.table:
            if key not in known:
                self._fail(key, f"unknown key (known: {', '.join(known)})")


def _known(kind: type) -> tuple[str, ...]:
    return tuple(f.name for f in fields(kind))


# The float32 limits of a perspective camera, which every backend shares (the rasterizers'
# projection, render/frame_data.py, and the ray tracer's rays), so that none draws what
# another loses:
# - near: the reversed-Z depth of a point at view distance d is near (far - d) /
#   ((far - near) d); one float32 step short of far it is about near / far * 2^-24, and
#   below float32's least normal number, 2^-126, the GPU flushes it to 0, which the depth
#   test drops (the rasterizers lose the scene; the tracer, bounding t by near and far,
#   draws it). Hence near >= far * 2^-102.
# - fov: at distance d float32 places points d * 2^-24 apart; a view of tan(fov / 2) below
#   2^-20 spans fewer than 16 of those steps, and shows rounding, which the rasterizer and
#   the tracer do differently (a sphere parts at fov 1e-8, the tracer loses pixels of it
#   below 1e-26, the projection overflows float32 near 1e-38).
NEAR_OVER_FAR = 2.0**-102
SMALLEST_FOV = math.degrees(2 * math.atan(2.0**-20))


def read_camera(table: Mapping[str, Any], report: Report, base: Camera | None = None) -> Camera:
    """The camera of a [camera] table, the keys it lacks taken from `base` (default:
    Camera()). The one rule for cameras: scene files and Session.set_camera both read
    through it. Every problem is reported; a refused value reads as base's, and the
    checks across fields (fov below 180 for perspective, far beyond near, a target away
    from the position, float32's limits on near and fov: NEAR_OVER_FAR, SMALLEST_FOV)
    judge the camera that results."""
    base = Camera() if base is None else base
    read = _Reader(report, table, ("camera",))
    read.only(_known(Camera))
    camera = Camera(
        projection=read.choice("projection", base.projection, PROJECTIONS),
        fov=read.number("fov", base.fov, positive=True),
        height=read.number("height", base.height, positive=True),
        position=read.vector("position", base.position, 3),
        target=read.vector("target", base.target, 3),
        up=read.vector("up", base.up, 3),
        near=read.number("near", base.near, positive=True),
        far=read.number("far", base.far, positive=True),
    )
    perspective = camera.projection == "perspective"
    if perspective and not camera.fov < 180:
        report(("camera", "fov"), f"camera.fov: must be below 180 degrees, got {camera.fov}")
    if perspective and camera.fov < SMALLEST_FOV:
        report(("camera", "fov"), f"camera.fov: must be at least {SMALLEST_FOV!r} degrees "
                                  f"(tan(fov / 2) = 2^-20): a narrower view is finer than "
                                  f"float32 places points, got {camera.fov}")
    if camera.far <= camera.near:
        report(("camera", "far"), f"camera.far ({camera.far}) must exceed near "
                                  f"({camera.near})")
    elif perspective and camera.near < camera.far * NEAR_OVER_FAR:
        report(("camera", "near"), f"camera.near: must be at least far * 2^-102 = "
                                   f"{camera.far * NEAR_OVER_FAR!r}: a nearer plane makes the "
                                   f"reversed-Z depths underflow float32, got {camera.near}")
    if camera.position == camera.target:
        report(("camera", "target"), "camera.target: must differ from the position")
    return camera


def read_light(table: Mapping[str, Any], report: Report, index: int,
               base: Light | None = None) -> Light:
    """The light of the [[lights]] table at `index`, the keys it lacks taken from `base`
    (default: Light()). The one rule for lights: scene files and the Session's light
    edits both read through it; every problem is reported, a refused value reads as
    base's."""
    base = Light() if base is None else base
    read = _Reader(report, table, ("lights", index))
    read.only(_known(Light))
    return Light(
        type=read.choice("type", base.type, LIGHT_TYPES),
        color=read.vector("color", base.color, 4, color=True),
        position=read.vector("position", base.position, 3),
        direction=read.vector("direction", base.direction, 3),
        falloff=read.choice("falloff", base.falloff, FALLOFFS),
        range=read.number("range", base.range),
        angle=read.number("angle", base.angle),
        on=read.flag("on", base.on),
    )


def _camera(file: SceneFile, table: Any) -> Camera:
    if not isinstance(table, dict):
        file.error(("camera",), "camera: expected a table [camera]")
        return Camera()
    return read_camera(table, file.error)


def _material(file: SceneFile, name: str, table: Any) -> MaterialSpec | None:
    path: KeyPath = ("materials", name)
    if not isinstance(table, dict):
        file.error(path, f"materials.{name}: expected a table [materials.{name}]")
        return None
    read = _Reader(file.error, table, path)
    shader = read.string("shader")
    # The values are checked against the shader's properties once the library is loaded.
    values = {k: v for k, v in table.items() if k not in ("shader", "trace")}
    reflectivity = _trace_settings(file, path, table.get("trace", {}))
    return None if shader is None else MaterialSpec(shader, values, reflectivity)


def _trace_settings(file: SceneFile, path: KeyPath, table: Any) -> float:
    """A material's `trace` table: its reflectivity, 0..1."""
    where = (*path, "trace")
    if not isinstance(table, dict):
        file.error(where, f"{'.'.join(where)}: expected a table, e.g. trace = "
                          "{ reflectivity = 0.5 }")
        return 0.0
    unknown = sorted(set(table) - {"reflectivity"})
    if unknown:
        file.error((*where, unknown[0]), f"{'.'.join(where)}.{unknown[0]}: unknown key "
                                         f"(trace takes reflectivity)")
    value = _Reader(file.error, table, where).number("reflectivity", 0.0)
    if not 0.0 <= value <= 1.0:
        file.error((*where, "reflectivity"), f"{'.'.join(where)}.reflectivity: must be "
                                             f"within 0..1, got {value!r}")
        return 0.0
    return value


def _actor(file: SceneFile, table: dict, index: int, materials: dict) -> Actor:
    read = _Reader(file.error, table, ("actors", index))
    read.only(_known(Actor))
    default = Actor("", "", "")
    name = read.string("name", f"actor{index}") or f"actor{index}"
    material = read.string("material") or ""
    if material and material not in materials:
        known = ", ".join(materials) or "none"
        read._fail("material", f"unknown material '{material}' (defined: {known})")
    return Actor(
        name=name,
        mesh=read.string("mesh") or "",
        material=material,
        position=read.vector("position", default.position, 3),
        rotation=read.vector("rotation", default.rotation, 3),
        scale=read.vector("scale", default.scale, 3),
        visible=read.flag("visible", default.visible),
        # "auto" (as an omitted one): the renderer's level of detail for its size.
        tessellation=None if table.get("tessellation") == "auto"
        else read.integer("tessellation", None),
    )


def _tables(file: SceneFile, data: dict, key: str) -> list[dict]:
    value = data.get(key, [])
    if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
        file.error((key,), f"{key}: expected tables [[{key}]]")
        return []
    return value


def parse_scene(source: SourceFile) -> SceneFile:
    """The scene in `source`; every problem is in the result's diagnostics."""
    file = SceneFile(Scene(), source, KeyLocator(source.text))
    try:
        data = tomllib.loads(source.text)
    except tomllib.TOMLDecodeError as error:
        match = re.search(r"\(at line (\d+), column (\d+)\)", str(error))
        line, col = (int(match[1]), int(match[2])) if match else (1, 1)
        message = re.sub(r"\s*\(at line.*\)", "", str(error)) or "invalid TOML"
        line = min(line, len(source.text.splitlines()) or 1)
        file.diagnostics.append(Diagnostic(source.path, line, col, f"invalid TOML: {message}",
                                           source_line=source.line_text(line)))
        return file
    root = _Reader(file.error, data, ())
    root.only(("camera", "lights", "materials", "actors", "ambient", "background", "size",
               "shaders"))
    scene = file.scene
    scene.camera = _camera(file, data.get("camera", {}))
    scene.ambient = root.vector("ambient", scene.ambient, 4, color=True)
    scene.background = root.vector("background", scene.background, 4, color=True)
    size = root.vector("size", scene.size, 2)
    if all(v >= 1 and v == int(v) for v in size):
        scene.size = (int(size[0]), int(size[1]))
    else:
        file.error(("size",), f"size: expected two whole numbers >= 1, got {list(size)}")
    shaders = data.get("shaders", scene.shaders)
    if isinstance(shaders, list) and all(isinstance(s, str) for s in shaders):
        scene.shaders = shaders
    else:
        file.error(("shaders",), "shaders: expected a list of folder or file paths")
    scene.lights = [read_light(t, file.error, i)
                    for i, t in enumerate(_tables(file, data, "lights"))]
    materials = data.get("materials", {})
    if not isinstance(materials, dict):
        file.error(("materials",), "materials: expected tables [materials.NAME]")
        materials = {}
    for name, table in materials.items():
        spec = _material(file, name, table)
        if spec is not None:
            scene.materials[name] = spec
    scene.actors = [_actor(file, t, i, materials)
                    for i, t in enumerate(_tables(file, data, "actors"))]
    return file


def load_scene(path: Path, root: Path | None = None) -> SceneFile:
    """Read and parse a scene file (a regular file of at most files.SCENE_LIMIT bytes,
    inside `root` when one is given); raises DiagnosticError for any error."""
    def fail(message: str) -> DiagnosticError:
        return DiagnosticError([Diagnostic(files.shown_path(path), 1, 1, message)])

    try:
        if root is not None:  # without one, read_input says why the file cannot be read
            files.confine(path, root)
        data = files.read_input(path, files.SCENE_LIMIT)
    except files.PathRefused as error:
        raise fail(str(error)) from None
    except files.ReadError as error:
        raise fail(f"cannot read scene: {error.reason}") from None
    try:
        text = data.decode("utf-8-sig")  # a byte-order mark is not TOML
    except UnicodeDecodeError:
        raise fail("cannot read scene: not UTF-8 text") from None
    file = parse_scene(SourceFile(str(path), text))
    file.raise_errors()
    return file


def scene_to_toml(scene: Scene) -> str:
    """The scene as TOML; loading the text gives back an equal Scene."""
    data: dict[str, Any] = {
        "size": list(scene.size),
        "ambient": list(scene.ambient),
        "background": list(scene.background),
        "shaders": list(scene.shaders),
        "camera": {k: list(v) if isinstance(v, tuple) else v
                   for k, v in asdict(scene.camera).items()},
        "lights": [{k: list(v) if isinstance(v, tuple) else v for k, v in asdict(light).items()}
                   for light in scene.lights],
        "materials": {name: {"shader": spec.shader, **spec.values,
                             **({"trace": {"reflectivity": spec.reflectivity}}
                                if spec.reflectivity else {})}
                      for name, spec in scene.materials.items()},
        "actors": [
            {k: list(v) if isinstance(v, tuple) else v
             for k, v in asdict(actor).items() if v is not None}
            for actor in scene.actors
        ],
    }
    return tomli_w.dumps(data)


def save_scene(scene: Scene, path: Path) -> None:
    """Write the scene as TOML, atomically (files.write_atomic): a failed write leaves the
    previous file whole. Raises files.WriteError."""
    files.write_atomic(path, scene_to_toml(scene).encode("utf-8"))


TomlValue = float | int | bool | list


def toml_value(prop_type: PropertyType, stored: np.ndarray,
               within: tuple[float, float] | None = None) -> TomlValue:
    """A stored property value in its natural scene-file form: a number, true/false for
    bool, lists for vectors and arrays, a list of column lists for a matrix. A float is
    the shortest decimal that gives back the same float32 (0.3, not 0.30000001192092896),
    so loading it stores the same bytes. `within` is the property's current range: a
    scene value is checked as given, before rounding, and the shortest decimal of a value
    clamped to an inexact bound (`full / 3`) can lie just beyond it, so it is moved onto
    the bound, which rounds to the same float32."""
    scalar = prop_type.element.scalar

    def leaf(value: float | int) -> float | int | bool:
        if scalar == "float":
            stored32 = np.float32(value)
            number = float(str(stored32))  # numpy prints float32 shortest-unique
            # Near float32's largest value the shortest decimal lies beyond it, where the
            # value rule refuses it: the float32's exact value is written there instead.
            if abs(number) > FLOAT32_MAX:
                number = float(value)
            if within is not None:
                moved = min(max(number, within[0]), within[1])
                if np.float32(moved) == stored32:
                    number = moved
            return number
        return bool(value) if scalar == "bool" else int(value)

    def walk(value: object) -> TomlValue:
        return [walk(v) for v in value] if isinstance(value, list) else leaf(value)

    return walk(np.asarray(stored).reshape(prop_type.shape).tolist())


def scene_texture(value: object, start: Texture, folder: Path,
                  root: Path | None = None) -> Texture:
    """A texture value as a scene takes it: an image path or a table of its settings,
    relative to the scene's `folder` (what texture_toml writes back), or a Texture. An
    array of pixels has no file a scene could name, so it is refused. Raises
    TextureValueError."""
    if isinstance(value, np.ndarray | list | tuple):
        raise TextureValueError(f"a scene's texture is an image file (a path, or a table of "
                                f"{', '.join(SETTINGS)}); an array of pixels has none to "
                                f"save")
    return texture_value(value, start, folder, root)


def texture_toml(texture: Texture, folder: Path) -> str | dict:
    """A texture in the scene-file form: its file relative to `folder` (the scene's), as
    a string, or a table with the settings that differ from a file's defaults (sRGB,
    linear with mipmaps, repeat). ValueError for a texture that has no file."""
    if texture.path is None:
        raise ValueError(f"a texture made from {texture.image.source} has no file to save")
    file = Path(os.path.relpath(texture.path, folder)).as_posix()
    default = Sampling()
    settings = {key: value for key, value, usual in (
        ("filter", texture.sampling.filter, default.filter),
        ("wrap", texture.sampling.wrap, default.wrap),
        ("srgb", texture.srgb, True),
        ("mipmaps", texture.sampling.mipmaps, default.mipmaps)) if value != usual}
    return {"file": file, **settings} if settings else file
