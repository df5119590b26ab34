// The VAO++ main pass (pipeline.compute_vao's sample loop). Out: r = raw visibility (composited
// with FUSE_COMPOSITE, when no blur follows), g = samples used, b = 1 where the pixel was culled.
// Variants: ORTHO, HAS_NORMAL, ADAPTIVE, CULLING (schema id), DEPTH_RANGE_CHECK, OFFSCREEN.
// Includes vaopp_normals.glsl (and vaopp_composite.glsl with FUSE_COMPOSITE).

vec4 pass_main(ivec2 px)
{
  float z0 = texelFetch(depth_tx, px, 0).r;
  if (!is_valid_depth(z0)) {
    return vec4(1.0, 0.0, 0.0, 0.0);  // invalid pixel: AO 1, no samples
  }
  vec4 sph = pixel_sphere(px, z0);
  float r_px = projected_radius_px(sph.z, sph.w, P.f_min, IS_ORTHO);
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
  float vis = 1.0;
  if (run) {
    vis = vao_visibility(depth_tx, samples_tx, sph.xyz, sph.w, count, sample_set_row(count, px));
  }
  else {
    count = 0;
  }
#ifdef FUSE_COMPOSITE
  vis = composite(px, vis);
#endif
  return vec4(vis, float(count), culled ? 1.0 : 0.0, 0.0);
}
