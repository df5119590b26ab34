// Culling pre-pass, step 2: 1/16-resolution blocks. A block is culled only when its 2x2 cells
// and the ring of cells around them are all open (cells outside the image count as open).

vec4 pass_main(ivec2 block)
{
  ivec2 cells = textureSize(cell_tx, 0);
  for (int dy = -1; dy <= 2; dy++) {
    for (int dx = -1; dx <= 2; dx++) {
      ivec2 c = block * 2 + ivec2(dx, dy);
      if (c.x >= 0 && c.y >= 0 && c.x < cells.x && c.y < cells.y &&
          texelFetch(cell_tx, c, 0).r < 0.5) {
        return vec4(0.0);
      }
    }
  }
  return vec4(1.0);
}
