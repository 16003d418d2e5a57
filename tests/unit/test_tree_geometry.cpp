// BON structure: Figure 3's 11x4 by hand, an independent recursion of the rule for many
// shapes, node counts (~n/7 in 3-D, ~n/15 in 4-D), depth, level order and contiguity.
#include <gtest/gtest.h>

#include <functional>
#include <random>
#include <span>
#include <vector>

#include "mdt/tree.hpp"
#include "test_tree_reference.hpp"

namespace {

using mdt::BonGeometry;
using mdt::BonTree;
using mdt::Convention;
using mdt::Model;
using mdt::NodeBox;
using mdt::TreeOptions;

mdt::Volume ramp_volume(std::vector<uint64_t> dims, mdt::SampleType t = mdt::SampleType::f32) {
  auto v = mdt::Volume::create(t, dims);
  EXPECT_TRUE(v.is_ok());
  for (uint64_t i = 0; i < v->sample_count(); ++i) v->set(i, static_cast<double>((i * 7919) % 101));
  return std::move(v).value();
}

struct Expect {
  uint32_t lo0, hi0, lo1, hi1;
  int height;
  uint8_t branch;
  uint32_t first_child;
};

void expect_tree(const BonTree& t, const std::vector<Expect>& want) {
  ASSERT_EQ(t.node_count(), want.size());
  std::vector<NodeBox> boxes(t.node_count());
  t.walk([&](std::size_t i, const NodeBox& b, int) {
    boxes[i] = b;
    return true;
  });
  for (std::size_t i = 0; i < want.size(); ++i) {
    SCOPED_TRACE("node " + std::to_string(i));
    EXPECT_EQ(boxes[i].lo[0], want[i].lo0);
    EXPECT_EQ(boxes[i].hi[0], want[i].hi0);
    EXPECT_EQ(boxes[i].lo[1], want[i].lo1);
    EXPECT_EQ(boxes[i].hi[1], want[i].hi1);
    EXPECT_EQ(t.node(i).height, want[i].height);
    EXPECT_EQ(t.node(i).branch, want[i].branch);
    EXPECT_EQ(t.node(i).first_child, want[i].first_child);
  }
}

// Figure 3: 11 x 4 voxels. Root height 4 splits x at 8 only; [8,11) does not branch at
// height 3 (3 <= 4), then splits both axes at height 2; [10,11) columns split only in y.
TEST(TreeGeometry, Figure3VoxelByHand) {
  TreeOptions o;
  o.model = Model::voxel_mean;
  auto t = BonTree::build(ramp_volume({11, 4}), o);
  ASSERT_TRUE(t.is_ok()) << t.status().to_string();
  EXPECT_EQ(t->geometry().root_height(), 4);
  expect_tree(*t, {
                      {0, 11, 0, 4, 4, 1, 1},
                      {0, 8, 0, 4, 3, 1, 3},   {8, 11, 0, 4, 3, 0, 5},
                      {0, 4, 0, 4, 2, 3, 6},   {4, 8, 0, 4, 2, 3, 10},  {8, 11, 0, 4, 2, 3, 14},
                      {0, 2, 0, 2, 1, 3, 0},   {2, 4, 0, 2, 1, 3, 0},   {0, 2, 2, 4, 1, 3, 0},
                      {2, 4, 2, 4, 1, 3, 0},   {4, 6, 0, 2, 1, 3, 0},   {6, 8, 0, 2, 1, 3, 0},
                      {4, 6, 2, 4, 1, 3, 0},   {6, 8, 2, 4, 1, 3, 0},   {8, 10, 0, 2, 1, 3, 0},
                      {10, 11, 0, 2, 1, 2, 0}, {8, 10, 2, 4, 1, 3, 0},  {10, 11, 2, 4, 1, 2, 0},
                  });
  const auto levels = t->level_summary();
  ASSERT_EQ(levels.size(), 4u);  // depth 4
  EXPECT_EQ(levels[0].nodes, 1u);
  EXPECT_EQ(levels[1].nodes, 2u);
  EXPECT_EQ(levels[2].nodes, 3u);
  EXPECT_EQ(levels[3].nodes, 12u);
}

// The same grid as cells: 10 x 3 cells.
TEST(TreeGeometry, Figure3CellByHand) {
  TreeOptions o;
  o.model = Model::cell_linear;
  auto t = BonTree::build(ramp_volume({11, 4}), o);
  ASSERT_TRUE(t.is_ok()) << t.status().to_string();
  EXPECT_EQ(t->geometry().units()[0], 10u);
  EXPECT_EQ(t->geometry().units()[1], 3u);
  expect_tree(*t, {
                      {0, 10, 0, 3, 4, 1, 1},
                      {0, 8, 0, 3, 3, 1, 3},  {8, 10, 0, 3, 3, 0, 5},
                      {0, 4, 0, 3, 2, 3, 6},  {4, 8, 0, 3, 2, 3, 10}, {8, 10, 0, 3, 2, 2, 14},
                      {0, 2, 0, 2, 1, 3, 0},  {2, 4, 0, 2, 1, 3, 0},  {0, 2, 2, 3, 1, 1, 0},
                      {2, 4, 2, 3, 1, 1, 0},  {4, 6, 0, 2, 1, 3, 0},  {6, 8, 0, 2, 1, 3, 0},
                      {4, 6, 2, 3, 1, 1, 0},  {6, 8, 2, 3, 1, 1, 0},  {8, 10, 0, 2, 1, 3, 0},
                      {8, 10, 2, 3, 1, 1, 0},
                  });
}

// Independent recursion of the rule vs the built tree for many shapes and ranks 1..8.
TEST(TreeGeometry, MatchesIndependentRecursion) {
  const std::vector<std::vector<uint64_t>> shapes = {
      {1}, {2}, {3}, {17}, {64}, {11, 4}, {1, 9}, {7, 1, 5}, {13, 7, 3}, {5, 5, 5}, {16, 16, 16},
      {9, 2, 3, 5}, {3, 4, 5, 2, 3}, {2, 3, 2, 2, 3, 2}, {3, 2, 2, 1, 2, 2, 2}, {2, 3, 2, 2, 2, 3, 2, 2}};
  for (const auto& dims : shapes) {
    for (Model m : {Model::voxel_mean, Model::cell_linear}) {
      for (int extra : {0, 2}) {
        SCOPED_TRACE(::testing::Message() << "rank " << dims.size() << " dims[0] " << dims[0] << " model "
                                          << mdt::model_name(m) << " extra height " << extra);
        const mdt::Volume v = ramp_volume(dims);
        auto g = BonGeometry::create(dims, mdt::model_convention(m));
        ASSERT_TRUE(g.is_ok());
        TreeOptions o;
        o.model = m;
        o.root_height = extra ? g->root_height() + extra : 0;
        auto t = BonTree::build(v, o);
        ASSERT_TRUE(t.is_ok()) << t.status().to_string();
        std::vector<uint64_t> units;
        for (std::size_t j = 0; j < dims.size(); ++j) units.push_back(t->geometry().units()[j]);
        const auto ref = tree_ref::reference_structure(units, t->geometry().root_height());
        ASSERT_EQ(t->node_count(), ref.size());
        std::vector<NodeBox> boxes(t->node_count());
        std::vector<int> depth(t->node_count(), -1);
        t->walk([&](std::size_t i, const NodeBox& b, int d) {
          boxes[i] = b;
          depth[i] = d;
          return true;
        });
        for (std::size_t i = 0; i < ref.size(); ++i) {
          ASSERT_EQ(t->node(i).height, ref[i].height) << i;
          ASSERT_EQ(t->node(i).branch, ref[i].branch) << i;
          ASSERT_EQ(t->node(i).first_child, ref[i].first_child) << i;
          ASSERT_EQ(depth[i], t->geometry().root_height() - ref[i].height) << i;  // walk visits all
          for (std::size_t j = 0; j < dims.size(); ++j) {
            ASSERT_EQ(boxes[i].lo[j], ref[i].box.lo[j]) << i;
            ASSERT_EQ(boxes[i].hi[j], ref[i].box.hi[j]) << i;
          }
        }
      }
    }
  }
}

TEST(TreeGeometry, NodeCountsFollowThePaper) {
  // Voxel models: about n/7 nodes in 3-D and n/15 in 4-D (§4.2.1).
  {
    auto t = BonTree::build(ramp_volume({64, 64, 64}, mdt::SampleType::u8), {});
    ASSERT_TRUE(t.is_ok());
    EXPECT_EQ(t->node_count(), 37449u);  // 32^3 + 16^3 + ... + 1
    EXPECT_NEAR(static_cast<double>(t->node_count()) / (64.0 * 64 * 64), 1.0 / 7, 1e-4);
    EXPECT_EQ(t->level_summary().size(), 6u);
  }
  {
    auto t = BonTree::build(ramp_volume({16, 16, 16, 16}, mdt::SampleType::u8), {});
    ASSERT_TRUE(t.is_ok());
    EXPECT_EQ(t->node_count(), 4369u);  // 8^4 + 4^4 + 2^4 + 1
    EXPECT_NEAR(static_cast<double>(t->node_count()) / 65536.0, 1.0 / 15, 1e-4);
  }
  {
    // Uneven, non-power-of-two: the BON count is prod ceil(n/2^h) per level, far fewer than a
    // full octree of the padded 128^3 grid would need.
    auto t = BonTree::build(ramp_volume({97, 97, 116}, mdt::SampleType::u8), {});
    ASSERT_TRUE(t.is_ok());
    uint64_t want = 0;
    for (int h = 1; h <= 7; ++h) {
      const uint64_t s = uint64_t{1} << h;
      want += ((97 + s - 1) / s) * ((97 + s - 1) / s) * ((116 + s - 1) / s);
    }
    EXPECT_EQ(t->node_count(), want);
    EXPECT_LT(static_cast<double>(t->node_count()), 97.0 * 97 * 116 / 7 * 1.1);
  }
}

TEST(TreeGeometry, SiblingsContiguousAndLevelOrder) {
  auto t = BonTree::build(ramp_volume({13, 6, 9}), {});
  ASSERT_TRUE(t.is_ok());
  std::vector<int> parent_count(t->node_count(), 0);
  for (std::size_t i = 0; i < t->node_count(); ++i) {
    const auto& n = t->node(i);
    if (i > 0) {
      ASSERT_GE(t->node(i - 1).height, n.height);  // level order: heights never rise
    }
    if (n.height <= 1) continue;
    ASSERT_GT(n.first_child, i);  // links only point forward
    for (int c = 0; c < BonGeometry::child_count(n.branch); ++c) {
      ASSERT_LT(n.first_child + static_cast<std::size_t>(c), t->node_count());
      ++parent_count[n.first_child + static_cast<std::size_t>(c)];
      ASSERT_EQ(t->node(n.first_child + static_cast<std::size_t>(c)).height, n.height - 1);
    }
  }
  for (std::size_t i = 1; i < t->node_count(); ++i) EXPECT_EQ(parent_count[i], 1) << i;
}

TEST(TreeGeometry, EdgeShapesAndErrors) {
  {
    auto t = BonTree::build(ramp_volume({1, 1, 1}), {});
    ASSERT_TRUE(t.is_ok());
    ASSERT_EQ(t->node_count(), 1u);
    EXPECT_EQ(t->node(0).height, 1);
    EXPECT_EQ(t->node(0).branch, 0);
  }
  {
    TreeOptions o;
    o.model = Model::cell_linear;
    auto t = BonTree::build(ramp_volume({1, 1, 1}), o);
    ASSERT_TRUE(t.is_ok());
    ASSERT_EQ(t->node_count(), 1u);
    EXPECT_EQ(t->geometry().sample_count(t->geometry().root_box()), 1u);
  }
  {
    auto g = BonGeometry::create(std::vector<uint64_t>{5, 1, 3}, Convention::cell);
    ASSERT_TRUE(g.is_ok());
    EXPECT_EQ(g->units()[1], 1u);
    const NodeBox r = g->root_box();
    EXPECT_EQ(g->sample_hi_inclusive(r, 1), 0u);
    EXPECT_EQ(g->sample_hi_inclusive(r, 0), 4u);
    EXPECT_EQ(g->sample_count(r), 15u);
  }
  EXPECT_EQ(BonGeometry::create(std::vector<uint64_t>{}, Convention::voxel).code(), mdt::Error::invalid_argument);
  EXPECT_EQ(BonGeometry::create(std::vector<uint64_t>(9, 2), Convention::voxel).code(), mdt::Error::invalid_argument);
  EXPECT_EQ(BonGeometry::create(std::vector<uint64_t>{4, 0}, Convention::voxel).code(), mdt::Error::invalid_argument);
  EXPECT_EQ(BonGeometry::create(std::vector<uint64_t>{11, 4}, Convention::voxel, 3).code(),
            mdt::Error::invalid_argument);  // 2^3 < 11
  auto g = BonGeometry::create(std::vector<uint64_t>{11, 4}, Convention::voxel, 6);
  ASSERT_TRUE(g.is_ok());
  EXPECT_EQ(g->root_height(), 6);
  // Lattice offsets that need a root above height 32 (2^31 units and an offset of 2^32 - 1:
  // height 33) are refused; they made a geometry no file can hold.
  const std::vector<uint64_t> widest{uint64_t{1} << 31};
  const std::vector<uint32_t> far{0xFFFFFFFFu}, near{uint32_t{1} << 30};
  EXPECT_EQ(BonGeometry::create(widest, Convention::voxel, 0, far).code(), mdt::Error::invalid_argument);
  auto tall = BonGeometry::create(widest, Convention::voxel, 0, near);
  ASSERT_TRUE(tall.is_ok()) << tall.status().to_string();
  EXPECT_EQ(tall->root_height(), 32);
  TreeOptions bad;
  bad.norm_q = 0.5;
  EXPECT_EQ(BonTree::build(ramp_volume({4, 4}), bad).code(), mdt::Error::invalid_argument);
  bad.norm_q = std::nan("");
  EXPECT_EQ(BonTree::build(ramp_volume({4, 4}), bad).code(), mdt::Error::invalid_argument);
}

// The centred lattice (format-spec §3.1): pad = 2^ceil(log2(ceil(u/2))) - floor(u/2) units per
// axis, worked by hand; the root is no taller; every node is its lattice cell clipped to the
// grid and its children tile it; and the highest node that splits an axis spans the whole axis
// and splits it at floor(u/2), so the halves of every axis are unions of whole subtrees.
TEST(TreeGeometry, CentredLatticeSplitsEveryAxisAtItsHalf) {
  struct Pad { uint64_t samples; Convention c; uint32_t pad; };
  const Pad pads[] = {{66, Convention::voxel, 31}, {68, Convention::voxel, 30}, {70, Convention::voxel, 29},
                      {64, Convention::voxel, 0},  {65, Convention::voxel, 32}, {129, Convention::voxel, 64},  {48, Convention::voxel, 8},
                      {62, Convention::voxel, 1},  {42, Convention::voxel, 11}, {123, Convention::voxel, 3},
                      {1, Convention::voxel, 0},   {2, Convention::voxel, 0},   {3, Convention::voxel, 1},
                      {6, Convention::voxel, 1},   {67, Convention::cell, 31},  {2, Convention::cell, 0},
                      {1, Convention::cell, 0}};
  for (const Pad& p : pads) {
    const uint64_t d[1] = {p.samples};
    EXPECT_EQ(BonGeometry::centred_pads(d, p.c)[0], p.pad) << p.samples;
  }
  std::mt19937 rng(7);
  for (int trial = 0; trial < 60; ++trial) {
    const int k = 1 + trial % 3;
    std::vector<uint64_t> dims(static_cast<std::size_t>(k));
    for (auto& n : dims) n = 1 + rng() % 140;
    const Convention c = trial % 2 ? Convention::cell : Convention::voxel;
    const auto pads = BonGeometry::centred_pads(dims, c);
    auto plain = BonGeometry::create(dims, c);
    auto g = BonGeometry::create(dims, c, 0, std::span<const uint32_t>(pads.data(), dims.size()));
    ASSERT_TRUE(plain.is_ok() && g.is_ok());
    ASSERT_EQ(g->root_height(), plain->root_height());
    std::array<int, mdt::kMaxDims> first_split{};  // height of the highest node splitting each axis
    std::function<void(const NodeBox&, int)> visit = [&](const NodeBox& b, int h) {
      for (int j = 0; j < k; ++j) {  // the box is its lattice cell clipped to [0, units)
        const int64_t cell = ((static_cast<int64_t>(b.lo[j]) + pads[j]) >> h << h) - pads[j];
        ASSERT_EQ(b.lo[j], std::max<int64_t>(cell, 0));
        ASSERT_EQ(b.hi[j], std::min<int64_t>(cell + (int64_t{1} << h), g->units()[j]));
      }
      if (h == 0) return;
      const uint8_t br = g->branch(b, h);
      std::vector<NodeBox> kids;
      for (int cc = 0; cc < BonGeometry::child_count(br); ++cc) kids.push_back(g->child(b, h, br, cc));
      uint64_t vol = 0, cvol = 0;
      vol = 1;
      for (int j = 0; j < k; ++j) vol *= b.hi[j] - b.lo[j];
      for (const NodeBox& kb : kids) {
        uint64_t n = 1;
        for (int j = 0; j < k; ++j) {
          ASSERT_LT(kb.lo[j], kb.hi[j]);
          ASSERT_GE(kb.lo[j], b.lo[j]);
          ASSERT_LE(kb.hi[j], b.hi[j]);
          n *= kb.hi[j] - kb.lo[j];
        }
        cvol += n;
      }
      ASSERT_EQ(cvol, vol);  // disjoint (below) and covering
      for (int j = 0; j < k; ++j)
        if (br & (1u << j) && first_split[j] == 0) {
          first_split[j] = h;
          EXPECT_EQ(b.lo[j], 0u);
          EXPECT_EQ(b.hi[j], g->units()[j]);
          EXPECT_EQ(g->split_at(b, j, h), g->units()[j] / 2) << "axis " << j << " of " << dims[j];
        }
      for (const NodeBox& kb : kids) visit(kb, h - 1);
    };
    visit(g->root_box(), g->root_height());
    for (int j = 0; j < k; ++j) EXPECT_EQ(first_split[j] > 0, g->units()[j] >= 2) << "axis " << j;
  }
  const uint32_t too_far[1] = {64};
  const uint64_t d64[1] = {64};
  EXPECT_EQ(BonGeometry::create(d64, Convention::voxel, 6, too_far).code(), mdt::Error::invalid_argument);
}

TEST(TreeGeometry, ModelNames) {
  for (Model m : {Model::voxel_mean, Model::voxel_linear, Model::cell_linear})
    EXPECT_EQ(mdt::parse_model(mdt::model_name(m)), m);
  EXPECT_FALSE(mdt::parse_model("cubic").has_value());
  EXPECT_EQ(mdt::coefficient_count(Model::voxel_mean, 3), 1);
  EXPECT_EQ(mdt::coefficient_count(Model::voxel_linear, 4), 16);
  EXPECT_EQ(mdt::coefficient_count(Model::cell_linear, 8), 256);
  EXPECT_EQ(mdt::coefficient_count(Model::voxel_linear, 1), 2);
  EXPECT_EQ(mdt::coefficient_count(static_cast<Model>(9), 3), 0);  // names no model
  EXPECT_EQ(mdt::coefficient_count(Model::cell_linear, 0), 0);
  EXPECT_EQ(mdt::coefficient_count(Model::cell_linear, 9), 0);
  EXPECT_EQ(mdt::coefficient_count(Model::voxel_mean, 40), 0);
  EXPECT_EQ(mdt::model_convention(Model::cell_linear), Convention::cell);
}

}  // namespace
