// Viewport overlay: premultiplied tint with alpha 1 - AO over the viewport's overlay layer, so
// the scene below ends up scene * AO + tint * (1 - AO). The AO texture is top-down; the
// framebuffer is bottom-up (gl_FragCoord relative to the region's viewport origin).

void main()
{
  ivec2 p = ivec2(gl_FragCoord.xy) - view_origin;
  ivec2 size = textureSize(ao_tx, 0);
  float ao = texelFetch(ao_tx, ivec2(p.x, size.y - 1 - p.y), 0).r;
  float a = 1.0 - clamp(ao, 0.0, 1.0);
  frag_out = vec4(tint * a, a);
}
