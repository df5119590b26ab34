"""The GLSL library's contract with the numpy core, checked without a GPU: the mirrored functions
exist under the core's names, constants are generated (never hand-copied), and the GPU path
reports why it is unavailable instead of failing later."""

import re
import sys

import numpy as np
import pytest

from vaopp_addon.core import kernel as K
from vaopp_addon.core import pipeline as CP
from vaopp_addon.core.samples import rotated_sets
from vaopp_addon.core.settings import SAMPLE_COUNTS, SCHEMA
from vaopp_addon.gpu import gpu_available, shaders
from vaopp_addon.gpu.pipeline import PARAMS, core_constants, ray_table, sample_table

LIB = shaders.read_source(shaders.LIBRARY)
ALL_GLSL = "\n".join(p.read_text() for p in sorted(shaders.SHADER_DIR.glob("*.glsl")))

# kernel.py / pipeline.py functions and their GLSL twins (same name, same math).
MIRRORED = ("is_valid_depth", "orient_normals", "tangent_sphere", "projected_radius_px",
            "adaptive_sample_count", "depth_tolerance", "thickness_falloff", "pipe_free_length",
            "pixel_ray", "pipe_segment", "blur_weights_ok", "final_mapping", "luminance",
            "luminance_sensitivity", "read_depth_buffer", "vao_visibility")


@pytest.mark.parametrize("name", MIRRORED)
def test_mirrored_functions_exist_in_both(name):
    assert hasattr(K, name) or hasattr(CP, name), name
    assert re.search(rf"\b(float|vec2|vec3|vec4|int|bool)\s+{name}\s*\(", LIB), name


def test_normal_reconstruction_is_mirrored():
    assert hasattr(K, "reconstruct_normals")
    assert re.search(r"\bvec3\s+reconstruct_normals\s*\(", ALL_GLSL)


def test_constants_are_generated_not_copied():
    consts = dict(core_constants())
    assert consts["DEPTH_BACKGROUND"] == K.DEPTH_BACKGROUND
    assert consts["OPEN_DEPTH"] == K.OPEN_DEPTH and consts["CULL_BLOCK"] == CP.CULL_BLOCK
    assert consts["CULL_OPEN"] == CP.CULL_OPEN and consts["CULL_SAMPLES"] == CP.CULL_SAMPLES
    # The shader files themselves hold none of these numbers.
    for literal in ("1e9", "1e+09", "1e20", "1e+20", "0.99999", "1e-07"):
        assert literal not in ALL_GLSL, literal
    text = shaders.constants_glsl(dict(core_constants()))
    for p in SCHEMA:
        if p.kind == "enum":
            for i, (ident, _, _) in enumerate(p.items):
                assert f"#define {p.name.upper()}_{ident} {i}\n" in text
                assert shaders.enum_index(p.name, ident) == i


def test_sample_table_holds_every_rotated_set():
    tab = sample_table()
    assert tab.dtype == np.float32
    for k, n in enumerate(SAMPLE_COUNTS):
        assert np.array_equal(tab[9 * k:9 * k + 9, :n], rotated_sets(n))
        assert not tab[9 * k:9 * k + 9, n:].any()


def test_ray_table_matches_the_core_positions():
    from vaopp_addon.core.camera import view_positions
    from vaopp_addon.core.testscenes import perspective

    cam = perspective((1, -3, 2), (0, 0, 0), 37, 21, lens=24, shift_x=0.1)
    w, h = 37, 21
    tab = ray_table(w, h, *cam.intrinsics(w, h))
    pos = view_positions(np.ones((h, w), np.float32), cam)
    assert np.array_equal(tab[0, 1:w + 1, 0], pos[0, :, 0])
    assert np.array_equal(tab[0, 1:h + 1, 1], pos[:, 0, 1])


def test_uniform_block_is_scalars_padded_to_16_bytes():
    data = PARAMS.pack({f.name: 1 for f in PARAMS.fields})
    assert len(data) % 16 == 0 and len(data) // 4 >= len(PARAMS.fields)
    with pytest.raises(shaders.ShaderError, match="misses"):
        PARAMS.pack({})


def test_variant_defines_cannot_shadow_generated_constants():
    spec = shaders.PassSpec("vaopp_blur.glsl", ("prep_tx",), defines=(("BLUR_BASIC", "1"),))
    ok, _ = gpu_available()
    if not ok:
        pytest.skip("building needs a GPU context")
    with pytest.raises(shaders.ShaderError, match="clash"):
        shaders.build(spec)


def test_unavailable_gpu_gives_a_reason():
    ok, why = gpu_available()
    assert isinstance(why, str) and why
    if "bpy" in sys.modules:
        import bpy

        if bpy.app.version < (5, 0, 0):  # bpy 4.2: no gpu.init, no context in background
            assert not ok and "gpu.init" in why
        elif ok:
            assert why == shaders_renderer()


def shaders_renderer():
    from vaopp_addon.gpu.context import renderer

    return renderer()


def test_missing_shader_file_is_a_clear_error():
    with pytest.raises(shaders.ShaderError, match="cannot be read"):
        shaders.read_source("no_such_pass.glsl")
