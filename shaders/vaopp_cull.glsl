// Culling pre-pass, step 1 (pipeline.cull_prepass): one invocation per 1/8-resolution cell.
// VAO with CULL_SAMPLES samples at the cell's representative pixel; 1 = saw no occlusion at all.
// A cell whose representative is background is open only when the whole cell is background.

vec4 pass_main(ivec2 cell)
{
  ivec2 rep = min(cell * CULL_BLOCK + CULL_BLOCK / 2, ivec2(P.width - 1, P.height - 1));
  if (texelFetch(prep_tx, rep, 0).w >= DEPTH_BACKGROUND) {
    ivec2 lo = cell * CULL_BLOCK;
    ivec2 hi = min(lo + CULL_BLOCK, ivec2(P.width, P.height));
    for (int y = lo.y; y < hi.y; y++) {
      for (int x = lo.x; x < hi.x; x++) {
        if (texelFetch(prep_tx, ivec2(x, y), 0).w < DEPTH_BACKGROUND) {
          return vec4(0.0);
        }
      }
    }
    return vec4(1.0);
  }
  vec4 sph = pixel_sphere(prep_tx, ray_tx, rep);
  float vis = vao_visibility(prep_tx, samples_tx, sph.xyz, sph.w, CULL_SAMPLES,
                             sample_set_row(CULL_SAMPLES, rep));
  return vec4(vis >= CULL_OPEN ? 1.0 : 0.0);
}
