// Depth-aware low-pass filter (kernel.blur_basic / kernel.blur_enhanced). Variants:
// BLUR == BLUR_BASIC (3x3 box) or BLUR == BLUR_ENHANCED with BLUR_AXIS 0/1 (one separable
// Gaussian pass: 0 horizontal, 1 vertical; taps from kernel.gaussian_taps in taps_tx). Taps outside the image or on invalid pixels read
// OPEN_DEPTH and always fail the depth test, as numpy's constant padding does. With
// FUSE_COMPOSITE (the last blur pass) the composite stage runs here too (vaopp_composite.glsl).

float tap_depth(ivec2 q)
{
  if (q.x < 0 || q.y < 0 || q.x >= P.width || q.y >= P.height) {
    return OPEN_DEPTH;
  }
  return read_depth(depth_tx, q);
}

vec4 pass_main(ivec2 px)
{
  float dc = read_depth(depth_tx, px);
  if (dc >= DEPTH_BACKGROUND) {
    return vec4(1.0);
  }
  float ao;
  float acc = 0.0;
  float wsum = 0.0;
#if BLUR == BLUR_BASIC
  for (int dy = -1; dy <= 1; dy++) {
    for (int dx = -1; dx <= 1; dx++) {
      ivec2 q = px + ivec2(dx, dy);
      if (blur_weights_ok(tap_depth(q), dc, P.radius)) {
        acc += texelFetch(ao_tx, q, 0).r;
        wsum += 1.0;
      }
    }
  }
  ao = acc / max(wsum, 1.0);
#else
  int size = textureSize(taps_tx, 0).x;
  int r = size / 2;
  ivec2 axis_step = BLUR_AXIS == 0 ? ivec2(1, 0) : ivec2(0, 1);
  for (int i = 0; i < size; i++) {
    ivec2 q = px + axis_step * (i - r);
    if (blur_weights_ok(tap_depth(q), dc, P.radius)) {
      float k = texelFetch(taps_tx, ivec2(i, 0), 0).r;
      acc += k * texelFetch(ao_tx, q, 0).r;
      wsum += k;
    }
  }
  ao = acc / max(wsum, 1e-30);
#endif
#ifdef FUSE_COMPOSITE
  ao = composite(px, ao);
#endif
  return vec4(ao);
}
