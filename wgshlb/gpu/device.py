"""Choosing the wgpu adapter: a hardware one when there is one, lavapipe otherwise."""

from __future__ import annotations

import os

import wgpu

INSTALL_HINT = (
    "no Vulkan adapter found: install a Vulkan driver "
    "(Debian/Ubuntu: apt-get install mesa-vulkan-drivers for the lavapipe software driver)"
)


class NoAdapterError(RuntimeError):
    pass


def _adapter_name(adapter: wgpu.GPUAdapter) -> str:
    info = adapter.info
    return f"{info.get('device', '')} {info.get('description', '')}".strip()


def choose_adapter() -> wgpu.GPUAdapter:
    """A Vulkan adapter: WGSHLB_ADAPTER (a substring of the name) picks one; else
    hardware before CPU (lavapipe)."""
    try:
        found = wgpu.gpu.enumerate_adapters_sync()
    except RuntimeError as error:
        raise NoAdapterError(INSTALL_HINT) from error
    # Vulkan only: without a Vulkan driver wgpu offers an OpenGL adapter, on which the
    # renderer's float targets are not renderable.
    adapters = [a for a in found if a.info.get("backend_type") == "Vulkan"]
    if not adapters:
        raise NoAdapterError(INSTALL_HINT)
    wanted = os.environ.get("WGSHLB_ADAPTER", "").strip().lower()
    if wanted:
        for adapter in adapters:
            if wanted in _adapter_name(adapter).lower():
                return adapter
        names = "; ".join(_adapter_name(a) for a in adapters)
        raise NoAdapterError(f"WGSHLB_ADAPTER={wanted!r} matches no adapter (found: {names})")
    hardware = [a for a in adapters if a.info.get("adapter_type") != "CPU"]
    return (hardware or adapters)[0]


def request_device() -> wgpu.GPUDevice:
    return choose_adapter().request_device_sync()
