"""The renderer drawing into a caller's view, its bounded GPU caches, and compilation
outside the frame: each checked against a readback, wgpu's own count of live GPU
objects, or the worker's real diagnostics."""

from __future__ import annotations

import gc
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import wgpu
from conftest import require_adapter

from wgshlb.diagnostics import Diagnostic, SourceFile
from wgshlb.glsl.assemble import AssembledShader
from wgshlb.glsl.compile import IsolatedCompiler
from wgshlb.language.library import Library, parse_source
from wgshlb.language.model import Shader
from wgshlb.material import Material
from wgshlb.render.frame_data import ACTOR_DTYPE
from wgshlb.render.output import to_8bit
from wgshlb.render.plan import FramePlanner
from wgshlb.render.programs import FALLBACK_COLOR
from wgshlb.render.renderer import FrameStats, FrameTarget, Renderer
from wgshlb.scene.build import RenderActor, build_scene
from wgshlb.scene.meshes import builtin_mesh
from wgshlb.scene.model import Camera, Scene
from wgshlb.scene.scene_file import load_scene

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "assets/scenes/demo.toml"
ONE_STEP = 1 / 255
FLAT = Scene(camera=Camera(projection="parallel", height=2.0, position=(0.0, 0.0, 5.0)),
             background=(0.0, 0.0, 0.0, 1.0))
RED, BLUE = [1.0, 0.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0]
# The shader's colour is its `Base` value, unlit: a pixel says which version drew it.
TINT = "Shader {name} {{ Property {{ {properties} }} Method {{ {method} }} }}"
RETURN_BASE = "color MainShader() { return material.Base; }"
# Valid to wgshlb's checker, refused by naga (tests/test_compile.py's first case).
UNKNOWN_VARIABLE = ("color MainShader() { float x = undefinedThing; "
                    "return vec4(x) * material.Base; }")


def shader(properties: str = "color Base {1, 0, 0, 1}", method: str = RETURN_BASE,
           name: str = "Tint") -> Shader:
    """A new Shader object (as a reload of the file would make) of this text."""
    text = TINT.format(name=name, properties=properties, method=method)
    shaders, diagnostics = parse_source(SourceFile(f"{name}.shlb", text))
    assert not diagnostics, [d.format() for d in diagnostics]
    return shaders[0]


def box(material: Material, key: str = "box:None") -> RenderActor:
    """A box covering the middle half of FLAT's view."""
    return RenderActor("box", builtin_mesh("box"), key, material, scale=(0.5, 0.5, 0.5))


def center(renderer: Renderer, actors: list[RenderActor]) -> tuple[list[float], FrameStats]:
    """The middle pixel of a 16x16 frame, and the frame's stats."""
    frame = renderer.render(FLAT, actors, 16, 16)
    return frame.image[8, 8].tolist(), frame.stats


def live_gpu_objects() -> dict[str, int]:
    """wgpu-py's own count of live GPU objects of each class."""
    gc.collect()
    return {name: entry["count"]
            for name, entry in wgpu.diagnostics.object_counts.get_dict().items()}


def texture(renderer: Renderer, color_format: str, width: int, height: int,
            samples: int = 1) -> wgpu.GPUTexture:
    usage = wgpu.TextureUsage.RENDER_ATTACHMENT
    if samples == 1:  # what an editor needs to show it (register_texture) and read it
        usage |= wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_SRC
    return renderer.device.create_texture(size=(width, height, 1), format=color_format,
                                          sample_count=samples, usage=usage)


# --- drawing into a caller's view ---


@pytest.fixture(scope="module")
def demo() -> tuple[Scene, list[RenderActor]]:
    built = build_scene(load_scene(DEMO))
    return built.file.scene, built.actors


def test_a_callers_rgba16float_view_matches_offscreen_render(
        renderer: Renderer, demo: tuple[Scene, list[RenderActor]]) -> None:
    scene, actors = demo
    width, height = 120, 50
    offscreen = renderer.render(scene, actors, width, height)
    assert (offscreen.image != np.float32(scene.background)).any(axis=-1).mean() > 0.1  # 3 spheres
    target = FrameTarget.of_texture(texture(renderer, "rgba16float", width, height))
    drawn = renderer.execute(renderer.prepare(scene, actors, width, height), target)
    image = renderer.read_back(target)
    assert np.abs(image - offscreen.image).max() <= ONE_STEP
    # Its own pipelines (one per shader for the new format); the blocks are on the GPU.
    assert drawn.stats.pipelines_compiled in (0, 3)  # 0 if an earlier test made them
    assert drawn.stats.bytes_uploaded == 0
    assert drawn.stats.draws == offscreen.stats.draws


