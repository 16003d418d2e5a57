// Private: the state of an open .mdt file and the walker shared by decode, traversal and check.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <set>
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
  // Page cache budget (TraversalOptions::page_cache_bytes): the page's place in the order
  // of walking (Reader::Impl::lru; 0: not in it) and the bytes counted for it there.
  uint64_t lru_stamp = 0, lru_bytes = 0;
  uint64_t frame_stamp = 0;  // the traversal (Reader::Impl::frame_id) that last walked it
  // The bytes the page holds: samples, rebuilt tree, records and leaves.
  uint64_t memory_bytes() const noexcept;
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
  // A height-1 voxel-linear node of the grid-sum model: in exact arithmetic its 2^k
  // coefficients interpolate its samples, so a view may draw it as it is; a decode may not,
  // since stored (f32) and evaluated coefficients round (§8: descend unless within the bound).
  bool exact_model = false;
  bool sample_level = false;     // height 0: a single voxel (voxel models) or cell (cell model)
  bool from_grid = false;        // emit the decoded page samples rather than the model
  bool rebuilt = false;          // a node of a page tree rebuilt from the decoded samples
  const PageState* page = nullptr;  // set when inside a page whose grid is loaded
};

// Buffers one page decode borrows: one set per decoding thread.
struct PageWorkspace {
  PageScratch scratch;  // decode buffers lent from page to page
  PageLeaves leaves;
  std::vector<std::pair<NodeBox, int>> level, next;  // BFS: a page level holds tens of thousands of boxes
};

struct Walker;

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
  // The cache's budget in bytes for this traversal (0: none), and the pages walked under it
  // in the order they were last walked ((stamp, page); an entry whose page is gone or was
  // walked again since is stale and skipped), with the bytes they hold.
  uint64_t cache_budget = 0, lru_clock = 0, lru_total = 0;
  uint64_t frame_id = 0;  // counts traversals: pages walked in this one or the last are kept longest
  std::set<std::pair<uint64_t, uint64_t>> lru;
  DecodeStats stats;
  detail::LeafEvaluator eval;
  // An importance-weighted file's IMPORTANCE section: nodes rebuilt from a page get their
  // importance from the decoded samples with it (without it, 255: full weight).
  std::optional<ImportanceFunction> importance;
  detail::PageWorkspace ws;         // the calling thread's page buffers
  std::vector<Volume> spare_grids;  // released page grids, reused by the next pages
  // Parallel decode (DecodeOptions::threads): the pages a decode will need whole, in the
  // order it needs them, and each one's place in that list. When the walk asks for the samples
  // of a planned page, it and the next pages of the plan are decoded at once, one per thread.
  std::vector<std::pair<uint64_t, NodeBox>> plan;
  std::vector<char> plan_local;  // per planned page: the walk also needs its rebuilt tree
  std::map<uint64_t, std::size_t> plan_pos;
  unsigned plan_threads = 1;
  std::vector<detail::PageWorkspace> worker_ws;

  ~Impl();
  // What a coarser cut at `bound` (data units) compares with it for node v, so that a node it
  // evaluates is within `bound` of the original samples (format-spec/mdt-format.md §8 step 3): the
  // stored nodal error (against the original), or for a node rebuilt from a lossy page's
  // decoded samples its rebuilt error plus the part of the file's bound Error_Bound that
  // `bound` covers; `rounding` (decodes) adds what storing the coefficients and rounding the
  // model to the sample type can add.
  double cut_error(const detail::NodeView& v, double bound, bool rounding) const;
  // Reads file bytes [offset, offset + n); `fetched` counts them (also when the read fails).
  Status fetch(uint64_t offset, std::size_t n, std::vector<uint8_t>& out, uint64_t& fetched) const;
  Status read_at(uint64_t offset, std::size_t n, std::vector<uint8_t>& out) {
    return fetch(offset, n, out, stats.bytes_read);
  }
  Status load(std::span<const uint8_t> head_probe);
  Status validate_top();
  // Loads a page's records (and, when `samples`, its decoded grid and rebuilt tree).
  Result<std::shared_ptr<detail::PageState>> page(uint64_t p, const NodeBox& root, bool samples);
  // The two halves of a page load. They change nothing in the Reader: threads may run them on
  // different pages at once, each with its own workspace.
  Status load_records(uint64_t p, const NodeBox& root, detail::PageState& ps, uint64_t& fetched) const;
  Status load_samples(uint64_t p, const NodeBox& root, detail::PageState& ps, detail::PageWorkspace& w,
                      uint64_t& fetched) const;
  // The tree rebuilt over a page's decoded grid (root height P), for the nodes below H.
  Status build_local(detail::PageState& ps) const;
  // Decodes planned pages from plan position `first` on, in parallel, into the cache.
  Status decode_batch(std::size_t first);
  // Plans a walk's page decodes on `nthreads` threads (no plan for one) by a dry run of `w`
  // (decide as given; nothing emitted, no samples decoded): the pages whose samples the walk
  // will need, in its order. For decodes and traversals whose walk cannot be foreseen from the
  // top records alone (coarser bounds, depth limits, selective traversal). The record blocks
  // the dry run loads stay cached, so the walk reads every byte once, as without threads; `w`'s
  // decide may count into `stats`: every counter but bytes_read is restored. A dry run that
  // fails leaves the cache and the counters as they were, and no plan: the walk then meets the
  // error itself, in its order.
  void plan_by_dry_run(detail::Walker w, unsigned nthreads);
  void clear_plan();
  // Empties the page cache.
  void drop_cache();
  // Page p (cached) was just walked: it becomes the most recent in the budget's order; then,
  // with `trim`, trim_cache. trim_cache drops pages no walk holds until the cache fits the
  // budget: those walked in neither this traversal nor the last first, oldest first, then the
  // most recently walked (TraversalOptions::page_cache_bytes).
  void touch_page(uint64_t p, bool trim = true);
  void trim_cache();
  // The bytes every cached page holds.
  uint64_t cached_bytes() const;
  // A released page grid back to the spares, and a spare's storage for an empty grid.
  void keep_spare(Volume&& grid);
  void take_spare(Volume& grid);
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
  // Dry run (Reader::Impl::plan_by_dry_run): where the walk would need a page's samples, the
  // page is listed here (unless its samples are cached) and the walk leaves the page.
  std::vector<std::pair<uint64_t, NodeBox>>* dry_run_pages = nullptr;
  std::vector<char>* dry_run_local = nullptr;  // and whether the walk needs its rebuilt tree
  bool left_page_ = false;  // dry run: the current page is listed, walk no further inside it
                            // (public only to keep the walker an aggregate; run() resets it)

  Status run();

 private:
  // Dry run: lists page p (unless its samples, and its tree when `local`, are loaded) and
  // leaves it.
  void list_page(uint64_t p, const NodeBox& root, bool local);
  Status walk_page(uint64_t p, const NodeBox& root, int depth);
  Status walk_local(PageState& ps, std::size_t li, const NodeBox& box, int depth);
  Status walk_samples(const PageState& ps, const NodeBox& box, int height, int depth);
  std::vector<unsigned> order(uint8_t branch) const;
  void release(uint64_t p);
};

}  // namespace detail
}  // namespace mdt
