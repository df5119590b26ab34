"""Access to Blender's ``gpu`` module: lazy import, headless initialisation, availability.

Nothing here imports bpy or gpu at module import time, so ``vaopp_addon.gpu`` can be imported
(and report "unavailable") in any Python, including one without bpy.
"""

from __future__ import annotations

import contextlib
import os
import sys

_STATE: dict[str, object] = {}


class GPUUnavailableError(RuntimeError):
    """No usable GPU context (no bpy, bpy 4.x in background mode, or initialisation failed)."""


def _init() -> object:
    """Import ``gpu`` and make sure a context exists; return the module or raise."""
    if "module" in _STATE:
        return _STATE["module"]
    if "error" in _STATE:
        raise GPUUnavailableError(str(_STATE["error"]))
    try:
        import bpy  # gpu is only importable once bpy is loaded
        import gpu
    except ImportError as exc:
        _STATE["error"] = f"Blender's gpu module is not importable ({exc.name or exc}): install bpy"
        raise GPUUnavailableError(str(_STATE["error"])) from exc
    try:
        gpu.platform.renderer_get()  # raises when no context exists yet
    except SystemError:
        init = getattr(gpu, "init", None) if bpy.app.background else None
        if init is None and not bpy.app.background:
            raise GPUUnavailableError("Blender has no GPU context here (a render thread, or "
                                      "Blender still starting up)") from None
        if init is None:
            # bpy 4.x has no gpu.init: its gpu module is unusable in background mode.
            _STATE["error"] = ("Blender's gpu module has no context in background mode and this "
                               "Blender has no gpu.init (needs bpy 5.x); use the numpy backend")
            raise GPUUnavailableError(str(_STATE["error"])) from None
        try:
            init()
            gpu.platform.renderer_get()
        except SystemError as exc:
            # Not cached: inside Blender a context may exist later (e.g. after start-up).
            raise GPUUnavailableError(f"gpu.init() failed: {exc}") from exc
    _STATE["module"] = gpu
    return gpu


def get_gpu():
    """The initialised ``gpu`` module; raises GPUUnavailableError with a one-line reason."""
    return _init()


def gpu_available() -> tuple[bool, str]:
    """(True, renderer string) when the GPU path can run here, else (False, reason)."""
    try:
        _init()
    except GPUUnavailableError as exc:
        return False, str(exc)
    return True, renderer()


def renderer() -> str:
    """The GL renderer string, e.g. 'llvmpipe (LLVM 15.0.6, 256 bits)'."""
    gpu = _init()
    return str(gpu.platform.renderer_get())


@contextlib.contextmanager
def silenced_fds():
    """Blender's C code prints EGL/Vulkan probing noise straight to fds 1 and 2 while a GPU
    context is made; callers that report the outcome in one line silence it with this."""
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:  # no real fds (embedded consoles): nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            os.dup2(null.fileno(), 2)
        yield
    finally:
        for fd, copy in zip((1, 2), saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)


def auto_gpu() -> tuple[bool, str]:
    """The Auto backend's choice: (True, renderer) when the GPU path can run here, else
    (False, reason), probed without Blender's start-up noise.

    A software OpenGL (Mesa llvmpipe) counts: it JIT-compiles the shaders to SIMD code on every
    core and was measured faster than the numpy path, with bit-identical AO (1920x1080, 2 cores,
    same process: default pipeline 0.72 s vs 0.91 s, plain VAO q16 0.62 s vs 1.05 s).
    """
    with silenced_fds():
        return gpu_available()
