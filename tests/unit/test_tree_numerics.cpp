// Numerical extremes, the stated stability bound, Lq nodal errors, importance, evaluate,
// level summaries and memory.
//
// STATED BOUND (tree_builder.cpp): the builder never forms <g,g> - sum A_i^2/<b_i,b_i>; it
// carries e^2 as a sum of non-negative terms and takes samples relative to a per-volume
// reference. Against the long-double brute force, for every node:
//   |e^2 - e^2_exact| <= 1e-13 e^2_exact on 1e6 + U(-1e-3, 1e-3) (f64; observed <= 1e-15,
//                        while <g,g> - sum A^2/B in double is off by a factor of 10^3..10^5);
//   |e^2 - e^2_exact| <= 1e-7 e^2_exact on a steep ramp (1e4 per sample) + 1e-3 noise, where
//                        no single shift helps (observed 1.6e-8: the differences of linear
//                        coefficients ~1e4 that resolve 1e-3 residuals, about eps |a w| / e).
// The stored float error is then the exact RMS correctly rounded to float (2.4e-7 relative,
// checked for every node in test_tree_models.cpp).
#include <gtest/gtest.h>

#include <cfloat>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "internal/tree_builder.hpp"
#include "mdt/importance.hpp"
#include "mdt/tree.hpp"
#include "test_tree_reference.hpp"