@pytest.mark.parametrize("color_format", ["rgba8unorm", "bgra8unorm"])
def test_a_callers_8bit_view_holds_the_png_values(
        renderer: Renderer, demo: tuple[Scene, list[RenderActor]], color_format: str) -> None:
    scene, actors = demo
    offscreen = renderer.render(scene, actors, 64, 32).image
    target = FrameTarget.of_texture(texture(renderer, color_format, 64, 32))
    renderer.execute(renderer.prepare(scene, actors, 64, 32), target)
    # A unorm target stores what the PNG writer computes, up to rounding at a half step;
    # read back in RGBA order whatever the texel order.
    steps = np.round(renderer.read_back(target) * 255).astype(int)
    assert np.abs(steps - to_8bit(offscreen)).max() <= 1


def test_a_callers_rgba32float_view_gives_the_exact_offscreen_image(
        renderer: Renderer, demo: tuple[Scene, list[RenderActor]]) -> None:
    scene, actors = demo
    offscreen = renderer.render(scene, actors, 96, 40).image
    target = FrameTarget.of_texture(texture(renderer, "rgba32float", 96, 40))
    renderer.execute(renderer.prepare(scene, actors, 96, 40), target)
    assert np.array_equal(renderer.read_back(target), offscreen)


def test_a_callers_multisampled_view_matches_offscreen_msaa(
        renderer: Renderer, demo: tuple[Scene, list[RenderActor]]) -> None:
    scene, actors = demo
    offscreen = renderer.render(scene, actors, 96, 40, msaa=4).image
    target = FrameTarget.of_texture(texture(renderer, "rgba16float", 96, 40, samples=4),
                                    resolve=texture(renderer, "rgba16float", 96, 40))
    renderer.execute(renderer.prepare(scene, actors, 96, 40), target)
    assert np.array_equal(renderer.read_back(target), offscreen)


def test_a_plan_for_another_size_is_refused(renderer: Renderer,
                                            demo: tuple[Scene, list[RenderActor]]) -> None:
    scene, actors = demo
    target = FrameTarget.of_texture(texture(renderer, "rgba16float", 32, 32))
    with pytest.raises(ValueError, match="32x16 cannot draw into a 32x32"):
        renderer.execute(renderer.prepare(scene, actors, 32, 16), target)


def test_the_plan_needs_no_gpu(demo: tuple[Scene, list[RenderActor]]) -> None:
    scene, actors = demo
    checked = subprocess.run(
        [sys.executable, "-c", "import sys, wgshlb.render.plan; "
         "sys.exit('wgpu' in sys.modules)"], cwd=ROOT, capture_output=True, timeout=120)
    assert checked.returncode == 0, checked.stderr  # a GL backend can reuse it
    plan = FramePlanner(lambda material: ((material.shader.name, id(material)), 0)).plan(
        scene, actors, 96, 40)
    runs = [(run.material, run.mesh_key, run.instance_count) for run in plan.runs]
    # Each drawn actor is in exactly one run, the runs grouped by the key given.
    assert sum(count for _, _, count in runs) == plan.stats.actors_drawn == len(actors)
    names = [material.shader.name for material, _, _ in runs]
    assert names == sorted(names)
    assert [run.first_instance for run in plan.runs] == \
        list(np.cumsum([0] + [count for _, _, count in runs[:-1]]))
    assert len(plan.actor_bytes) == ACTOR_DTYPE.itemsize * len(actors)


# --- bounded caches ---


def test_a_resize_keeps_one_target_per_format_and_msaa(library: Library) -> None:
    require_adapter()
    with Renderer(isolate=False) as fresh:
        actors = [box(Material(library.shaders["Toon"]))]
        fresh.render(FLAT, actors, 16, 16)
        once = live_gpu_objects()
        for size in (24, 40, 17, 64):
            fresh.render(FLAT, actors, size, size)
        resized = live_gpu_objects()
        assert resized["Texture"] == once["Texture"]  # the old sizes were released
        for size in (24, 48):
            fresh.render(FLAT, actors, size, size, msaa=4)
        # MSAA: its color, resolve and depth textures, once, at the last size.
        assert live_gpu_objects()["Texture"] == once["Texture"] + 3
        counts = fresh.gpu_object_counts()
        assert (counts["targets"], counts["depth_buffers"]) == (2, 2)


