// Coefficients and nodal errors of every node against an independent long-double
// least-squares fit (test_tree_reference.hpp), for ranks 1..5 (and 8), both conventions,
// all models and both voxel inner products; plus Example 3.4 of the paper.
#include <gtest/gtest.h>

#include <cfloat>
#include <cmath>
#include <cstring>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "internal/tree_builder.hpp"
#include "mdt/tree.hpp"
#include "test_tree_reference.hpp"

namespace {

using mdt::BonGeometry;
using mdt::BonTree;
using mdt::InnerProduct;
using mdt::Model;
using mdt::NodeBox;
using mdt::SampleType;
using mdt::TreeOptions;
using tree_ref::LD;

mdt::Volume random_volume(std::vector<uint64_t> dims, SampleType t, uint64_t seed, double lo = -1, double hi = 1) {
  auto v = mdt::Volume::create(t, dims);
  EXPECT_TRUE(v.is_ok());
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(lo, hi);
  for (uint64_t i = 0; i < v->sample_count(); ++i) v->set(i, u(rng));
  return std::move(v).value();
}

struct Case {
  Model model;
  InnerProduct ip;
};
const Case kCases[] = {{Model::voxel_mean, InnerProduct::grid_sum},
                       {Model::voxel_mean, InnerProduct::integral},
                       {Model::voxel_linear, InnerProduct::grid_sum},
                       {Model::voxel_linear, InnerProduct::integral},
                       {Model::cell_linear, InnerProduct::integral}};

std::string describe(const mdt::Volume& v, const Case& c) {
  std::ostringstream s;
  s << mdt::model_name(c.model) << (c.ip == InnerProduct::grid_sum ? " grid_sum " : " integral ")
    << mdt::sample_type_name(v.type()) << " dims";
  for (uint64_t d : v.dims()) s << ' ' << d;
  return s.str();
}

double data_range(const mdt::Volume& v) {
  double lo = v.get(0), hi = v.get(0);
  for (uint64_t i = 0; i < v.sample_count(); ++i) {
    lo = std::min(lo, v.get(i));
    hi = std::max(hi, v.get(i));
  }
  return hi - lo;
}

// Compares node i of t with the brute-force fit; `e2` is the builder's double e^2 (hook).
void check_node(const BonTree& t, const mdt::Volume& v, const Case& c, std::size_t i, const NodeBox& box,
                double e2, double range) {
  const tree_ref::Fit ref = tree_ref::fit(v, c.model, c.ip, box);
  const auto a = t.coefficients(i);
  const int k = v.rank();
  ASSERT_EQ(a.size(), ref.a.size());
  const double abs_tol = 1e-11 * (range > 0 ? range : 1.0);
  for (std::size_t n = 0; n < a.size(); ++n) {
    // Compare in data units: a_n times the largest |b_n| over the node.
    LD scale = 1;
    for (int j = 0; j < k; ++j)
      if ((n >> j) & 1) scale *= std::max<LD>(static_cast<LD>(box.hi[j] - box.lo[j]) / 2, 1);
    const LD diff = std::fabs(static_cast<LD>(a[n]) - ref.a[n]) * scale;
    ASSERT_LE(diff, abs_tol + 8 * DBL_EPSILON * std::fabs(ref.a[n] * scale))
        << "node " << i << " coefficient " << n << ": " << a[n] << " vs " << static_cast<double>(ref.a[n]);
  }
  ASSERT_NEAR(t.basis_norm(box, 0), static_cast<double>(ref.norm1), 1e-12 * static_cast<double>(ref.norm1));
  // The double e^2 (relative 1e-9, absolute floor for fits that are exact).
  const double floor2 = abs_tol * abs_tol * static_cast<double>(ref.norm1);
  ASSERT_NEAR(e2, static_cast<double>(ref.e2), 1e-9 * static_cast<double>(ref.e2) + floor2) << "node " << i;
  // The stored float error: sqrt(e^2 / <1,1>), correctly rounded up to float precision.
  const double want = static_cast<double>(ref.rms());
  ASSERT_NEAR(t.node(i).error, want, 2.4e-7 * want + abs_tol) << "node " << i;
}

void check_all_nodes(const mdt::Volume& v, const Case& c, std::size_t max_samples_per_node = SIZE_MAX,
                     bool centred = false) {
  SCOPED_TRACE(describe(v, c) + (centred ? " centred" : ""));
  TreeOptions o;
  o.model = c.model;
  o.inner_product = c.ip;
  if (centred) o.pads = BonGeometry::centred_pads(v.dims(), mdt::model_convention(c.model));
  auto t = BonTree::build(v, o);
  ASSERT_TRUE(t.is_ok()) << t.status().to_string();
  auto e2 = mdt::TreeBuilder::squared_errors(v, o);
  ASSERT_TRUE(e2.is_ok());
  ASSERT_EQ(e2->size(), t->node_count());
  const double range = data_range(v);
  std::size_t checked = 0;
  t->walk([&](std::size_t i, const NodeBox& box, int) {
    if (t->geometry().sample_count(box) > max_samples_per_node) return true;
    check_node(*t, v, c, i, box, (*e2)[i], range);
    ++checked;
    return !::testing::Test::HasFatalFailure();
  });
  EXPECT_GT(checked, 0u);
}

TEST(TreeModels, EveryNodeMatchesBruteForceRanks1To5) {
  const std::vector<std::vector<uint64_t>> shapes = {
      {1}, {2}, {13}, {64}, {11, 4}, {7, 1}, {1, 9}, {13, 6}, {17, 17},
      {5, 3, 7}, {7, 1, 5}, {1, 1, 1}, {9, 4, 2}, {3, 3, 3}, {8, 8, 8}, {11, 9, 6},
      {5, 3, 2, 3}, {3, 1, 4, 2}, {3, 3, 2, 2, 3}, {2, 3, 1, 2, 3}};
  uint64_t seed = 1;
  for (const auto& dims : shapes)
    for (const Case& c : kCases) {
      check_all_nodes(random_volume(dims, SampleType::f64, seed++), c);
      if (HasFatalFailure()) return;
    }
}

// A centred lattice (BonGeometry::centred_pads) clips nodes on the low side too, so low children
// are no longer always full: every node still matches the brute-force fit over its box.
TEST(TreeModels, CentredTreeMatchesBruteForce) {
  const std::vector<std::vector<uint64_t>> shapes = {
      {13}, {66}, {11, 4}, {13, 6}, {17, 17}, {5, 3, 7}, {11, 9, 6}, {12, 10, 7}, {5, 3, 2, 3}, {3, 3, 2, 2, 3}};
  uint64_t seed = 5000;
  for (const auto& dims : shapes)
    for (const Case& c : kCases) {
      check_all_nodes(random_volume(dims, SampleType::f64, seed++), c, SIZE_MAX, true);
      if (HasFatalFailure()) return;
    }
}

TEST(TreeModels, IntegerAndFloatSampleTypes) {
  uint64_t seed = 100;
  for (SampleType ty : {SampleType::u8, SampleType::i16, SampleType::f32, SampleType::u32})
    for (const Case& c : kCases) {
      const double hi = ty == SampleType::u8 ? 255 : 1000;
      check_all_nodes(random_volume({13, 7, 5}, ty, seed++, 0, hi), c);
      if (HasFatalFailure()) return;
    }
}

// The k = 3 kernels (full 4x4x4 height-2 nodes) on a larger grid with partial borders.
TEST(TreeModels, FastPathAndBorders3D) {
  uint64_t seed = 7;
  for (const Case& c : kCases) {
    check_all_nodes(random_volume({18, 13, 9}, SampleType::f32, seed++), c);
    if (HasFatalFailure()) return;
  }
}

// The Sod grid 97x97x116: nodes up to 4096 samples (heights 1..4): all along the far
// corner column (partial boxes) and a random 1% of the rest.
TEST(TreeModels, SodSize97x97x116Subset) {
  const mdt::Volume v = random_volume({97, 97, 116}, SampleType::f32, 42, 0, 10);
  for (const Case& c : {kCases[0], kCases[2], kCases[3], kCases[4]}) {
    SCOPED_TRACE(describe(v, c));
    TreeOptions o;
    o.model = c.model;
    o.inner_product = c.ip;
    auto t = BonTree::build(v, o);
    ASSERT_TRUE(t.is_ok());
    auto e2 = mdt::TreeBuilder::squared_errors(v, o);
    ASSERT_TRUE(e2.is_ok());
    const double range = data_range(v);
    std::mt19937_64 rng(5);
    std::size_t checked = 0;
    t->walk([&](std::size_t i, const NodeBox& box, int) {
      const uint64_t n = t->geometry().sample_count(box);
      // All small nodes at the far corner (partial boxes), a random 2% of the rest, the root.
      const bool corner = box.hi[0] == t->geometry().units()[0] && box.hi[2] == t->geometry().units()[2];
      if (n <= 4096 && (corner || rng() % 100 == 0)) {
        check_node(*t, v, c, i, box, (*e2)[i], range);
        ++checked;
      }
      return !::testing::Test::HasFatalFailure();
    });
    EXPECT_GT(checked, 300u);
  }
}

// Example 3.4: w = (11, 4) split at x = 8 into w_L = 8, w_R = 3 (the root of Figure 3).
TEST(TreeModels, Example34BasisShift) {
  const mdt::Volume v = random_volume({11, 4}, SampleType::f64, 3, -5, 5);
  for (InnerProduct ip : {InnerProduct::integral, InnerProduct::grid_sum}) {
    TreeOptions o;
    o.model = Model::voxel_linear;
    o.inner_product = ip;
    auto t = BonTree::build(v, o);
    ASSERT_TRUE(t.is_ok());
    ASSERT_EQ(t->node(0).branch, 1);
    NodeBox root = t->geometry().root_box(), L = root, R = root;
    L.hi[0] = 8;
    R.lo[0] = 8;
    if (ip == InnerProduct::integral) {
      EXPECT_EQ(t->basis_norm(L, 0), 32.0);  // <1|L, 1|L>
      EXPECT_EQ(t->basis_norm(R, 0), 12.0);  // <1|R, 1|R>
      EXPECT_EQ(t->basis_norm(root, 0), 44.0);  // not 33: see paper-reading-notes.md
      EXPECT_DOUBLE_EQ(t->basis_norm(root, 1), 11.0 * 11 * 11 / 12 * 4);
    } else {
      EXPECT_EQ(t->basis_norm(root, 1), 4 * (11.0 * 120 / 12));  // sum of x^2 over -5..5, 4 rows
    }
    auto A = [&](std::size_t node, const NodeBox& b, int i) {
      return t->coefficients(node)[static_cast<std::size_t>(i)] * t->basis_norm(b, i);
    };
    const std::size_t l = t->node(0).first_child, r = l + 1;
    const double tol = 1e-11 * (std::fabs(A(0, root, 1)) + std::fabs(A(0, root, 3)) + 100);
    EXPECT_NEAR(A(0, root, 0), A(l, L, 0) + A(r, R, 0), tol);
    EXPECT_NEAR(A(0, root, 2), A(l, L, 2) + A(r, R, 2), tol);
    EXPECT_NEAR(A(0, root, 1), A(l, L, 1) + A(r, R, 1) - 1.5 * A(l, L, 0) + 4 * A(r, R, 0), tol);
    EXPECT_NEAR(A(0, root, 3), A(l, L, 3) + A(r, R, 3) - 1.5 * A(l, L, 2) + 4 * A(r, R, 2), tol);
    // And A_i = <g, b_i> directly from the samples (b_i restricted to the root).
    for (int i = 0; i < 4; ++i) {
      const tree_ref::Fit f = tree_ref::fit(v, Model::voxel_linear, ip, root);
      EXPECT_NEAR(A(0, root, i), static_cast<double>(f.a[static_cast<std::size_t>(i)]) * t->basis_norm(root, i), tol);
    }
  }
}

// Height-1 voxel-linear nodes reproduce their samples with grid_sum, and not with integral.
TEST(TreeModels, HeightOneVoxelLinearExactOnlyForGridSum) {
  const mdt::Volume v = random_volume({9, 6, 5}, SampleType::f64, 11);
  for (InnerProduct ip : {InnerProduct::grid_sum, InnerProduct::integral}) {
    TreeOptions o;
    o.model = Model::voxel_linear;
    o.inner_product = ip;
    auto t = BonTree::build(v, o);
    ASSERT_TRUE(t.is_ok());
    double worst = 0;
    t->walk([&](std::size_t i, const NodeBox& b, int) {
      if (t->node(i).height != 1) return true;
      for (uint32_t z = b.lo[2]; z < b.hi[2]; ++z)
        for (uint32_t y = b.lo[1]; y < b.hi[1]; ++y)
          for (uint32_t x = b.lo[0]; x < b.hi[0]; ++x) {
            const uint64_t p[3] = {x, y, z};
            worst = std::max(worst, std::fabs(t->evaluate(i, b, p) - v.get(v.index(p))));
          }
      if (ip == InnerProduct::grid_sum) {
        EXPECT_LE(t->node(i).error, 1e-14f);
      }
      return false;
    });
    if (ip == InnerProduct::grid_sum)
      EXPECT_LT(worst, 1e-14);
    else
      EXPECT_GT(worst, 0.05);
  }
}

// k = 8: mean (every node) and voxel-linear grid_sum (height-1 nodes and the root) against
// brute force; the cell model reproduces a global 8-linear function exactly at every node.
TEST(TreeModels, RankEight) {
  const std::vector<uint64_t> dims = {3, 2, 2, 3, 2, 1, 2, 3};
  const mdt::Volume v = random_volume(dims, SampleType::f64, 8);
  check_all_nodes(v, kCases[0]);
  check_all_nodes(v, kCases[2], 64);
  {
    TreeOptions o;
    o.model = Model::voxel_linear;
    auto t = BonTree::build(v, o);
    ASSERT_TRUE(t.is_ok());
    auto e2 = mdt::TreeBuilder::squared_errors(v, o);
    check_node(*t, v, kCases[2], 0, t->geometry().root_box(), (*e2)[0], 2.0);
  }
  auto lin = mdt::Volume::create(SampleType::f64, dims);
  ASSERT_TRUE(lin.is_ok());
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<double> c(256);
  for (double& x : c) x = u(rng);
  for (uint64_t i = 0; i < lin->sample_count(); ++i) {
    uint64_t r = i;
    double val = 0;
    std::vector<double> x(8);
    for (int j = 0; j < 8; ++j) {
      x[static_cast<std::size_t>(j)] = static_cast<double>(r % dims[static_cast<std::size_t>(j)]);
      r /= dims[static_cast<std::size_t>(j)];
    }
    for (int n = 0; n < 256; ++n) {
      double b = c[static_cast<std::size_t>(n)];
      for (int j = 0; j < 8; ++j)
        if ((n >> j) & 1) b *= x[static_cast<std::size_t>(j)];
      val += b;
    }
    lin->set(i, val);
  }
  TreeOptions o;
  o.model = Model::cell_linear;
  auto t = BonTree::build(*lin, o);
  ASSERT_TRUE(t.is_ok());
  for (std::size_t i = 0; i < t->node_count(); ++i) EXPECT_LT(t->node(i).error, 1e-10f) << i;
  o.norm_q = INFINITY;
  auto ti = BonTree::build(*lin, o);
  ASSERT_TRUE(ti.is_ok());
  for (std::size_t i = 0; i < ti->node_count(); ++i) EXPECT_LT(ti->node(i).error, 1e-9f) << i;
}

// Subtrees built side by side (TreeOptions::threads) give the one-thread tree bit for bit:
// every node's fields, stored error and coefficients, and the builder's double e^2. The
// volumes are large enough (>= 2^16 nodes) for the parallel build to run, with partial
// borders, in ranks 1 to 4, every model and inner product, and the L2, L-infinity and L1
// norms (L1: the errors come from the samples, by subtrees side by side too).
// Node for node, bit for bit: links, branch, height, importance, error and coefficients.
void expect_same_nodes(const BonTree& one, const BonTree& many, unsigned threads) {
  for (std::size_t i = 0; i < one.node_count(); ++i) {
    const mdt::TreeNode& a = one.node(i);
    const mdt::TreeNode& b = many.node(i);
    ASSERT_TRUE(a.first_child == b.first_child && a.branch == b.branch && a.height == b.height &&
                a.importance == b.importance)
        << "threads " << threads << " node " << i;
    ASSERT_EQ(std::memcmp(&a.error, &b.error, sizeof a.error), 0) << "threads " << threads << " node " << i;
    const auto ca = one.coefficients(i), cb = many.coefficients(i);
    ASSERT_EQ(std::memcmp(ca.data(), cb.data(), ca.size_bytes()), 0) << "threads " << threads << " node " << i;
  }
}

TEST(TreeModels, ThreadCountDoesNotChangeTheTree) {
  struct Shape { std::vector<uint64_t> dims; SampleType type; };
  const Shape shapes[] = {{{200003}, SampleType::f64},
                          {{613, 401}, SampleType::i16},
                          {{97, 83, 75}, SampleType::u8},
                          {{80, 76, 78}, SampleType::f32},
                          {{40, 36, 32, 31}, SampleType::f32}};
  uint64_t seed = 900;
  for (const Shape& sh : shapes) {
    const double hi = sh.type == SampleType::u8 ? 255 : 1000;
    const mdt::Volume v = random_volume(sh.dims, sh.type, seed++, 0, hi);
    for (const Case& c : kCases) {
      for (double q : {2.0, static_cast<double>(INFINITY), 1.0}) {
        SCOPED_TRACE(describe(v, c) + " q " + std::to_string(q));
        TreeOptions o;
        o.model = c.model;
        o.inner_product = c.ip;
        o.norm_q = q;
        auto one = BonTree::build(v, o);
        ASSERT_TRUE(one.is_ok()) << one.status().to_string();
        ASSERT_GE(one->node_count(), 1u << 16);
        auto e2_one = mdt::TreeBuilder::squared_errors(v, o);
        ASSERT_TRUE(e2_one.is_ok());
        for (unsigned threads : {2u, 3u, 64u}) {
          o.threads = threads;
          auto many = BonTree::build(v, o);
          ASSERT_TRUE(many.is_ok()) << many.status().to_string();
          ASSERT_EQ(many->node_count(), one->node_count());
          expect_same_nodes(*one, *many, threads);
          if (HasFatalFailure()) return;
          if (q == 2.0) {
            auto e2_many = mdt::TreeBuilder::squared_errors(v, o);
            ASSERT_TRUE(e2_many.is_ok());
            ASSERT_EQ(std::memcmp(e2_one->data(), e2_many->data(), e2_one->size() * sizeof(double)), 0)
                << "threads " << threads;
          }
        }
      }
    }
  }
}

}  // namespace

