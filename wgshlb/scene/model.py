"""The scene model: camera, lights, materials (a shader plus values) and actors."""

from __future__ import annotations

from dataclasses import dataclass, field

from wgshlb.glsl.bindings import MAX_LIGHTS  # noqa: F401 (re-exported: how many are sent)

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]

PROJECTIONS = ("perspective", "parallel")
LIGHT_TYPES = ("directional", "point", "spot")  # their index is the GLSL `type`
FALLOFFS = ("constant", "linear", "quadratic")  # their index is the GLSL `falloff`


@dataclass
class Camera:
    projection: str = "perspective"
    fov: float = 45.0  # vertical, degrees (perspective)
    height: float = 2.0  # view height in world units (parallel)
    position: Vec3 = (0.0, 0.0, 5.0)
    target: Vec3 = (0.0, 0.0, 0.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    near: float = 0.1
    far: float = 100.0


@dataclass
class Light:
    type: str = "point"
    color: Vec4 = (1.0, 1.0, 1.0, 1.0)
    position: Vec3 = (0.0, 0.0, 0.0)  # world space
    direction: Vec3 = (0.0, 0.0, -1.0)  # world space
    falloff: str = "constant"
    range: float = 0.0  # 0: infinite
    angle: float = 60.0  # spot aperture, degrees
    on: bool = True


@dataclass
class MaterialSpec:
    """A material as a scene file names it: a shader and the values it overrides."""

    shader: str
    values: dict[str, float | list] = field(default_factory=dict)
    # `trace = { reflectivity = R }`: how much of a ray-traced hit's color is its mirror
    # image (0..1); a renderer setting, not a shader property. 0: no reflection.
    reflectivity: float = 0.0


@dataclass
class Actor:
    name: str
    mesh: str  # a built-in mesh name or an OBJ path relative to the scene file
    material: str
    position: Vec3 = (0.0, 0.0, 0.0)
    rotation: Vec3 = (0.0, 0.0, 0.0)  # degrees about X, then Y, then Z
    scale: Vec3 = (1.0, 1.0, 1.0)
    visible: bool = True
    # For the built-in meshes that take one; None ("auto" in a scene file): the level
    # of detail its size on screen needs, chosen by the renderer each frame.
    tessellation: int | None = None


@dataclass
class Scene:
    camera: Camera = field(default_factory=Camera)
    lights: list[Light] = field(default_factory=list)
    materials: dict[str, MaterialSpec] = field(default_factory=dict)
    actors: list[Actor] = field(default_factory=list)
    ambient: Vec4 = (0.2, 0.2, 0.2, 1.0)
    background: Vec4 = (0.0, 0.0, 0.0, 1.0)
    size: tuple[int, int] = (640, 480)
    # .shlb files or folders relative to the file, over the shipped shaders (by name).
    shaders: list[str] = field(default_factory=list)
