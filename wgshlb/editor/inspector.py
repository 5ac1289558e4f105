"""The Inspector panel, built every frame from an EditorState: the selected actor, its
material (one widget per property, as editor/widgets.py chooses), or the selected light
or the camera. Every write goes through the Session; a drag is one undo step
(EditorState.apply, grouped). See README, "The editor".
"""

from __future__ import annotations

import numpy as np
from imgui_bundle import imgui

from wgshlb.editor.layout import Layout, begin, mark
from wgshlb.editor.panels import material_target
from wgshlb.editor.state import EditorState
from wgshlb.editor.widgets import DRAG_SPEED, Widget, widget_for
from wgshlb.language.model import Property, TextureProperty
from wgshlb.material import Material
from wgshlb.scene.meshes import (
    BUILTIN_MESHES,
    DEFAULT_TESSELLATION,
    MAX_SEGMENTS,
    MIN_SEGMENTS,
    SPHERE_MAX_LEVEL,
)
from wgshlb.scene.model import FALLOFFS, LIGHT_TYPES, PROJECTIONS
from wgshlb.texture.texture import FILTERS, WRAPS, Texture


def inspector(state: EditorState, layout: Layout) -> None:
    begin("Inspector", layout)
    kind = state.selection.kind
    if kind == "light" and state.selection.index < len(state.session.scene.lights):
        light_inspector(state, state.selection.index)
    elif kind == "camera":
        camera_inspector(state)
    else:
        actor = state.selected_actor()
        if actor is not None:
            actor_inspector(state, state.selection.index)
    name = state.material_name()
    if name is not None and kind == "actor":
        material_inspector(state, name)
    imgui.end()


def _vector(label: str, value: tuple, speed: float = 0.01) -> tuple[bool, list[float]]:
    return imgui.drag_float3(label, list(value), speed)


def actor_inspector(state: EditorState, index: int) -> None:
    session = state.session
    actor = session.actors[index]
    imgui.separator_text("Actor")
    entered, name = imgui.input_text("name", actor.name,
                                     imgui.InputTextFlags_.enter_returns_true)
    if entered and name != actor.name:
        state.apply("rename actor", lambda: session.rename_actor(index, name))
    for field, speed in (("position", 0.01), ("rotation", 0.5), ("scale", 0.01)):
        changed, value = _vector(field, getattr(actor, field), speed)
        if changed:
            state.apply(f"move {actor.name}", lambda f=field, v=value: session.move_actor(
                index, **{f: v}), grouped=True)
    model = session.scene.actors[index]
    meshes = list(BUILTIN_MESHES) + ([] if model.mesh in BUILTIN_MESHES else [model.mesh])
    changed, chosen = imgui.combo("mesh", meshes.index(model.mesh), meshes)
    if changed:
        state.apply("set mesh", lambda: session.set_mesh(index, meshes[chosen]))
    if model.mesh in DEFAULT_TESSELLATION:
        # auto: the level of detail its size on screen needs, chosen every frame.
        changed, auto = imgui.checkbox("auto level of detail", model.tessellation is None)
        if changed:
            level = None if auto else DEFAULT_TESSELLATION[model.mesh]
            state.apply("set tessellation", lambda: session.set_mesh(index, model.mesh, level))
        elif model.tessellation is not None:
            low, high = ((0, SPHERE_MAX_LEVEL) if model.mesh == "sphere"
                         else (MIN_SEGMENTS, MAX_SEGMENTS))
            changed, level = imgui.slider_int("tessellation", model.tessellation, low, high)
            if changed:
                state.apply("set tessellation", lambda: session.set_mesh(
                    index, model.mesh, level), grouped=True)
    names = list(session.materials)
    current = names.index(session.material_name(index))
    changed, chosen = imgui.combo("material", current, names)
    mark(state.rects, "material slot")
    if changed:
        state.apply("assign material", lambda: session.assign(index, names[chosen]))
    material_target(state, index)


