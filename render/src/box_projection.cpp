// Renderer-notes 2.2: near corner N, thick axis k (shortest L_m / |d_m|), plateau chord
// T = L_k / |d_k|, plateau parameters alpha, beta on the near k-face.
#include "mdtrender/box_projection.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace mdtrender {

BoxTemplate make_box_template(const Camera& camera, const Vec3& L) noexcept {
  const Vec3& d = camera.view_dir_world();
  BoxTemplate t;
  Vec3 sigma{};
  for (int m = 0; m < 3; ++m) {
    sigma[m] = d[m] >= 0 ? 1.0 : -1.0;
    t.near_side[m] = d[m] >= 0 ? 0 : 1;
  }
  int k = 2;
  double T = std::numeric_limits<double>::infinity();
  for (int m = 0; m < 3; ++m) {
    if (d[m] != 0) {
      const double chord = L[m] / std::fabs(d[m]);
      if (chord < T) {
        T = chord;
        k = m;
      }
    }
  }
  const int i = (k + 1) % 3, j = (k + 2) % 3;
  Vec3 A{}, B{}, C{};
  A[i] = sigma[i] * L[i];
  B[j] = sigma[j] * L[j];
  C[k] = sigma[k] * L[k];
  const double al = std::clamp(1.0 - T * std::fabs(d[i]) / L[i], 0.0, 1.0);
  const double be = std::clamp(1.0 - T * std::fabs(d[j]) / L[j], 0.0, 1.0);
  auto add = [](const Vec3& u, const Vec3& v) { return Vec3{u[0] + v[0], u[1] + v[1], u[2] + v[2]}; };
  auto mul = [](double s, const Vec3& u) { return Vec3{s * u[0], s * u[1], s * u[2]}; };
  t.entry = {Vec3{0, 0, 0}, mul(al, A),      add(mul(al, A), mul(be, B)), mul(be, B), A,
             add(A, B),     B,               add(B, C),                   C,          add(C, A)};
  for (int v = 0; v < 10; ++v) {
    t.offset[v] = camera.project_vector(t.entry[v]);
    t.thickness[v] = v < 4 ? T : 0.0;
  }
  t.plateau = T;
  for (int v = 0; v < 6; ++v) {
    const Vec3& w = t.entry[static_cast<std::size_t>(v + 4)];  // a box corner, near corner = 0
    for (int m = 0; m < 3; ++m) {
      // Below this the slab's crossings lie beyond 1e9 box lengths: it bounds no chord.
      if (std::fabs(d[m]) * 1e9 <= 1.0) {
        t.slab_entry[static_cast<std::size_t>(v)][m] = -1e30;
        t.slab_exit[static_cast<std::size_t>(v)][m] = 1e30;
        continue;
      }
      // Local axis m runs from 0 (near side) to sigma_m L_m; sigma_m d_m > 0.
      t.slab_entry[static_cast<std::size_t>(v)][m] = -w[m] / d[m];
      t.slab_exit[static_cast<std::size_t>(v)][m] = (sigma[m] * L[m] - w[m]) / d[m];
    }
  }
  return t;
}

}  // namespace mdtrender
