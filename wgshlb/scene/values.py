"""Material values as a scene file writes them: the `values` of a MaterialSpec after an
edit. They hold, in declaration order and each in its natural TOML form, every value that
differs from the shader's default, every value set through an edit (even one set back to
its default), and the keys the file already gave; a texture is its file relative to the
scene file (README, "The Session")."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

from wgshlb.language.model import Shader
from wgshlb.material import Material
from wgshlb.scene.scene_file import texture_toml, toml_value


def only(values: Mapping[str, object], names: Iterable[str]) -> dict:
    """`values` with only the keys in `names`, in their order."""
    keep = set(names)
    return {k: v for k, v in values.items() if k in keep}


class SpecValues:
    """Writes spec values, comparing each with its shader's defaults: one default Material
    is kept per shader name, for the newest Shader object asked for under it."""

    def __init__(self, root: Path | None = None) -> None:
        self.root = root
        self._defaults: dict[str, tuple[Shader, Material]] = {}

    def default(self, shader: Shader) -> Material:
        cached = self._defaults.get(shader.name)
        if cached is None or cached[0] is not shader:
            cached = self._defaults[shader.name] = (shader, Material(shader, self.root))
        return cached[1]

    def of(self, material: Material, previous: Mapping[str, object], folder: Path,
           changed: Iterable[str] | None = None, written: Iterable[str] = ()) -> dict:
        """The spec values of `material`, from the `previous` ones: only the names in
        `changed` are read again, when given; those in `written` are kept even at their
        default."""
        again = None if changed is None else set(changed)
        written = set(written)
        defaults = self.default(material.shader)
        values: dict = {}
        for prop in material.shader.properties:
            name = prop.name
            if again is not None and name not in again:
                if name in previous:
                    values[name] = previous[name]
                continue
            current = material[name]
            if name in written or name in previous \
                    or current.tobytes() != defaults[name].tobytes():
                values[name] = toml_value(prop.type, current, material.current_range(name))
        for name, texture in material.textures.items():
            if again is not None and name not in again:
                if name in previous:
                    values[name] = previous[name]
            elif name in written or name in previous or texture != defaults[name]:
                values[name] = texture_toml(texture, folder)
        order = [p.name for p in material.shader.declarations() if p.name in values]
        return {name: values[name] for name in order}
