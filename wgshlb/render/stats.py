"""What a frame did, counted (FrameStats) and timed (FrameTimes): the numbers `--stats`
prints and the tests use to prove what a frame skipped."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class FrameStats:
    draws: int = 0
    instanced_groups: int = 0  # draws of more than one instance
    pipeline_switches: int = 0
    bind_group_switches: int = 0  # material bind groups set
    material_bytes: int = 0
    frame_bytes: int = 0  # camera and lights
    actor_bytes: int = 0
    texture_bytes: int = 0  # texels uploaded, every mip level
    textures_uploaded: int = 0  # GPU textures created (one per image, color space, mips)
    actors_drawn: int = 0
    actors_hidden: int = 0
    actors_culled: int = 0
    lights_sent: int = 0
    pipelines_compiled: int = 0
    # Background compilation (Renderer(background=True)); always 0 when compiling blocks.
    shaders_pending: int = 0  # shaders in view whose compile has not answered yet
    shaders_failed: int = 0  # shaders in view that did not compile (Renderer.shader_errors)
    stale_draws: int = 0  # draws with the last good version of their material's shader
    fallback_draws: int = 0  # draws with the magenta fallback: no good version at all

    @property
    def bytes_uploaded(self) -> int:
        return self.material_bytes + self.frame_bytes + self.actor_bytes + self.texture_bytes


@dataclass
class FrameTimes:
    """Seconds spent in each part of a frame."""

    update: float = 0.0  # culling, sorting, uploads, the draw plan
    encode: float = 0.0
    submit: float = 0.0
    gpu_readback: float = 0.0  # waiting for the GPU and copying the image back
    compile: float = 0.0  # compiling programs (programs.CompileClock), within the above
