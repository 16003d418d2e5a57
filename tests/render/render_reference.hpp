// Independent CPU references for the renderer tests: an exact per-box integrator for
// constant boxes (slab intersection per ray, sorted by depth, exact exponentials) and a
// fine ray march for the cell-trilinear field. They share only the Camera's ray setup with
// the renderer (the camera itself is tested against closed forms in test_camera.cpp).
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "mdt/traversal.hpp"
#include "mdt/volume.hpp"
#include "mdtrender/camera.hpp"
#include "mdtrender/image.hpp"
#include "mdtrender/transfer_function.hpp"

namespace render_test {

using mdtrender::Camera;
using mdtrender::FloatImage;
using mdtrender::TransferFunction;
using mdtrender::Vec3;

// Ray/box slab test in world coordinates; returns false when the ray misses.
inline bool slab(const Vec3& o, const Vec3& d, const Vec3& lo, const Vec3& hi, double& t0, double& t1) {
  t0 = -std::numeric_limits<double>::infinity();
  t1 = std::numeric_limits<double>::infinity();
  for (int m = 0; m < 3; ++m) {
    if (d[m] == 0) {
      if (o[m] < lo[m] || o[m] > hi[m]) return false;
      continue;
    }
    double a = (lo[m] - o[m]) / d[m], b = (hi[m] - o[m]) / d[m];
    if (a > b) std::swap(a, b);
    t0 = std::max(t0, a);
    t1 = std::min(t1, b);
  }
  return t1 > t0;
}

// Chord length of the pixel-centre ray through an index box.
inline double chord(const Camera& cam, int px, int py, const Vec3& lo, const Vec3& hi) {
  Vec3 o, d;
  cam.ray(px + 0.5, py + 0.5, o, d);
  double t0, t1;
  if (!slab(o, d, cam.to_world(lo), cam.to_world(hi), t0, t1)) return 0;
  return t1 - t0;
}

// Exact rendering of constant boxes (corner[0] is the value). Image rows top-down.
inline FloatImage integrate_constant_boxes(const Camera& cam, const TransferFunction& tf,
                                           const std::vector<mdt::DrawNode>& boxes) {
  FloatImage img;
  img.width = cam.width();
  img.height = cam.height();
  img.rgba.assign(static_cast<std::size_t>(img.width) * img.height * 4, 0.0f);
  struct Hit { double t0, t1; std::size_t box; };
  std::vector<Vec3> wlo(boxes.size()), whi(boxes.size());
  for (std::size_t b = 0; b < boxes.size(); ++b) {
    wlo[b] = cam.to_world(boxes[b].lo);
    whi[b] = cam.to_world(boxes[b].hi);
  }
  std::vector<Hit> hits;
  for (int py = 0; py < img.height; ++py) {
    for (int px = 0; px < img.width; ++px) {
      Vec3 o, d;
      cam.ray(px + 0.5, py + 0.5, o, d);
      hits.clear();
      for (std::size_t b = 0; b < boxes.size(); ++b) {
        double t0, t1;
        if (slab(o, d, wlo[b], whi[b], t0, t1)) hits.push_back({t0, t1, b});
      }
      std::sort(hits.begin(), hits.end(), [](const Hit& a, const Hit& b) { return a.t0 < b.t0; });
      double trans = 1, c[3] = {0, 0, 0};
      for (const Hit& h : hits) {  // front to back
        const auto s = tf(boxes[h.box].corner[0]);
        const double a = -std::expm1(-static_cast<double>(s.tau) * (h.t1 - h.t0));
        c[0] += trans * a * s.r;
        c[1] += trans * a * s.g;
        c[2] += trans * a * s.b;
        trans *= 1 - a;
      }
      float* out = &img.rgba[(static_cast<std::size_t>(img.height - 1 - py) * img.width + px) * 4];
      out[0] = static_cast<float>(c[0]);
      out[1] = static_cast<float>(c[1]);
      out[2] = static_cast<float>(c[2]);
      out[3] = static_cast<float>(1 - trans);
    }
  }
  return img;
}

// Fine ray march of the cell-trilinear field of a 3-D volume (domain [0, n-1] per axis),
// midpoint rule with exact per-step exponentials, `step` in index units along the ray.
inline FloatImage march_trilinear(const Camera& cam, const TransferFunction& tf, const mdt::Volume& v,
                                  double step) {
  FloatImage img;
  img.width = cam.width();
  img.height = cam.height();
  img.rgba.assign(static_cast<std::size_t>(img.width) * img.height * 4, 0.0f);
  const uint64_t nx = v.dim(0), ny = v.dim(1), nz = v.dim(2);
  const Vec3& sp = cam.spacing();
  auto sample = [&](const Vec3& w) {  // world -> index -> trilinear
    const Vec3 c0 = cam.to_world({0, 0, 0});
    double u[3];
    for (int m = 0; m < 3; ++m) u[m] = (w[m] - c0[m]) / sp[m];
    const double lim[3] = {static_cast<double>(nx - 1), static_cast<double>(ny - 1), static_cast<double>(nz - 1)};
    uint64_t i[3];
    double f[3];
    for (int m = 0; m < 3; ++m) {
      u[m] = std::clamp(u[m], 0.0, lim[m]);
      i[m] = std::min(static_cast<uint64_t>(u[m]), static_cast<uint64_t>(lim[m]) - 1);
      f[m] = u[m] - static_cast<double>(i[m]);
    }
    double s = 0;
    for (int c = 0; c < 8; ++c) {
      const uint64_t x = i[0] + (c & 1), y = i[1] + ((c >> 1) & 1), z = i[2] + ((c >> 2) & 1);
      const double wgt = (c & 1 ? f[0] : 1 - f[0]) * ((c >> 1) & 1 ? f[1] : 1 - f[1]) * ((c >> 2) & 1 ? f[2] : 1 - f[2]);
      s += wgt * v.get(x + nx * (y + ny * z));
    }
    return s;
  };
  const Vec3 lo = cam.to_world({0, 0, 0});
  const Vec3 hi = cam.to_world({static_cast<double>(nx - 1), static_cast<double>(ny - 1), static_cast<double>(nz - 1)});
  const double min_sp = std::min({sp[0], sp[1], sp[2]});
  for (int py = 0; py < img.height; ++py) {
    for (int px = 0; px < img.width; ++px) {
      Vec3 o, d;
      cam.ray(px + 0.5, py + 0.5, o, d);
      double t0, t1;
      if (!slab(o, d, lo, hi, t0, t1)) continue;
      const double len = t1 - t0;
      const int steps = std::max(1, static_cast<int>(std::ceil(len / (step * min_sp))));
      const double h = len / steps;
      double trans = 1, c[3] = {0, 0, 0};
      for (int k = 0; k < steps; ++k) {
        const double t = t0 + (k + 0.5) * h;
        const auto s = tf(sample({o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]}));
        const double a = -std::expm1(-static_cast<double>(s.tau) * h);
        c[0] += trans * a * s.r;
        c[1] += trans * a * s.g;
        c[2] += trans * a * s.b;
        trans *= 1 - a;
      }
      float* out = &img.rgba[(static_cast<std::size_t>(img.height - 1 - py) * img.width + px) * 4];
      for (int ch = 0; ch < 3; ++ch) out[ch] = static_cast<float>(c[ch]);
      out[3] = static_cast<float>(1 - trans);
    }
  }
  return img;
}