def material_inspector(state: EditorState, name: str) -> None:
    session = state.session
    material = session.materials[name]
    imgui.separator_text(f"Material {name}")
    shown = material.shader.name
    if shown not in session.library.shaders:  # left its file: still drawn, not choosable
        shown += " (removed from its file)"
    opened = imgui.begin_combo("shader", shown)
    if not opened:  # once open, the last item is inside its popup
        mark(state.rects, "shader combo")
    else:
        for shader in sorted(session.library.shaders):
            if imgui.selectable(shader, shader == material.shader.name)[0]:
                state.apply("switch shader", lambda s=shader: session.set_shader(name, s))
            mark(state.rects, f"shader item:{shader}")
        imgui.end_combo()
    for prop in material.shader.declarations():
        imgui.push_id(prop.name)
        property_row(state, name, material, prop)
        imgui.pop_id()


RESET = "reset"


def _value_width(label: str) -> float:
    """The item width (negative: from the panel's right edge) that leaves a value widget's
    label and the reset button after it room on the row, measured from their text."""
    style = imgui.get_style()
    button = imgui.calc_text_size(RESET).x + 2 * style.frame_padding.x
    return -(imgui.calc_text_size(label).x + style.item_inner_spacing.x
             + style.item_spacing.x + button)


def _reset(state: EditorState, name: str, material: Material, prop: Property | TextureProperty,
           ) -> None:
    imgui.same_line()
    clicked = imgui.small_button(RESET)
    mark(state.rects, f"reset:{prop.name}")
    if clicked:
        default = Material(material.shader, material.root)[prop.name]  # a new one's value
        state.apply(f"reset {prop.name}",
                    lambda: state.session.set_value(name, prop.name, default))


def property_row(state: EditorState, name: str, material: Material,
                 prop: Property | TextureProperty) -> None:
    widget = widget_for(prop, material)
    if isinstance(prop, TextureProperty):
        texture_row(state, name, material, prop)
        return
    value = material[prop.name]
    assert isinstance(value, np.ndarray)
    if widget.elements:
        imgui.text(prop.name)
        _reset(state, name, material, prop)
        for element in range(widget.elements):
            imgui.push_id(element)
            changed, new = draw_value(f"{prop.name}[{element}]", widget, value[element])
            mark(state.rects, f"property:{prop.name}[{element}]")
            imgui.pop_id()
            if changed:
                updated = value.copy()
                updated[element] = new
                write(state, name, prop.name, updated)
        return
    imgui.push_item_width(_value_width(prop.name))
    changed, new = draw_value(prop.name, widget, value)
    imgui.pop_item_width()
    mark(state.rects, f"property:{prop.name}")
    _reset(state, name, material, prop)
    if changed:
        write(state, name, prop.name, new)


def write(state: EditorState, material: str, prop: str, value: object) -> None:
    state.apply(f"set {material}.{prop}",
                lambda: state.session.set_value(material, prop, value), grouped=True)


def draw_value(label: str, widget: Widget, value: np.ndarray) -> tuple[bool, object]:
    """One widget (or one row per matrix row) for one value; (changed, the new value)."""
    low = widget.low if widget.low is not None else 0.0
    high = widget.high if widget.high is not None else 0.0  # 0..0: a drag without limits
    if widget.kind == "checkbox":
        return imgui.checkbox(label, bool(value))
    if widget.kind == "color":
        changed, color = imgui.color_edit4(label, imgui.ImVec4(*value.tolist()))
        return changed, [color.x, color.y, color.z, color.w]
    if widget.kind == "matrix":
        # One row of drags a matrix row; the value is (columns, rows), column-major.
        matrix = value.copy()
        any_changed = False
        for row in range(widget.rows):
            changed, numbers = _drag_row(f"{label} row {row}", widget, matrix[:, row].tolist(),
                                         low, high)
            if changed:
                matrix[:, row] = numbers
                any_changed = True
        return any_changed, matrix
    if widget.kind == "vector":
        return _drag_row(label, widget, value.tolist(), low, high)
    number = value.item()
    if widget.scalar == "float":
        if widget.kind == "slider":
            return imgui.slider_float(label, number, low, high)
        return imgui.drag_float(label, number, DRAG_SPEED["float"], low, high)
    low_int, high_int = int(np.ceil(low)), int(np.floor(high))
    if widget.kind == "slider":
        return imgui.slider_int(label, int(number), low_int, high_int)
    return imgui.drag_int(label, int(number), DRAG_SPEED[widget.scalar], low_int, high_int)


_DRAG_FLOAT = {2: imgui.drag_float2, 3: imgui.drag_float3, 4: imgui.drag_float4}
_DRAG_INT = {2: imgui.drag_int2, 3: imgui.drag_int3, 4: imgui.drag_int4}