namespace {

using mdt::BonTree;
using mdt::InnerProduct;
using mdt::Model;
using mdt::NodeBox;
using mdt::SampleType;
using mdt::TreeOptions;
using tree_ref::LD;

constexpr double kInf = std::numeric_limits<double>::infinity();
const Model kModels[] = {Model::voxel_mean, Model::voxel_linear, Model::cell_linear};

template <class F>
mdt::Volume make_volume(std::vector<uint64_t> dims, SampleType t, F&& f) {
  auto v = mdt::Volume::create(t, dims);
  EXPECT_TRUE(v.is_ok());
  for (uint64_t i = 0; i < v->sample_count(); ++i) v->set(i, f(i));
  return std::move(v).value();
}

// Max over nodes of |e2 - ref| / ref, and the same for the naive <g,g> - sum A^2/B in double.
struct BoundResult {
  double worst = 0;
  double naive_worst = 0;
};

BoundResult measure_bound(const mdt::Volume& v, Model m, InnerProduct ip) {
  TreeOptions o;
  o.model = m;
  o.inner_product = ip;
  auto t = BonTree::build(v, o);
  EXPECT_TRUE(t.is_ok());
  auto e2 = mdt::TreeBuilder::squared_errors(v, o);
  EXPECT_TRUE(e2.is_ok());
  BoundResult r;
  t->walk([&](std::size_t i, const NodeBox& box, int) {
    // Height-1 voxel-linear grid_sum nodes interpolate (e^2 = 0 exactly; tested elsewhere).
    if (m == Model::voxel_linear && ip == InnerProduct::grid_sum && t->node(i).height == 1) return true;
    const tree_ref::Fit ref = tree_ref::fit(v, m, ip, box);
    if (ref.e2 <= 0) return true;
    const double rel = static_cast<double>(std::fabs(static_cast<LD>((*e2)[i]) - ref.e2) / ref.e2);
    r.worst = std::max(r.worst, rel);
    // Naive: <g,g> - sum A_i^2 / B_i, all in double with the exact A_i (voxel grid_sum only).
    if (m != Model::cell_linear && ip == InnerProduct::grid_sum) {
      double gg = 0;
      for (uint32_t z = box.lo[2]; z < box.hi[2]; ++z)
        for (uint32_t y = box.lo[1]; y < box.hi[1]; ++y)
          for (uint32_t x = box.lo[0]; x < box.hi[0]; ++x) {
            const uint64_t p[3] = {x, y, z};
            gg += v.get(v.index(p)) * v.get(v.index(p));
          }
      double ff = 0;
      for (int n = 0; n < t->coefficients_per_node(); ++n) {
        const double B = t->basis_norm(box, n);
        const double A = static_cast<double>(ref.a[static_cast<std::size_t>(n)]) * B;
        if (B > 0) ff += A * A / B;
      }
      const double naive = std::max(gg - ff, 0.0);
      r.naive_worst = std::max(r.naive_worst, std::fabs(naive - static_cast<double>(ref.e2)) / static_cast<double>(ref.e2));
    }
    return true;
  });
  return r;
}

TEST(TreeNumerics, StatedBoundLargeOffsetTinyNoise) {
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(-1e-3, 1e-3);
  const mdt::Volume v = make_volume({23, 17, 9}, SampleType::f64, [&](uint64_t) { return 1e6 + u(rng); });
  for (Model m : kModels)
    for (InnerProduct ip : {InnerProduct::grid_sum, InnerProduct::integral}) {
      if (m == Model::cell_linear && ip == InnerProduct::grid_sum) continue;
      const BoundResult r = measure_bound(v, m, ip);
      const bool naive = m != Model::cell_linear && ip == InnerProduct::grid_sum;
      std::printf("[ bound    ] 1e6+noise %s %s: worst relative e^2 error %.3g (naive formula: %.3g)\n",
                  mdt::model_name(m), ip == InnerProduct::grid_sum ? "grid_sum" : "integral", r.worst,
                  naive ? r.naive_worst : 0.0);
      EXPECT_LE(r.worst, 1e-13) << mdt::model_name(m);
      if (naive) {
        EXPECT_GT(r.naive_worst, 1e-3) << "the test volume must defeat the naive formula";
      }
    }
}

TEST(TreeNumerics, StatedBoundSteepRampWithNoise) {
  std::mt19937_64 rng(18);
  std::uniform_real_distribution<double> u(-1e-3, 1e-3);
  const mdt::Volume v = make_volume({19, 13, 11}, SampleType::f64, [&](uint64_t i) {
    return 1e4 * static_cast<double>(i % 19) + 3e3 * static_cast<double>((i / 19) % 13) + u(rng);
  });
  for (Model m : kModels)
    for (InnerProduct ip : {InnerProduct::grid_sum, InnerProduct::integral}) {
      if (m == Model::cell_linear && ip == InnerProduct::grid_sum) continue;
      const BoundResult r = measure_bound(v, m, ip);
      std::printf("[ bound    ] ramp+noise %s %s: worst relative e^2 error %.3g\n", mdt::model_name(m),
                  ip == InnerProduct::grid_sum ? "grid_sum" : "integral", r.worst);
      EXPECT_LE(r.worst, 1e-7) << mdt::model_name(m);
    }
}

TEST(TreeNumerics, ConstantVolumesHaveZeroErrorEverywhere) {
  for (SampleType ty : {SampleType::u8, SampleType::f32, SampleType::f64})
    for (double value : {0.0, 200.0, 7.25, -3.0e5})
      for (Model m : kModels)
        for (double q : {2.0, 1.0, kInf}) {
          if (ty == SampleType::u8 && (value < 0 || value != std::floor(value))) continue;
          const mdt::Volume v = make_volume({9, 5, 6}, ty, [&](uint64_t) { return value; });
          TreeOptions o;
          o.model = m;
          o.norm_q = q;
          auto t = BonTree::build(v, o);
          ASSERT_TRUE(t.is_ok());
          for (std::size_t i = 0; i < t->node_count(); ++i) {
            ASSERT_EQ(t->node(i).error, 0.0f) << i;
            ASSERT_EQ(t->coefficients(i)[0], value) << i;
            for (std::size_t n = 1; n < t->coefficients(i).size(); ++n) ASSERT_EQ(t->coefficients(i)[n], 0.0);
          }
        }
}

// Each node's stored error (and coefficients) against brute force, or a clear error.
// mag: the data magnitude; exact fits are only exact to rounding at that scale (and float
// denormals have an absolute spacing of 1.4e-45).
void expect_correct_or_clear_error(const mdt::Volume& v, Model m, double q, bool must_succeed, double mag) {
  TreeOptions o;
  o.model = m;
  o.norm_q = q;
  auto t = BonTree::build(v, o);
  if (!t.is_ok()) {
    ASSERT_FALSE(must_succeed) << t.status().to_string();
    EXPECT_EQ(t.code(), mdt::Error::unsupported);
    EXPECT_FALSE(t.status().message().empty());
    return;
  }
  t->walk([&](std::size_t i, const NodeBox& box, int) {
    const tree_ref::Fit ref = tree_ref::fit(v, m, InnerProduct::grid_sum, box);
    const LD want = q == 2.0 ? ref.rms() : tree_ref::lq_error(v, m, box, ref.a, q);
    const float e = t->node(i).error;
    EXPECT_TRUE(std::isfinite(e)) << i;
    EXPECT_NEAR(e, static_cast<double>(want), 1e-6 * static_cast<double>(want) + std::max(1e-12 * mag, 2e-45)) << i;
    for (double a : t->coefficients(i)) EXPECT_TRUE(std::isfinite(a));
    return true;
  });
}

TEST(TreeNumerics, HugeMagnitudesNeverOverflowSilently) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(0.5, 1.0);
  for (double mag : {static_cast<double>(FLT_MAX), 1e30}) {
    // Random signs: the errors are of the order of the values themselves.
    const mdt::Volume vf = make_volume({7, 6, 5}, SampleType::f32, [&](uint64_t i) {
      return (i % 3 == 0 ? -1.0 : 1.0) * mag * u(rng);
    });
    for (Model m : kModels) {
      expect_correct_or_clear_error(vf, m, 2.0, true, mag);
      expect_correct_or_clear_error(vf, m, INFINITY, mag < 1e38, mag);  // 2 FLT_MAX does not fit a float
    }
    const mdt::Volume vd = make_volume({7, 6, 5}, SampleType::f64, [&](uint64_t i) {
      return (i % 3 == 0 ? -1.0 : 1.0) * 1e30 * u(rng);
    });
    for (Model m : kModels) expect_correct_or_clear_error(vd, m, 6.0, true, 1e30);
  }
  // Beyond ~1e150 the squares overflow double: a clear error, never Inf in the tree.
  const mdt::Volume vh = make_volume({5, 4, 3}, SampleType::f64, [&](uint64_t i) {
    return (i % 2 ? -1.0 : 1.0) * 1e300;
  });
  auto t = BonTree::build(vh, {});
  ASSERT_FALSE(t.is_ok());
  EXPECT_EQ(t.code(), mdt::Error::unsupported);
}

