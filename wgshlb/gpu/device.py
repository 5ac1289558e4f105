"""Choosing the wgpu adapter: a hardware one when there is one, lavapipe otherwise."""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
import threading
from collections.abc import Iterator

import wgpu
from wgpu.backends.wgpu_native._ffi import ffi

from wgshlb.gpu import ffi_types

# wgpu-py's descriptors cost cffi a parse each: the fast path saves most of a first frame.
ffi_types.install(ffi)

INSTALL_HINT = (
    "no Vulkan adapter found: install a Vulkan driver "
    "(Debian/Ubuntu: apt-get install mesa-vulkan-drivers for the lavapipe software driver)"
)


class NoAdapterError(RuntimeError):
    pass


def _adapter_name(adapter: wgpu.GPUAdapter) -> str:
    info = adapter.info
    return f"{info.get('device', '')} {info.get('description', '')}".strip()


def _quiet_mesa() -> None:
    """Mesa's WSI prints "XDG_RUNTIME_DIR is invalid" for every adapter it opens when the
    variable is unset, as on servers and in CI; offscreen rendering needs no such folder,
    so give it an empty private one."""
    current = os.environ.get("XDG_RUNTIME_DIR", "")
    if not current or not os.path.isdir(current):
        folder = os.path.join(tempfile.gettempdir(), f"wgshlb-runtime-{os.getuid()}")
        os.makedirs(folder, mode=0o700, exist_ok=True)
        os.environ["XDG_RUNTIME_DIR"] = folder


def choose_adapter() -> wgpu.GPUAdapter:
    """A Vulkan adapter: WGSHLB_ADAPTER (a substring of the name) picks one; else
    hardware before CPU (lavapipe)."""
    _quiet_mesa()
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


@contextlib.contextmanager
def deferred_interrupts() -> Iterator[None]:
    """Hold a Ctrl-C until the block is done. wgpu answers requests (a device, a buffer
    map) through cffi callbacks: a KeyboardInterrupt raised inside one can only be printed
    by cffi, as a traceback, while the request goes on. Here it is raised afterwards, in
    the caller's code. Only the main thread receives signals."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


def request_device() -> wgpu.GPUDevice:
    with deferred_interrupts():
        return choose_adapter().request_device_sync()