// A smooth test field: three Gaussian blobs in [0, 1], f32.
inline mdt::Volume blobs(uint64_t nx, uint64_t ny, uint64_t nz) {
  const uint64_t dims[3] = {nx, ny, nz};
  auto v = mdt::Volume::create(mdt::SampleType::f32, dims).value();
  const double c[3][4] = {{0.30, 0.35, 0.40, 0.20}, {0.70, 0.60, 0.55, 0.15}, {0.45, 0.75, 0.30, 0.12}};
  for (uint64_t z = 0; z < nz; ++z)
    for (uint64_t y = 0; y < ny; ++y)
      for (uint64_t x = 0; x < nx; ++x) {
        const double p[3] = {(x + 0.5) / nx, (y + 0.5) / ny, (z + 0.5) / nz};
        double s = 0;
        for (const auto& b : c) {
          const double r2 = (p[0] - b[0]) * (p[0] - b[0]) + (p[1] - b[1]) * (p[1] - b[1]) + (p[2] - b[2]) * (p[2] - b[2]);
          s += std::exp(-r2 / (2 * b[3] * b[3]));
        }
        v.set(x + nx * (y + ny * z), std::min(1.0, s));
      }
  return v;
}

// tau(s) = k * 0.35 * s^2 (piecewise linear in 10 steps) with a colour ramp (notes 2.9).
inline TransferFunction blob_tf(double k) {
  std::vector<TransferFunction::Point> pts;
  for (int i = 0; i <= 10; ++i) {
    const double s = i / 10.0;
    pts.push_back({s, {static_cast<float>(s), static_cast<float>(0.3 + 0.5 * s * (1 - s)),
                       static_cast<float>(1 - s), static_cast<float>(k * 0.35 * s * s)}});
  }
  return TransferFunction::from_points(std::move(pts)).value();
}

struct Diff { double rms = 0, max = 0; uint64_t pixels = 0; };
// Difference in 8-bit levels (after quantisation) over the pixels non-black in either image
// and their RGB channels.
inline Diff diff8(const FloatImage& a, const FloatImage& b) {
  auto qa = mdtrender::to_rgb8(a), qb = mdtrender::to_rgb8(b);
  Diff d;
  double s2 = 0;
  for (std::size_t p = 0; p + 2 < qa.data.size(); p += 3) {
    if (!(qa.data[p] | qa.data[p + 1] | qa.data[p + 2] | qb.data[p] | qb.data[p + 1] | qb.data[p + 2])) continue;
    d.pixels++;
    for (std::size_t c = 0; c < 3; ++c) {
      const double e = std::fabs(double(qa.data[p + c]) - double(qb.data[p + c]));
      s2 += e * e;
      d.max = std::max(d.max, e);
    }
  }
  d.rms = d.pixels ? std::sqrt(s2 / (3.0 * static_cast<double>(d.pixels))) : 0.0;
  return d;
}

// Back-to-front check for disjoint axis-aligned boxes under orthographic view direction d:
// for every pair drawn i before j, no separating axis may put i in front of j unless another
// separating axis puts it behind (then no ray meets both). Returns the first offending pair
// as "i,j", or "" when the order is valid.
inline std::string back_to_front_violation(const std::vector<mdt::DrawNode>& nodes, const Vec3& d) {
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    for (std::size_t j = i + 1; j < nodes.size(); ++j) {
      bool front = false, behind = false;
      for (int m = 0; m < 3; ++m) {
        if (d[m] == 0) continue;
        const bool i_low = nodes[i].hi[m] <= nodes[j].lo[m], i_high = nodes[j].hi[m] <= nodes[i].lo[m];
        // Along +d the ray meets low coordinates first when d_m > 0.
        if ((i_low && d[m] > 0) || (i_high && d[m] < 0)) front = true;
        if ((i_high && d[m] > 0) || (i_low && d[m] < 0)) behind = true;
      }
      if (front && !behind) return std::to_string(i) + "," + std::to_string(j);
    }
  }
  return "";
}

}  // namespace render_test
