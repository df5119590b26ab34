"""The GPU path: VAO++ in GLSL through Blender's ``gpu`` module (bpy 5.x headless, or inside
Blender). Importing this package needs neither bpy nor a GPU; ``gpu_available()`` says whether
the path can run here and why not."""

from .context import GPUUnavailableError, auto_gpu, gpu_available, silenced_fds


def compute_vao_gpu(*args, **kwargs):
    """Same signature and result as ``vaopp_addon.core.compute_vao``; stats["backend"] is "gpu".
    Raises GPUUnavailableError (one-line reason) when no GPU context can be made."""
    from .pipeline import compute_vao_gpu as _impl

    return _impl(*args, **kwargs)


__all__ = ["GPUUnavailableError", "auto_gpu", "compute_vao_gpu", "gpu_available", "silenced_fds"]
