// Culling pre-pass, step 1 (pipeline.cull_prepass): one invocation per 1/8-resolution cell.
// VAO with CULL_SAMPLES samples at the cell's representative pixel; 1 = saw no occlusion at all.
// A cell whose representative is background is open only when the whole cell is background.
// Includes vaopp_normals.glsl.

vec4 pass_main(ivec2 cell)
{
  ivec2 rep = min(cell * CULL_BLOCK + CULL_BLOCK / 2, ivec2(P.width - 1, P.height - 1));
  float z0 = texelFetch(depth_tx, rep, 0).r;
  if (!is_valid_depth(z0)) {
    ivec2 lo = cell * CULL_BLOCK;
    ivec2 hi = min(lo + CULL_BLOCK, ivec2(P.width, P.height));
    for (int y = lo.y; y < hi.y; y++) {
      for (int x = lo.x; x < hi.x; x++) {
        if (is_valid_depth(texelFetch(depth_tx, ivec2(x, y), 0).r)) {
          return vec4(0.0);
        }
      }
    }
    return vec4(1.0);
  }
  vec4 sph = pixel_sphere(rep, z0);
  float vis = vao_visibility(depth_tx, samples_tx, sph.xyz, sph.w, CULL_SAMPLES,
                             sample_set_row(CULL_SAMPLES, rep));
  return vec4(vis >= CULL_OPEN ? 1.0 : 0.0);
}
