// The composite stage (pipeline.compute_vao after the blur): final mapping (presence, power,
// intensity) and, with LUMINANCE, luminance sensitivity from color_tx. Included by whichever pass
// runs last (the VAO pass when the blur is off, else the last blur pass): one full-screen pass
// fewer. For valid pixels only; the callers give background 1.

float composite(ivec2 px, float ao)
{
  float a = final_mapping(ao, P.presence, P.power, P.intensity);
#ifdef LUMINANCE
  float y = luminance(texelFetch(color_tx, px, 0).rgb, P.lum_mode);
  a = luminance_sensitivity(a, y, P.lum_lo, P.lum_two_w, P.lum_softness);
#endif
  return clamp(a, 0.0, 1.0);
}