TEST(TreeNumerics, Denormals) {
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(0, 1);
  // f32 denormals are normal doubles: exact answers.
  const mdt::Volume vf = make_volume({6, 5, 7}, SampleType::f32, [&](uint64_t) { return 1e-40 * u(rng); });
  for (Model m : kModels) expect_correct_or_clear_error(vf, m, 2.0, true, 1e-40);
  // f64 denormals: e^2 underflows; the result must be finite, tiny and the means right.
  const mdt::Volume vd = make_volume({6, 5, 7}, SampleType::f64, [&](uint64_t) { return 1e-310 * u(rng); });
  for (Model m : kModels) {
    TreeOptions o;
    o.model = m;
    auto t = BonTree::build(vd, o);
    ASSERT_TRUE(t.is_ok());
    t->walk([&](std::size_t i, const NodeBox& box, int) {
      EXPECT_TRUE(t->node(i).error >= 0 && t->node(i).error < 1e-300) << i;
      const tree_ref::Fit ref = tree_ref::fit(vd, m, InnerProduct::grid_sum, box);
      EXPECT_NEAR(t->coefficients(i)[0], static_cast<double>(ref.a[0]), 1e-320);
      return true;
    });
  }
}

TEST(TreeNumerics, NonFiniteSamplesAreRejected) {
  for (double bad : {NAN, INFINITY, -INFINITY})
    for (Model m : kModels) {
      mdt::Volume v = make_volume({6, 5, 4}, SampleType::f32, [](uint64_t i) { return static_cast<double>(i); });
      v.set(37, bad);
      TreeOptions o;
      o.model = m;
      auto t = BonTree::build(v, o);
      ASSERT_FALSE(t.is_ok());
      EXPECT_EQ(t.code(), mdt::Error::non_finite_sample);
    }
}

