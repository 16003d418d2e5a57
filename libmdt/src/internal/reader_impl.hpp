// Private: the state of an open .mdt file and the walker shared by decode, traversal and check.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <vector>

#include "internal/format.hpp"
#include "internal/grid.hpp"
#include "internal/page.hpp"
#include "mdt/codec.hpp"
#include "mdt/tree.hpp"

namespace mdt {

namespace detail {

// A page once loaded: its records, leaves and (lazily) its decoded grid and rebuilt tree.
struct PageState {
  std::vector<Record> records;          // heights H..P-1, BFS order
  PageLeaves leaves;                    // every leaf inside the page
  bool samples_loaded = false;
  Volume grid;                          // page grid (decoded)
  OwnedRange grid_range;                // global sample range of the grid
  std::optional<BonTree> local;         // rebuilt tree over the grid (for nodes below H)
  std::vector<std::pair<NodeBox, int>> frontier;  // first implicit level (box, height)
};

// What the walker knows about a node.
struct NodeView {
  NodeBox box;
  int height = 0;
  int depth = 0;
  const double* coef = nullptr;  // model coefficients (stored or rebuilt); null at sample level
  double error = 0;
  uint8_t importance = 255;
  bool file_leaf = false;        // cannot descend: the file stores no detail below
  bool sample_level = false;     // height 0: a single voxel (voxel models) or cell (cell model)
  bool from_grid = false;        // emit the decoded page samples rather than the model
  const PageState* page = nullptr;  // set when inside a page whose grid is loaded
};

}  // namespace detail

struct Reader::Impl {
  // Source.
  int fd = -1;
  std::span<const uint8_t> mem;
  uint64_t file_size = 0;
  DecodeLimits limits;
  // Parsed tables.
  detail::Header h;
  FileInfo info;
  BonGeometry geom;
  std::vector<detail::Record> top;
  std::vector<detail::PageIndexEntry> index;
  uint64_t page_data_offset = 0, page_data_size = 0;
  std::map<uint64_t, std::shared_ptr<detail::PageState>> cache;
  DecodeStats stats;
  detail::LeafEvaluator eval;
  detail::PageScratch scratch;  // decode buffers lent from page to page
  Volume spare_grid;            // a released page grid, reused by the next page
  detail::PageLeaves scratch_leaves;
  std::vector<std::pair<NodeBox, int>> bfs_level, bfs_next;

  ~Impl();
  Status read_at(uint64_t offset, std::size_t n, std::vector<uint8_t>& out);
  Status load(std::span<const uint8_t> head_probe);
  Status validate_top();
  // Loads a page's records (and, when `samples`, its decoded grid and rebuilt tree).
  Result<std::shared_ptr<detail::PageState>> page(uint64_t p, const NodeBox& root, bool samples);
};

namespace detail {

// Drives a DFS over the stored and rebuilt tree.
// decide(v): 0 = skip the node, 1 = use it as one object (emit), 2 = descend.
// Nodes that cannot descend (file leaves, sample level) are emitted when decide says 2.
struct Walker {
  Reader::Impl& r;
  std::function<int(const NodeView&)> decide;
  std::function<void(const NodeView&)> emit;
  std::array<bool, kMaxDims> flip{};  // visit the high child first along these axes
  bool need_samples_below_h = true;   // descending below H needs the page grid
  // Drop each page from the cache once its subtree is walked (a DFS never returns to it),
  // keeping its grid's storage for the next page: one-pass decodes hold one page at a time.
  bool release_pages = false;

  Status run();

 private:
  Status walk_page(uint64_t p, const NodeBox& root, int depth);
  Status walk_local(PageState& ps, std::size_t li, const NodeBox& box, int depth);
  Status walk_samples(const PageState& ps, const NodeBox& box, int height, int depth);
  std::vector<unsigned> order(uint8_t branch) const;
  void release(uint64_t p);
};

}  // namespace detail
}  // namespace mdt