@pytest.mark.parametrize("binding", ["batched", "per-material"])
def test_released_materials_free_their_gpu_objects(library: Library, binding: str) -> None:
    require_adapter()
    with Renderer(isolate=False, binding=binding) as fresh:
        kept = box(Material(library.shaders["Phong"]), "box:None")
        only_here = shader(name="OnlyHere")  # no other object keeps this shader
        doomed = [box(Material(only_here), "box:doomed") for _ in range(5)]
        for actor in doomed:
            actor.mesh = builtin_mesh("box")  # one MeshData of their own
        fresh.render(FLAT, [kept, *doomed], 16, 16)
        fresh.render(FLAT, [kept], 16, 16)  # the actor buffer is large enough already
        before, cached = live_gpu_objects(), fresh.gpu_object_counts()
        del doomed, actor, only_here
        after, left = live_gpu_objects(), fresh.gpu_object_counts()
        # Five materials' uniform buffers and bind groups (batched: their one array and
        # its bind group), the mesh's vertex and index buffers, and the shader's module and
        # pipeline.
        groups = 1 if binding == "batched" else 5
        assert before["Buffer"] - after["Buffer"] == groups + 2
        assert before["BindGroup"] - after["BindGroup"] == groups
        assert before["RenderPipeline"] - after["RenderPipeline"] == 1
        assert before["ShaderModule"] - after["ShaderModule"] == 1
        assert {name: cached[name] - left[name] for name in
                ("materials", "meshes", "shaders", "programs", "pipelines")} == \
            {"materials": 5, "meshes": 1, "shaders": 1, "programs": 1, "pipelines": 1}
        # What is still referenced still draws.
        assert fresh.render(FLAT, [kept], 16, 16).stats.pipelines_compiled == 0


# --- compiling outside the frame ---


class DeferredCompiler:
    """IsolatedCompiler's non-blocking API over a real worker, answering only when told:
    makes "still compiling" deterministic while the answers stay naga's own."""

    def __init__(self) -> None:
        self.real = IsolatedCompiler()
        self.submitted: dict[int, AssembledShader] = {}
        self.answers: dict[int, list[Diagnostic]] = {}

    def submit(self, assembled: AssembledShader) -> int:
        request = len(self.submitted) + len(self.answers) + 1
        self.submitted[request] = assembled
        return request

    def answer(self) -> None:
        for request, assembled in self.submitted.items():
            self.answers[request] = self.real.compile(assembled)
        self.submitted.clear()

    def result(self, request_id: int) -> list[Diagnostic] | None:
        return self.answers.pop(request_id, None)

    def wait(self, request_id: int, timeout: float | None = None) -> list[Diagnostic] | None:
        self.answer()
        return self.result(request_id)

    def compile(self, assembled: AssembledShader) -> list[Diagnostic]:
        return self.real.compile(assembled)

    def discard(self, request_id: int) -> None:
        self.submitted.pop(request_id, None)
        self.answers.pop(request_id, None)

    def close(self) -> None:
        self.real.close()


@pytest.fixture
def deferred() -> Iterator[tuple[Renderer, DeferredCompiler]]:
    require_adapter()
    compiler = DeferredCompiler()
    with Renderer(background=True, compiler=compiler) as background:
        yield background, compiler
    compiler.close()


def test_a_broken_new_version_keeps_drawing_the_last_good_one(
        deferred: tuple[Renderer, DeferredCompiler]) -> None:
    renderer, compiler = deferred
    material = Material(shader())
    actors = [box(material)]
    pixel, stats = center(renderer, actors)
    assert pixel == list(FALLBACK_COLOR)  # nothing good yet: magenta, and said so
    assert (stats.shaders_pending, stats.fallback_draws, stats.stale_draws) == (1, 1, 0)
    compiler.answer()
    pixel, stats = center(renderer, actors)
    assert pixel == RED
    assert (stats.shaders_pending, stats.fallback_draws, stats.stale_draws) == (0, 0, 0)

    # A new version that moves Base in the block and does not compile. Its bytes are
    # never written into the buffer the old pipeline reads.
    broken = shader("float extra {0.5}\n color Base {0, 1, 0, 1}", UNKNOWN_VARIABLE)
    material.set_shader(broken)
    material["Base"] = BLUE
    pixel, stats = center(renderer, actors)
    assert pixel == RED
    assert (stats.shaders_pending, stats.stale_draws, stats.material_bytes) == (1, 1, 0)
    compiler.answer()
    pixel, stats = center(renderer, actors)
    assert pixel == RED
    assert (stats.shaders_failed, stats.shaders_pending, stats.stale_draws) == (1, 0, 1)
    (error,) = renderer.shader_errors["Tint"]
    assert "unknown variable 'undefinedThing'" in error.message
    line = broken.source.text.splitlines()[error.line - 1]  # at the user's own text
    assert line[error.col - 1:].startswith("undefinedThing")

    # The fix: drawn once compiled, with the values written meanwhile (set_shader keeps
    # Base, BLUE), and the error is gone.
    material.set_shader(shader("float extra {0.5}\n color Base {0, 1, 0, 1}"))
    assert center(renderer, actors)[0] == RED  # still the last good one meanwhile
    compiler.answer()
    pixel, stats = center(renderer, actors)
    assert pixel == BLUE and stats.stale_draws == 0 and stats.shaders_failed == 0
    assert "Tint" not in renderer.shader_errors


