// The VAO++ main pass (pipeline.compute_vao's sample loop). Out: r = raw visibility, g = samples
// used, b = 1 where the pixel was culled (for the statistics).
// Variants: ORTHO, ADAPTIVE, CULLING (schema id), DEPTH_RANGE_CHECK, OFFSCREEN.

vec4 pass_main(ivec2 px)
{
  if (texelFetch(prep_tx, px, 0).w >= DEPTH_BACKGROUND) {
    return vec4(1.0, 0.0, 0.0, 0.0);  // invalid pixel: AO 1, no samples
  }
  vec4 sph = pixel_sphere(prep_tx, ray_tx, px);
#ifdef ORTHO
  float r_px = projected_radius_px(sph.z, sph.w, P.f_min, true);
#else
  float r_px = projected_radius_px(sph.z, sph.w, P.f_min, false);
#endif
  bool is_active = r_px >= P.cutoff_px;
#ifdef ADAPTIVE
  int count = adaptive_sample_count(r_px, P.quality, P.adaptive_min_px);
#else
  int count = P.quality;
#endif
  bool culled = false;
#if CULLING != CULLING_OFF
  culled = texelFetch(block_tx, px / (2 * CULL_BLOCK), 0).r > 0.5;
#endif
#if CULLING == CULLING_CAREFUL
  if (culled) {
    count = min(count, P.culling_samples);
  }
#endif
  bool run = is_active;
#if CULLING == CULLING_GREEDY
  run = run && !culled;
#endif
  float cflag = culled ? 1.0 : 0.0;
  if (!run) {
    return vec4(1.0, 0.0, cflag, 0.0);
  }
  float vis = vao_visibility(prep_tx, samples_tx, sph.xyz, sph.w, count,
                             sample_set_row(count, px));
  return vec4(vis, float(count), cflag, 0.0);
}