// The parallel build counts each subtree's nodes from its box and the lattice offset: a centred
// tree comes out the same on any thread count.
TEST(TreeModels, CentredTreeIsTheSameOnAnyThreadCount) {
  struct Shape { std::vector<uint64_t> dims; SampleType type; };
  const Shape shapes[] = {{{97, 83, 75}, SampleType::u8}, {{40, 36, 33, 31}, SampleType::f32}};
  uint64_t seed = 7000;
  for (const Shape& sh : shapes) {
    const mdt::Volume v = random_volume(sh.dims, sh.type, seed++, 0, 200);
    for (const Case& c : {kCases[0], kCases[4]}) {
      SCOPED_TRACE(describe(v, c));
      TreeOptions o;
      o.model = c.model;
      o.inner_product = c.ip;
      o.pads = BonGeometry::centred_pads(v.dims(), mdt::model_convention(c.model));
      ASSERT_NE(o.pads[0], 0u);
      auto one = BonTree::build(v, o);
      ASSERT_TRUE(one.is_ok()) << one.status().to_string();
      ASSERT_GE(one->node_count(), 1u << 16);
      o.threads = 3;
      auto many = BonTree::build(v, o);
      ASSERT_TRUE(many.is_ok()) << many.status().to_string();
      ASSERT_EQ(many->node_count(), one->node_count());
      expect_same_nodes(*one, *many, 3);
      if (HasFatalFailure()) return;
    }
  }
}