def test_a_new_material_uses_the_last_good_version_of_its_shaders_name(
        deferred: tuple[Renderer, DeferredCompiler]) -> None:
    renderer, compiler = deferred
    first = Material(shader())
    center(renderer, [box(first)])
    compiler.answer()
    assert center(renderer, [box(first)])[0] == RED
    # Another version with the same block layout, still compiling: a new material of it
    # draws through the good version's pipeline, with its own values.
    newer = Material(shader(method="color MainShader() { return material.Base * 0.5; }"))
    newer["Base"] = BLUE
    pixel, stats = center(renderer, [box(newer)])
    assert pixel == BLUE and stats.stale_draws == 1 and stats.fallback_draws == 0
    compiler.answer()
    assert center(renderer, [box(newer)])[0] == [0.0, 0.0, 0.5, 0.5]


def test_a_material_with_no_good_version_draws_magenta(
        deferred: tuple[Renderer, DeferredCompiler]) -> None:
    renderer, compiler = deferred
    broken, fine = Material(shader(method=UNKNOWN_VARIABLE, name="Broken")), \
        Material(shader(properties="color Base {0, 0, 1, 1}", name="Fine"))
    actors = [box(broken), RenderActor("top", builtin_mesh("box"), "box:None", fine,
                                       position=(0.0, 0.9, 1.0), scale=(0.1, 0.1, 0.1))]
    center(renderer, actors)
    compiler.answer()
    frame = renderer.render(FLAT, actors, 16, 16)
    assert frame.image[8, 8].tolist() == list(FALLBACK_COLOR)
    assert frame.image[1, 8].tolist() == BLUE  # the shader that compiled is drawn
    assert (frame.stats.fallback_draws, frame.stats.shaders_failed) == (1, 1)
    assert renderer.shader_errors["Broken"] and "Fine" not in renderer.shader_errors


@pytest.mark.skipif(not hasattr(IsolatedCompiler, "submit"),
                    reason="IsolatedCompiler has no non-blocking API yet")
def test_background_compiles_with_the_real_worker() -> None:
    require_adapter()
    material = Material(shader())
    actors = [box(material)]
    with Renderer(background=True) as renderer:
        pixel, stats = center(renderer, actors)
        # The first frame did not wait: drawn as the fallback unless the worker was fast.
        assert pixel == (list(FALLBACK_COLOR) if stats.shaders_pending else RED)
        assert renderer.wait_for_shaders(timeout=120)
        assert center(renderer, actors)[0] == RED
        material.set_shader(shader(method=UNKNOWN_VARIABLE))
        center(renderer, actors)
        assert renderer.wait_for_shaders(timeout=120)
        pixel, stats = center(renderer, actors)
        assert pixel == RED and stats.stale_draws == 1 and stats.shaders_failed == 1
        assert "undefinedThing" in renderer.shader_errors["Tint"][0].message


def test_blocking_render_command_exits_1_on_a_shader_error(tmp_path: Path) -> None:
    (tmp_path / "bad.shlb").write_text(TINT.format(name="Bad", properties="color Base",
                                                   method=UNKNOWN_VARIABLE) + "\n")
    scene = tmp_path / "scene.toml"
    scene.write_text('shaders = ["bad.shlb"]\n[materials.bad]\nshader = "Bad"\n'
                     '[[actors]]\nname = "a"\nmesh = "box"\nmaterial = "bad"\n')
    result = subprocess.run([sys.executable, "-m", "wgshlb", "render", str(scene), "-o",
                             str(tmp_path / "out.png")],
                            cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 1
    assert result.stderr.startswith(f"{tmp_path / 'bad.shlb'}:1:")
    assert "unknown variable 'undefinedThing'" in result.stderr
    assert not (tmp_path / "out.png").exists()
