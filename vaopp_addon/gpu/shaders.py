"""GLSL sources: the library in ``shaders/``, generated constants, and the compile cache.

Every pass is one thin entry file in ``shaders/`` that defines ``vec4 pass_main(ivec2 px)``
on top of ``vaopp_lib.glsl`` (the math, function by function under the numpy core's names) and
the library parts it needs (``vaopp_normals.glsl``, ``vaopp_composite.glsl``).
Here the entry is wrapped either as a compute shader (image store) or as a fragment shader
(full-screen triangle); variants are ``#define``s. Constants come from the settings schema and
the core's kernel module, never copied by hand. Blender's GLSL has no ``#include``, so sources are
concatenated here; compile errors name the pass and variant.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..core import settings as _settings

SHADER_DIR = Path(__file__).resolve().parents[2] / "shaders"
LIBRARY = "vaopp_lib.glsl"


class ShaderError(RuntimeError):
    """A GLSL source is missing or failed to compile (message names the pass and variant)."""


def read_source(name: str) -> str:
    path = SHADER_DIR / name
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ShaderError(f"shader source {path} cannot be read: {exc.strerror}") from exc


def _glsl_float(x: float) -> str:
    r = repr(float(x))
    return r if ("e" in r or "." in r) else r + ".0"


def schema_defines() -> list[tuple[str, str]]:
    """``#define``s generated from the settings schema: enum ids (index in the schema's items)
    and the sample-set sizes. Host code maps a Settings value to the same integers with
    ``enum_index`` so host and shader cannot drift apart."""
    out: list[tuple[str, str]] = []
    for p in _settings.SCHEMA:
        if p.kind == "enum":
            for i, (ident, _label, _desc) in enumerate(p.items):
                out.append((f"{p.name.upper()}_{ident}", str(i)))
    out.append(("SAMPLE_COUNT_MAX", str(max(_settings.SAMPLE_COUNTS))))
    return out


def enum_index(param: str, value: str) -> int:
    items = [i[0] for i in _settings.PARAMS[param].items]
    return items.index(value)


def constants_glsl(extra: dict[str, float] | None = None) -> str:
    """The generated constants block (schema enums + any numeric constants from the core)."""
    lines = [f"#define {k} {v}" for k, v in schema_defines()]
    for k, v in (extra or {}).items():
        lines.append(f"#define {k} {_glsl_float(v) if isinstance(v, float) else v}")
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class Field:
    name: str
    kind: str  # "float" or "int"


@dataclass(frozen=True)
class ParamBlock:
    """A uniform block of scalars only: std140 packs consecutive scalars at 4-byte steps (no
    vec3 or array padding to get wrong); the struct is padded to 16 bytes."""

    fields: tuple[Field, ...]
    type_name: str = "VaoParams"
    instance: str = "P"

    def typedef(self) -> str:
        body = "".join(f"  {f.kind} {f.name};\n" for f in self.fields)
        pad = (-len(self.fields)) % 4
        body += "".join(f"  float _pad{i};\n" for i in range(pad))
        return f"struct {self.type_name} {{\n{body}}};\n"

    def pack(self, values: dict[str, float]) -> bytes:
        import numpy as np

        missing = {f.name for f in self.fields} - values.keys()
        if missing:
            raise ShaderError(f"uniform block {self.type_name} misses {', '.join(sorted(missing))}")
        n = len(self.fields) + (-len(self.fields)) % 4
        raw = np.zeros(n, np.float32)
        ints = raw.view(np.int32)
        for i, f in enumerate(self.fields):
            if f.kind == "int":
                ints[i] = int(values[f.name])
            else:
                raw[i] = np.float32(values[f.name])
        return raw.tobytes()


@dataclass(frozen=True)
class PassSpec:
    """One pass: its entry file, inputs and output format; ``mode`` 'compute' or 'fragment'."""

    entry: str
    samplers: tuple[str, ...]
    includes: tuple[str, ...] = ()  # library parts between vaopp_lib.glsl and the entry
    storage: tuple[str, ...] = ()  # read-only float[] storage buffers (viewport depth upload)
    out_format: str = "RGBA32F"
    defines: tuple[tuple[str, str], ...] = ()
    mode: str = "compute"
    group: tuple[int, int] = (8, 8)
    params: ParamBlock | None = None
    extra_constants: tuple[tuple[str, float], ...] = field(default=())


_VERTEX = """
void main() {
  gl_Position = vec4(pos, 0.0, 1.0);
}
"""

_FRAGMENT_MAIN = """
void main() {
  ivec2 px = ivec2(gl_FragCoord.xy);
  if (px.x >= out_size.x || px.y >= out_size.y) {  /* keeps out_size live, as in compute */
    discard;
  }
  frag_out = pass_main(px);
}
"""

_COMPUTE_MAIN = """
void main() {
  ivec2 px = ivec2(gl_GlobalInvocationID.xy);
  if (px.x >= out_size.x || px.y >= out_size.y) {
    return;
  }
  imageStore(out_img, px, pass_main(px));
}
"""

_CACHE: dict[PassSpec, object] = {}


def pass_source(spec: PassSpec) -> str:
    """The GLSL body (constants + library + entry) shared by both wrappers."""
    parts = [LIBRARY, *spec.includes, spec.entry]
    return constants_glsl(dict(spec.extra_constants)) + "\n".join(read_source(p) for p in parts)


def build(spec: PassSpec):
    """Compile (once per spec) and return the GPUShader."""
    if spec in _CACHE:
        return _CACHE[spec]
    from .context import get_gpu

    gpu = get_gpu()
    generated = {k for k, _ in schema_defines()} | {k for k, _ in spec.extra_constants}
    clash = generated & {k for k, _ in spec.defines}
    if clash:  # a variant named like a generated constant silently redefines it
        raise ShaderError(f"pass {spec.entry}: variant define(s) {', '.join(sorted(clash))} "
                          "clash with generated constants")
    info = gpu.types.GPUShaderCreateInfo()
    for k, v in spec.defines:
        info.define(k, v)
    if spec.params is not None:
        info.typedef_source(spec.params.typedef())
        info.uniform_buf(0, spec.params.type_name, spec.params.instance)
    for slot, name in enumerate(spec.samplers):
        info.sampler(slot, "FLOAT_2D", name)
    for slot, name in enumerate(spec.storage):
        info.storage_buf(slot, "float", f"{name}[]", qualifiers={"READ"})
    info.push_constant("IVEC2", "out_size")
    body = pass_source(spec)
    if spec.mode == "compute":
        info.local_group_size(spec.group[0], spec.group[1], 1)
        info.image(0, spec.out_format, "FLOAT_2D", "out_img", qualifiers={"WRITE"})
        info.compute_source(body + _COMPUTE_MAIN)
    elif spec.mode == "fragment":
        info.vertex_in(0, "VEC2", "pos")
        info.fragment_out(0, "VEC4", "frag_out")
        info.vertex_source(_VERTEX)
        info.fragment_source(body + _FRAGMENT_MAIN)
    else:
        raise ShaderError(f"pass mode {spec.mode!r} is not 'compute' or 'fragment'")
    try:
        shader = gpu.shader.create_from_info(info)
    except Exception as exc:  # Blender raises a bare Exception and logs the GLSL error
        variant = ", ".join(f"{k}={v}" for k, v in spec.defines) or "no defines"
        raise ShaderError(f"GLSL pass {spec.entry} ({spec.mode}, {variant}) failed to compile; "
                          "the GL error is in Blender's console output") from exc
    _CACHE[spec] = shader
    return shader


def clear_cache() -> None:
    _CACHE.clear()