TEST(TreeNumerics, LqErrorsMatchBruteForce) {
  std::mt19937_64 rng(21);
  std::uniform_real_distribution<double> u(-2, 3);
  const mdt::Volume v3 = make_volume({11, 7, 6}, SampleType::f32, [&](uint64_t) { return u(rng); });
  const mdt::Volume v2 = make_volume({11, 4}, SampleType::u8, [&](uint64_t i) { return static_cast<double>((i * 37) % 256); });
  const mdt::Volume v4 = make_volume({5, 3, 4, 3}, SampleType::f64, [&](uint64_t) { return u(rng); });
  // 3-D 8- and 16-bit samples with full 4x4x4 blocks and partial borders: the integer kernel
  // of the voxel mean with q = inf.
  const mdt::Volume v5 = make_volume({13, 9, 6}, SampleType::u8, [&](uint64_t i) { return static_cast<double>((i * 73 + i / 7) % 256); });
  const mdt::Volume v6 = make_volume({12, 8, 9}, SampleType::i16, [&](uint64_t i) { return static_cast<double>(static_cast<int64_t>((i * 7919) % 65536) - 32768); });
  for (const mdt::Volume* v : {&v3, &v2, &v4, &v5, &v6})
    for (Model m : kModels)
      for (InnerProduct ip : {InnerProduct::grid_sum, InnerProduct::integral})
        for (double q : {1.0, 3.0, 6.0, 12.0, 2.5, kInf}) {
          if (m == Model::cell_linear && ip == InnerProduct::integral) continue;  // same as grid_sum
          TreeOptions o;
          o.model = m;
          o.inner_product = ip;
          o.norm_q = q;
          auto t = BonTree::build(*v, o);
          ASSERT_TRUE(t.is_ok());
          EXPECT_EQ(t->norm_q(), q);
          t->walk([&](std::size_t i, const NodeBox& box, int) {
            const tree_ref::Fit ref = tree_ref::fit(*v, m, ip, box);
            const double want = static_cast<double>(tree_ref::lq_error(*v, m, box, ref.a, q));
            EXPECT_NEAR(t->node(i).error, want, 1e-6 * want + 1e-9)
                << mdt::model_name(m) << " q " << q << " node " << i;
            if (m == Model::voxel_mean)
              EXPECT_NEAR(t->coefficients(i)[0], static_cast<double>(ref.a[0]), 1e-9 * (1 + std::fabs(static_cast<double>(ref.a[0]))))
                  << " q " << q << " node " << i;
            return !HasFailure();
          });
          if (HasFailure()) return;
        }
}

TEST(TreeNumerics, L2ErrorEqualsSampleFormulaForGridSum) {
  std::mt19937_64 rng(22);
  std::uniform_real_distribution<double> u(0, 1);
  const mdt::Volume v = make_volume({10, 9, 7}, SampleType::f32, [&](uint64_t) { return u(rng); });
  for (Model m : {Model::voxel_mean, Model::voxel_linear}) {
    TreeOptions o;
    o.model = m;
    auto t = BonTree::build(v, o);
    ASSERT_TRUE(t.is_ok());
    t->walk([&](std::size_t i, const NodeBox& box, int) {
      std::vector<LD> a(t->coefficients(i).begin(), t->coefficients(i).end());
      const double want = static_cast<double>(tree_ref::lq_error(v, m, box, a, 2.0));
      EXPECT_NEAR(t->node(i).error, want, 3e-7 * want + 1e-12) << i;
      return true;
    });
  }
}

