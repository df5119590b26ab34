"""GPU resources and pass execution: textures from numpy, pooled outputs, readback.

Texel (x, y) of every texture here is image (column, row) with row 0 at the TOP, exactly the
numpy layout: arrays are uploaded and read back without flipping. Only the viewport (bottom-up
GL framebuffers) flips, at its boundary.
"""

from __future__ import annotations

import numpy as np

from .context import get_gpu
from .shaders import PassSpec, build

_CHANNELS = {"R32F": 1, "RG32F": 2, "RGBA32F": 4}


class Runner:
    """Holds textures, framebuffers, uniform buffers and batches between passes and calls.

    Outputs are pooled by (key, size, format): a second call at the same size allocates
    nothing. Uploaded ``gpu.types.Buffer`` objects share memory with their numpy arrays, so both
    are kept alive as long as the texture is.
    """

    def __init__(self) -> None:
        self.gpu = get_gpu()
        self._pool: dict[tuple, object] = {}
        self._uploads: dict[str, tuple] = {}
        self._fbs: dict[int, object] = {}
        self._ubos: dict[PassSpec, object] = {}
        self._batches: dict[int, object] = {}
        self.allocations = 0  # textures created (tests check reuse)

    # --- textures -------------------------------------------------------------------------
    def texture(self, key: str, size: tuple[int, int], fmt: str):
        k = (key, size, fmt)
        tex = self._pool.get(k)
        if tex is None:
            for old in [o for o in self._pool if o[0] == key]:
                self._fbs.pop(id(self._pool.pop(old)), None)  # a size change frees the old
            tex = self.gpu.types.GPUTexture(size, format=fmt)
            self.allocations += 1
            self._pool[k] = tex
        return tex

    def upload(self, key: str, array: np.ndarray, fmt: str | None = None):
        """H x W (x C) array -> GPUTexture of size (W, H). float32, C-contiguous."""
        a = np.ascontiguousarray(array, dtype=np.float32)
        h, w = a.shape[:2]
        c = 1 if a.ndim == 2 else a.shape[2]
        fmt = fmt or {1: "R32F", 2: "RG32F", 4: "RGBA32F"}[c]
        if _CHANNELS[fmt] != c:
            raise ValueError(f"upload {key}: {c} channels do not fit format {fmt}")
        buf = self.gpu.types.Buffer("FLOAT", a.size, a.ravel())
        tex = self.gpu.types.GPUTexture((w, h), format=fmt, data=buf)
        self.allocations += 1
        self._uploads[key] = (a, buf, tex)
        return tex

    def read(self, tex) -> np.ndarray:
        """Texture -> float32 H x W (1 channel) or H x W x C."""
        fmt = tex.format
        data = np.asarray(tex.read(), dtype=np.float32)
        if _CHANNELS.get(fmt, 4) == 1 and data.ndim == 3:
            data = data[..., 0]
        return data.reshape(tex.height, tex.width, *data.shape[2:])

    def sync(self, tex) -> None:
        """Wait until the pass that wrote ``tex`` has finished (the gpu module has no fences or
        timer queries): a one-pixel read through a framebuffer on the texture."""
        ent = self._fbs.get(id(tex))
        if ent is None:
            ent = (self.gpu.types.GPUFrameBuffer(color_slots=(tex,)), tex)
            self._fbs[id(tex)] = ent
        with ent[0].bind():
            ent[0].read_color(0, 0, 1, 1, 4, 0, "FLOAT")

    # --- passes ---------------------------------------------------------------------------
    def _ubo(self, spec: PassSpec, values: dict):
        data = spec.params.pack(values)
        ubo = self._ubos.get(spec)
        if ubo is None:
            ubo = self.gpu.types.GPUUniformBuf(data)
            self._ubos[spec] = ubo
        else:
            ubo.update(data)
        return ubo

    def run(self, spec: PassSpec, out_key: str, size: tuple[int, int], inputs: dict,
            params: dict | None = None, out=None):
        """Run one pass over an output of ``size`` = (W, H); returns the output texture."""
        gpu = self.gpu
        shader = build(spec)
        out = out if out is not None else self.texture(out_key, size, spec.out_format)
        ubo = self._ubo(spec, params or {}) if spec.params is not None else None
        w, h = size
        if spec.mode == "compute":
            shader.bind()
            try:
                self._bind_inputs(shader, spec, inputs, ubo, size)
                shader.image("out_img", out)
                gx, gy = spec.group
                gpu.compute.dispatch(shader, (w + gx - 1) // gx, (h + gy - 1) // gy, 1)
            finally:
                gpu.shader.unbind()
        else:
            fb = self._fbs.get(id(out))
            if fb is None:
                fb = gpu.types.GPUFrameBuffer(color_slots=(out,))
                self._fbs[id(out)] = (fb, out)
            else:
                fb = fb[0]
            batch = self._batch(shader)
            # Leave the caller's state as it was (the viewport runs these inside its own draw).
            blend, depth_test = gpu.state.blend_get(), gpu.state.depth_test_get()
            try:
                with fb.bind():
                    gpu.state.viewport_set(0, 0, w, h)
                    gpu.state.blend_set("NONE")
                    gpu.state.depth_test_set("NONE")
                    shader.bind()
                    self._bind_inputs(shader, spec, inputs, ubo, size)
                    batch.draw(shader)
            finally:
                gpu.state.blend_set(blend)
                gpu.state.depth_test_set(depth_test)
        return out

    def _bind_inputs(self, shader, spec: PassSpec, inputs: dict, ubo, size) -> None:
        missing = (set(spec.samplers) | set(spec.storage)) - inputs.keys()
        if missing:
            raise ValueError(f"pass {spec.entry} misses input(s) {', '.join(sorted(missing))}")
        for name in spec.samplers:
            shader.uniform_sampler(name, inputs[name])
        for name in spec.storage:
            shader.storage_block(name, inputs[name])
        if ubo is not None:
            shader.uniform_block(spec.params.instance, ubo)
        shader.uniform_int("out_size", size)

    def _batch(self, shader):
        b = self._batches.get(id(shader))
        if b is None:
            from gpu_extras.batch import batch_for_shader

            b = batch_for_shader(shader, "TRIS", {"pos": [(-1, -1), (3, -1), (-1, 3)]})
            self._batches[id(shader)] = (b, shader)
            return b
        return b[0]

    def free(self) -> None:
        """Drop every GPU resource held (the viewport calls this on disable)."""
        self._pool.clear()
        self._uploads.clear()
        self._fbs.clear()
        self._ubos.clear()
        self._batches.clear()