def _drag_row(label: str, widget: Widget, numbers: list, low: float, high: float,
              ) -> tuple[bool, list]:
    if widget.scalar == "float":
        return _DRAG_FLOAT[widget.components](label, numbers, DRAG_SPEED["float"], low, high)
    return _DRAG_INT[widget.components](label, [int(n) for n in numbers],
                                         DRAG_SPEED[widget.scalar], int(low), int(high))


def texture_row(state: EditorState, name: str, material: Material, prop: TextureProperty) -> None:
    texture = material[prop.name]
    assert isinstance(texture, Texture)
    shown = texture.file or texture.image.source
    imgui.text(f"{prop.name}: {shown} ({texture.image.width}x{texture.image.height})")
    _reset(state, name, material, prop)
    entered, path = imgui.input_text("file", texture.file or "",
                                     imgui.InputTextFlags_.enter_returns_true)
    if entered and path:
        state.apply(f"set {name}.{prop.name}",
                    lambda: state.session.set_value(name, prop.name, path))
    settings: dict[str, object] = {}
    changed, chosen = imgui.combo("filter", FILTERS.index(texture.sampling.filter), FILTERS)
    if changed:
        settings["filter"] = FILTERS[chosen]
    changed, chosen = imgui.combo("wrap", WRAPS.index(texture.sampling.wrap), WRAPS)
    if changed:
        settings["wrap"] = WRAPS[chosen]
    changed, on = imgui.checkbox("sRGB", texture.srgb)
    if changed:
        settings["srgb"] = on
    imgui.same_line()
    changed, on = imgui.checkbox("mipmaps", texture.sampling.mipmaps)
    if changed:
        settings["mipmaps"] = on
    if settings:
        state.apply(f"set {name}.{prop.name}",
                    lambda: state.session.set_value(name, prop.name, settings))


def _choice(label: str, current: str, choices: tuple[str, ...]) -> tuple[bool, str]:
    changed, index = imgui.combo(label, choices.index(current), list(choices))
    return changed, choices[index]


def light_inspector(state: EditorState, index: int) -> None:
    light = state.session.scene.lights[index]
    imgui.separator_text(f"Light {index}")
    edits: dict[str, object] = {}
    for field, choices in (("type", LIGHT_TYPES), ("falloff", FALLOFFS)):
        changed, value = _choice(field, getattr(light, field), choices)
        if changed:
            edits[field] = value
    changed, color = imgui.color_edit4("color", imgui.ImVec4(*light.color))
    if changed:
        edits["color"] = (color.x, color.y, color.z, color.w)
    for field in ("position", "direction"):
        changed, value = _vector(field, getattr(light, field))
        if changed:
            edits[field] = value
    changed, value = imgui.drag_float("range (0: infinite)", light.range, 0.05, 0.0, 1e6)
    if changed:
        edits["range"] = value
    changed, value = imgui.slider_float("angle", light.angle, 1.0, 179.0)
    if changed:
        edits["angle"] = value
    changed, on = imgui.checkbox("on", light.on)
    if changed:
        edits["on"] = on
    if edits:
        state.apply(f"light {index}", lambda: state.session.set_light(index, **edits),
                    grouped=True)


def camera_inspector(state: EditorState) -> None:
    camera = state.session.scene.camera
    imgui.separator_text("Camera")
    edits: dict[str, object] = {}
    changed, value = _choice("projection", camera.projection, PROJECTIONS)
    if changed:
        edits["projection"] = value
    if camera.projection == "perspective":
        changed, number = imgui.slider_float("fov", camera.fov, 1.0, 179.0)
        if changed:
            edits["fov"] = number
    else:
        changed, number = imgui.drag_float("height", camera.height, 0.01, 1e-3, 1e6)
        if changed:
            edits["height"] = number
    for field in ("position", "target", "up"):
        changed, vector = _vector(field, getattr(camera, field))
        if changed:
            edits[field] = vector
    for field in ("near", "far"):
        changed, number = imgui.drag_float(field, getattr(camera, field), 0.01, 1e-4, 1e7)
        if changed:
            edits[field] = number
    if edits:
        state.apply("camera", lambda: state.session.set_camera(**edits), grouped=True)