TEST(TreeNumerics, ImportanceNeverUnderestimates) {
  auto f = mdt::ImportanceFunction::from_points({{10, 0.0}, {60, 1.0}, {120, 0.3}, {200, 0.05}});
  ASSERT_TRUE(f.is_ok());
  std::mt19937_64 rng(23);
  std::uniform_real_distribution<double> u(0, 255);
  for (SampleType ty : {SampleType::u8, SampleType::f32})
    for (Model m : kModels) {
      const mdt::Volume v = make_volume({13, 9, 6}, ty, [&](uint64_t i) { return i % 17 == 0 ? 60.0 : u(rng); });
      TreeOptions o;
      o.model = m;
      o.importance = &f.value();
      auto t = BonTree::build(v, o);
      ASSERT_TRUE(t.is_ok());
      bool saw_low = false;
      t->walk([&](std::size_t i, const NodeBox& box, int) {
        const auto& g = t->geometry();
        double mx = 0;
        for (uint32_t z = g.sample_lo(box, 2); z <= g.sample_hi_inclusive(box, 2); ++z)
          for (uint32_t y = g.sample_lo(box, 1); y <= g.sample_hi_inclusive(box, 1); ++y)
            for (uint32_t x = g.sample_lo(box, 0); x <= g.sample_hi_inclusive(box, 0); ++x) {
              const uint64_t p[3] = {x, y, z};
              const double imp = (*f)(v.get(v.index(p)));
              mx = std::max(mx, imp);
              EXPECT_GE(static_cast<double>(t->node(i).importance), std::ceil(255 * imp) - 1e-9) << i;
            }
        EXPECT_EQ(t->node(i).importance, mdt::ImportanceFunction::to_byte(mx)) << i;
        saw_low = saw_low || t->node(i).importance < 255;
        return true;
      });
      EXPECT_TRUE(saw_low) << "the test must exercise bytes below 255";
      EXPECT_EQ(t->node(0).importance, 255);  // 60 -> importance 1 occurs
    }
  auto t = BonTree::build(make_volume({4, 4}, SampleType::u8, [](uint64_t) { return 0.0; }), {});
  ASSERT_TRUE(t.is_ok());
  for (const auto& n : t->nodes()) EXPECT_EQ(n.importance, 255);  // no function: importance 1
}

TEST(TreeNumerics, EvaluateMatchesCoefficients) {
  // A global trilinear function: every voxel-linear grid node and every cell node is exact.
  auto f = [](double x, double y, double z) { return 1.5 + 2 * x - y + 0.25 * x * y + 3 * z - 0.5 * x * y * z; };
  const std::vector<uint64_t> dims = {9, 6, 5};
  const mdt::Volume v = make_volume(dims, SampleType::f64, [&](uint64_t i) {
    return f(static_cast<double>(i % 9), static_cast<double>((i / 9) % 6), static_cast<double>(i / 54));
  });
  for (Model m : {Model::voxel_linear, Model::cell_linear}) {
    TreeOptions o;
    o.model = m;
    auto t = BonTree::build(v, o);
    ASSERT_TRUE(t.is_ok());
    t->walk([&](std::size_t i, const NodeBox& box, int) {
      const auto& g = t->geometry();
      for (uint32_t z = g.sample_lo(box, 2); z <= g.sample_hi_inclusive(box, 2); ++z)
        for (uint32_t x = g.sample_lo(box, 0); x <= g.sample_hi_inclusive(box, 0); ++x) {
          const uint64_t p[3] = {x, g.sample_lo(box, 1), z};
          EXPECT_NEAR(t->evaluate(i, box, p), v.get(v.index(p)), 1e-9) << mdt::model_name(m) << " " << i;
        }
      EXPECT_LT(t->node(i).error, 1e-9f);
      return true;
    });
  }
}

TEST(TreeNumerics, SummaryAndMemory) {
  std::mt19937_64 rng(24);
  std::uniform_real_distribution<double> u(0, 1);
  const mdt::Volume v = make_volume({32, 32, 32}, SampleType::f32, [&](uint64_t) { return u(rng); });
  for (Model m : kModels) {
    TreeOptions o;
    o.model = m;
    auto t = BonTree::build(v, o);
    ASSERT_TRUE(t.is_ok());
    const auto s = t->level_summary();
    ASSERT_EQ(static_cast<int>(s.size()), t->geometry().root_height());
    uint64_t total = 0;
    for (std::size_t l = 0; l < s.size(); ++l) {
      EXPECT_EQ(s[l].height, t->geometry().root_height() - static_cast<int>(l));
      EXPECT_LE(s[l].mean_error, s[l].max_error);
      total += s[l].nodes;
    }
    EXPECT_EQ(total, t->node_count());
    // Coarser levels fit noise worse.
    EXPECT_GT(s.front().mean_error, s.back().mean_error);
    const std::size_t want = t->node_count() * (sizeof(mdt::TreeNode) + 8 * static_cast<std::size_t>(t->coefficients_per_node()));
    EXPECT_GE(t->memory_bytes(), want);
    EXPECT_LT(t->memory_bytes(), want + 4096);
    EXPECT_EQ(sizeof(mdt::TreeNode), 12u);
  }
}

}  // namespace
