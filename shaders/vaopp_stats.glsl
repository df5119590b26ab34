// Statistics reduction: one invocation per STATS_TILE x STATS_TILE tile of the main pass output
// (many small tiles keep every core busy; one row per invocation left most of them idle).
// Out: r = samples used, g = valid pixels, b = culled valid pixels, a = reconstructed normals.
// Per-tile sums are integers below 2^24: exact in float32 (the host sums tiles in float64).

vec4 pass_main(ivec2 tile)
{
  vec4 acc = vec4(0.0);
  ivec2 lo = tile * STATS_TILE;
  ivec2 hi = min(lo + STATS_TILE, ivec2(P.width, P.height));
  for (int y = lo.y; y < hi.y; y++) {
    for (int x = lo.x; x < hi.x; x++) {
      ivec2 q = ivec2(x, y);
      if (!is_valid_depth(texelFetch(depth_tx, q, 0).r)) {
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
  }
  return acc;
}
