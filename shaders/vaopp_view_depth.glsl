// Viewport: the GL depth buffer (window z in [0, 1], rows bottom-up, read into raw_depth) to
// linear view depth (distance along the view axis, as Blender's Depth pass), rows top-down.
// The far plane (z = 1: nothing drawn) becomes Blender's background depth.
// Perspective: d = P23 / (ndc + P22); orthographic: d = (P23 - ndc) / P22 (P = window matrix).

vec4 pass_main(ivec2 px)
{
  int src_row = P.height - 1 - px.y;
#ifdef RAW_TEXTURE
  float zw = texelFetch(raw_tx, ivec2(px.x, src_row), 0).r;  // Blender 4.2: no storage buffers
#else
  float zw = raw_depth[src_row * P.width + px.x];
#endif
  if (zw >= 1.0) {
    return vec4(VIEW_BACKGROUND);
  }
  float ndc = 2.0 * zw - 1.0;
#ifdef ORTHO
  return vec4((P.view_p23 - ndc) / P.view_p22);
#else
  return vec4(P.view_p23 / (ndc + P.view_p22));
#endif
}
