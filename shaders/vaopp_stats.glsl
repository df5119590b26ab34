// Statistics reduction: one invocation per row of the main pass output.
// Out: r = samples used, g = valid pixels, b = culled valid pixels, a = reconstructed normals.
// Sums of integers below 2^24 are exact in float32.

vec4 pass_main(ivec2 px)
{
  int row = px.y;
  vec4 acc = vec4(0.0);
  for (int x = 0; x < P.width; x++) {
    ivec2 q = ivec2(x, row);
    if (texelFetch(prep_tx, q, 0).w >= DEPTH_BACKGROUND) {
      continue;
    }
    vec4 v = texelFetch(vao_tx, q, 0);
    acc.r += v.g;
    acc.g += 1.0;
    acc.b += v.b;
#ifdef HAS_NORMAL
    vec3 nw = texelFetch(normal_tx, q, 0).xyz;
    float ln = sqrt(nw.x * nw.x + nw.y * nw.y + nw.z * nw.z);
    acc.a += (is_finite(ln) && ln > 1e-3) ? 0.0 : 1.0;
#else
    acc.a += 1.0;
#endif
  }
  return acc;
}
