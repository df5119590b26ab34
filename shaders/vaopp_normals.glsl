// Per-pixel view normals and tangent spheres (kernel.prepare_normals, kernel.reconstruct_normals,
// kernel.tangent_sphere), included by the passes that need a pixel's sphere (cull, vao). Uses the
// pass's depth_tx (R32F raw depth), ray_tx and, with HAS_NORMAL, normal_tx (world Normal pass).
// Computed where needed rather than in a pass of its own: a full-screen pass costs more than the
// few fetches it would save.

#ifdef ORTHO
#  define IS_ORTHO true
#else
#  define IS_ORTHO false
#endif

bool depth_at(ivec2 q, out float z)
{
  if (q.x < 0 || q.y < 0 || q.x >= P.width || q.y >= P.height) {
    return false;
  }
  z = texelFetch(depth_tx, q, 0).r;
  return is_valid_depth(z);
}

// One axis of kernel.reconstruct_normals.side_diff: the side (+1 or -1) whose depth continues
// the surface best; returns false when neither side has a valid neighbour.
bool side_diff(ivec2 px, ivec2 dir, float z0, vec3 p0, out vec3 d)
{
  float zf, zff, zb, zbb;
  bool hf = depth_at(px + dir, zf);
  bool hb = depth_at(px - dir, zb);
  bool hff = depth_at(px + 2 * dir, zff);
  bool hbb = depth_at(px - 2 * dir, zbb);
  // Extrapolation error of each side; one-pixel difference * 4 when the second is missing.
  float ef = hf ? (hff ? abs(2.0 * zf - zff - z0) : abs(zf - z0) * 4.0) : 0.0;
  float eb = hb ? (hbb ? abs(2.0 * zb - zbb - z0) : abs(zb - z0) * 4.0) : 0.0;
  bool use_f;
  if (hf && hb) {
    use_f = ef <= eb;
  }
  else {
    use_f = hf;  // numpy: a missing side's error is inf
  }
  if (use_f) {
    d = view_position(ray_tx, px + dir, zf, IS_ORTHO) - p0;
  }
  else {
    d = p0 - view_position(ray_tx, px - dir, zb, IS_ORTHO);
  }
  return hf || hb;
}

vec3 reconstruct_normals(ivec2 px, float z0, vec3 p0, vec3 view)
{
  vec3 dx, dy;
  bool okx = side_diff(px, ivec2(1, 0), z0, p0, dx);  // toward +column (right)
  bool oky = side_diff(px, ivec2(0, 1), z0, p0, dy);  // toward +row (down)
  vec3 n = cross(dx, dy);
  float ln = sqrt(n.x * n.x + n.y * n.y + n.z * n.z);
  bool ok = okx && oky && ln > 0.0 && is_finite(ln);
  n = ok ? n / ln : -view;
  return orient_normals(n, view);
}

// kernel.prepare_normals for one valid pixel: the Normal pass where usable (camera.normals_to_view:
// n_view = n_world @ R, z flipped), else reconstructed from depth; facing the camera.
vec3 prepare_normals(ivec2 px, float z0, vec3 p0, vec3 view)
{
#ifdef HAS_NORMAL
  vec3 nw = texelFetch(normal_tx, px, 0).xyz;
  vec3 nv = vec3(nw.x * P.r00 + nw.y * P.r10 + nw.z * P.r20,
                 nw.x * P.r01 + nw.y * P.r11 + nw.z * P.r21,
                 -(nw.x * P.r02 + nw.y * P.r12 + nw.z * P.r22));
  float ln = sqrt(nv.x * nv.x + nv.y * nv.y + nv.z * nv.z);
  if (is_finite(ln) && ln > 1e-3) {
    // As numpy: one factor +-1/|n| normalises and orients (the facing test needs only the sign
    // of n . p, or n.z for ortho).
    float scale = 1.0 / ln;
    float facing = IS_ORTHO ? nv.z : nv.x * p0.x + nv.y * p0.y + nv.z * p0.z;
    return nv * (facing > 0.0 ? -scale : scale);
  }
  return orient_normals(reconstruct_normals(px, z0, p0, view), view);
#else
  return reconstruct_normals(px, z0, p0, view);
#endif
}

// The tangent sphere (centre xyz, radius w) of valid pixel px with depth z0.
vec4 pixel_sphere(ivec2 px, float z0)
{
  vec3 p = view_position(ray_tx, px, z0, IS_ORTHO);
  vec3 n = prepare_normals(px, z0, p, view_dirs(p, IS_ORTHO));
  float rs = tangent_sphere(p, n, P.half_radius, P.fy, P.max_radius_px, P.ortho_rs_cap,
                            IS_ORTHO);
  return vec4(p + n * rs, rs);
}
