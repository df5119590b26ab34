// Final mapping (presence, power, intensity), background to 1 and, with LUMINANCE, luminance
// sensitivity from color_tx (pipeline.compute_vao's composite stage).

vec4 pass_main(ivec2 px)
{
  if (texelFetch(prep_tx, px, 0).w >= DEPTH_BACKGROUND) {
    return vec4(1.0);  // background (numpy: where(valid, ao, 1), then lerp(1, 1, n) = 1)
  }
  float ao = final_mapping(texelFetch(ao_tx, px, 0).r, P.presence, P.power, P.intensity);
#ifdef LUMINANCE
  float y = luminance(texelFetch(color_tx, px, 0).rgb, P.lum_mode);
  ao = luminance_sensitivity(ao, y, P.lum_lo, P.lum_two_w, P.lum_softness);
#endif
  return vec4(clamp(ao, 0.0, 1.0));
}
