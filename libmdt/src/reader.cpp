// Reader: open, validate and decode .mdt files (format-spec §3-§8); the shared walker.
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <deque>

#include "internal/out_of_memory.hpp"
#include "internal/reader_impl.hpp"
#include "internal/scaled_codec.hpp"
#include "internal/volume_io.hpp"
#include "internal/threads.hpp"

namespace mdt {

using namespace detail;

namespace {
std::string num(uint64_t v) { return std::to_string(v); }
}  // namespace

Reader::Impl::~Impl() {
  if (fd >= 0) ::close(fd);
}

Status Reader::Impl::fetch(uint64_t offset, std::size_t n, std::vector<uint8_t>& out, uint64_t& fetched) const {
  if (offset > file_size || n > file_size - offset)
    return {Error::truncated, "read of " + num(n) + " bytes at offset " + num(offset) + " passes the end of the " +
                                  num(file_size) + "-byte file"};
  out.resize(n);
  fetched += n;
  if (fd < 0) {
    if (n > 0) std::memcpy(out.data(), mem.data() + offset, n);  // empty spans may be null
    return Status::ok();
  }
  std::size_t done = 0;
  while (done < n) {
    const ssize_t got = ::pread(fd, out.data() + done, n - done, static_cast<off_t>(offset + done));
    if (got < 0) {
      if (errno == EINTR) continue;
      return {Error::io_read, std::string("read failed: ") + std::strerror(errno)};
    }
    if (got == 0) return {Error::truncated, "the file ended while reading"};
    done += static_cast<std::size_t>(got);
  }
  return Status::ok();
}

Status Reader::Impl::load(std::span<const uint8_t>) {
  std::vector<uint8_t> head;
  if (file_size < 8) {
    MDT_RETURN_IF_ERROR(read_at(0, file_size, head));
    if (head.empty() || std::memcmp(head.data(), kMagic.data(), head.size()) != 0)
      return {Error::bad_magic, "the file does not start with the .mdt magic"};
    return {Error::truncated, "the file has only " + num(file_size) + (file_size == 1 ? " byte" : " bytes")};
  }
  MDT_RETURN_IF_ERROR(read_at(0, std::min<uint64_t>(file_size, kHeaderSize), head));
  MDT_RETURN_IF_ERROR(read_header(head, limits, h));

  // Section table.
  const uint64_t tsize = uint64_t{h.section_count} * kSectionEntrySize + 4;
  if (h.section_table_offset < kHeaderSize)
    return {Error::bad_link, "section table offset points into the header"};
  std::vector<uint8_t> tb;
  MDT_RETURN_IF_ERROR(read_at(h.section_table_offset, tsize, tb));
  {
    uint32_t stored;
    std::memcpy(&stored, tb.data() + tsize - 4, 4);
    if (limits.verify_checksums && crc32(std::span<const uint8_t>(tb.data(), tsize - 4)) != stored)
      return {Error::checksum_mismatch, "section table checksum does not match"};
  }
  ByteReader tr(tb);
  const SectionEntry* top_s = nullptr;
  const SectionEntry* idx_s = nullptr;
  const SectionEntry* dat_s = nullptr;
  std::vector<SectionEntry> secs(h.section_count);
  uint64_t prev_end = h.section_table_offset + tsize;
  uint64_t uncovered = h.section_table_offset - kHeaderSize;  // between the header and the table
  for (auto& s : secs) {
    s.type = tr.u32();
    s.flags = tr.u32();
    s.offset = tr.u64();
    s.size = tr.u64();
    s.crc = tr.u32();
    if (tr.u32() != 0) return {Error::reserved_bits, "reserved field of a section entry is not zero"};
    if (s.flags & ~kSectionFlagOptional) return {Error::reserved_bits, "reserved section flag bits are set"};
    if (s.offset < prev_end) return {Error::bad_link, "section of type " + num(s.type) + " overlaps what precedes it"};
    if (s.size > limits.max_section_bytes)
      return {Error::limit_exceeded, "section of " + num(s.size) + " bytes exceeds the limit"};
    if (s.offset > file_size || s.size > file_size - s.offset)
      return {Error::truncated, "section of type " + num(s.type) + " ends at byte " + num(s.offset + s.size) +
                                    " but the file has " + num(file_size)};
    uncovered += s.offset - prev_end;
    prev_end = s.offset + s.size;
    const SectionEntry** slot = s.type == kSectionTopNodes ? &top_s
                                : s.type == kSectionPageIndex ? &idx_s
                                : s.type == kSectionPageData  ? &dat_s
                                                              : nullptr;
    if (slot) {
      if (*slot) return {Error::corrupt_data, "section of type " + num(s.type) + " appears twice"};
      if (s.flags & kSectionFlagOptional) return {Error::corrupt_data, "a required section is flagged optional"};
      *slot = &s;
    } else if (!(s.flags & kSectionFlagOptional)) {
      return {Error::unsupported, "unknown required section type " + num(s.type)};
    }
  }
  if (!top_s || !idx_s || !dat_s) return {Error::corrupt_data, "a required section is missing"};
  if (dat_s->crc != 0) return {Error::reserved_bits, "the page data section's CRC field must be zero"};
  bool seen_metadata = false;
  for (const auto& s : secs) {
    if (&s == top_s || &s == idx_s || &s == dat_s) continue;
    std::vector<uint8_t> ob;
    MDT_RETURN_IF_ERROR(read_at(s.offset, s.size, ob));
    if (limits.verify_checksums && crc32(ob) != s.crc) return {Error::checksum_mismatch, "section of type " + num(s.type) + " fails its checksum"};
    if (s.type == kSectionSpaceFrame) {
      if (info.frame) return {Error::corrupt_data, "space frame section appears twice"};
      SpaceFrame f;
      MDT_RETURN_IF_ERROR(read_space_frame(ob, h.rank, f));
      info.frame = std::move(f);
    } else if (s.type == kSectionMetadata) {
      if (seen_metadata) return {Error::corrupt_data, "metadata section appears twice"};
      seen_metadata = true;
      MDT_RETURN_IF_ERROR(read_metadata(ob, info.metadata));
    } else if (s.type == kSectionAxes) {
      if (!info.axes.empty()) return {Error::corrupt_data, "axes section appears twice"};
      MDT_RETURN_IF_ERROR(read_axes(ob, h.rank, info.axes));
    } else if (s.type == kSectionSampleInfo) {
      if (!info.sample_info.empty()) return {Error::corrupt_data, "sample info section appears twice"};
      MDT_RETURN_IF_ERROR(read_sample_info(ob, info.sample_info));
    } else if (s.type == kSectionImportance && (h.flags & kHeaderFlagImportance)) {
      if (importance) return {Error::corrupt_data, "importance section appears twice"};
      auto f = ImportanceFunction::parse(std::string_view(reinterpret_cast<const char*>(ob.data()), ob.size()));
      if (!f) return {Error::corrupt_data, "importance section: " + f.status().message()};
      importance = std::move(f.value());
    }
  }

  // Top records: version 1 stores them as they are, version 2 as one zlib stream.
  const uint64_t rs = record_size(h);
  if (h.top_nodes > UINT64_MAX / rs)
    return {Error::corrupt_data, num(h.top_nodes) + " top records of " + num(rs) + " bytes overflow"};
  const uint64_t top_raw = h.top_nodes * rs;
  if (h.version < 2 && top_s->size != top_raw)
    return {Error::corrupt_data, "top node section has " + num(top_s->size) + " bytes, expected " +
                                     num(h.top_nodes) + " records of " + num(rs)};
  std::vector<uint8_t> tn;
  MDT_RETURN_IF_ERROR(read_at(top_s->offset, top_s->size, tn));
  if (limits.verify_checksums && crc32(tn) != top_s->crc) return {Error::checksum_mismatch, "top node section checksum does not match"};
  if (h.version >= 2) {
    if (top_raw > limits.max_section_bytes)
      return {Error::limit_exceeded, "top records of " + num(top_raw) + " bytes exceed the section limit"};
    std::vector<uint8_t> raw;
    MDT_RETURN_IF_ERROR(zlib_inflate(tn, static_cast<std::size_t>(top_raw), raw));
    tn = std::move(raw);
  }
  ByteReader nr(tn);
  top.resize(h.top_nodes);
  for (auto& rec : top) {
    if (!read_record(nr, h, rec)) return {Error::truncated, "top node record is truncated"};
    if (rec.flags & ~kRecordLeaf) return {Error::reserved_bits, "reserved record flag bits are set"};
  }
  for (std::size_t i = 0; i < top.size(); ++i)
    if (tn[i * rs + 7] != 0) return {Error::reserved_bits, "reserved byte of top record " + num(i) + " is not zero"};

  // Page index: 32-byte entries (version 1) or compact varint entries (version 2).
  if (h.version < 2 && idx_s->size != h.pages * kPageIndexEntrySize)
    return {Error::corrupt_data, "page index has " + num(idx_s->size) + " bytes, expected " + num(h.pages) +
                                     " entries of 32"};
  // A compact entry has at least 7 bytes: refuse a page count the section cannot hold
  // before allocating for it.
  if (h.version >= 2 && idx_s->size / 7 < h.pages)
    return {Error::corrupt_data, "page index of " + num(idx_s->size) + " bytes cannot hold " + num(h.pages) + " pages"};
  std::vector<uint8_t> ib;
  MDT_RETURN_IF_ERROR(read_at(idx_s->offset, idx_s->size, ib));
  if (limits.verify_checksums && crc32(ib) != idx_s->crc) return {Error::checksum_mismatch, "page index checksum does not match"};
  ByteReader ir(ib);
  index.resize(h.pages);
  uint64_t expect = 0;
  for (std::size_t p = 0; p < index.size(); ++p) {
    auto& e = index[p];
    if (h.version >= 2) {
      const uint64_t rstored = ir.varint(), sstored = ir.varint(), count = ir.varint();
      if (!ir.ok()) return {Error::corrupt_data, "page index entry " + num(p) + " is cut off or malformed"};
      if (rstored > UINT32_MAX || sstored > UINT32_MAX || count > UINT32_MAX)
        return {Error::corrupt_data, "page index entry " + num(p) + " has a field beyond 32 bits"};
      if ((rstored == 0) != (count == 0))
        return {Error::corrupt_data, "page " + num(p) + " record count and size disagree"};
      if (count * rs > UINT32_MAX) return {Error::corrupt_data, "page " + num(p) + " declares too many records"};
      e.offset = expect;
      e.records_stored = static_cast<uint32_t>(rstored);
      e.samples_stored = static_cast<uint32_t>(sstored);
      e.record_count = static_cast<uint32_t>(count);
      e.records_raw = static_cast<uint32_t>(count * rs);
      e.records_crc = rstored > 0 ? ir.u32() : 0;
      e.samples_crc = ir.u32();
      if (!ir.ok()) return {Error::corrupt_data, "page index entry " + num(p) + " is cut off"};
    } else {
      e.offset = ir.u64();
      e.records_stored = ir.u32();
      e.records_raw = ir.u32();
      e.samples_stored = ir.u32();
      e.record_count = ir.u32();
      e.records_crc = ir.u32();
      e.samples_crc = ir.u32();
    }
    if (e.offset != expect) return {Error::bad_link, "page " + num(p) + " does not start where page " + num(p) + "-1 ends"};
    expect = e.offset + e.records_stored + e.samples_stored;
    if (expect > dat_s->size) return {Error::bad_link, "page " + num(p) + " extends past the page data section"};
    if (e.records_raw > limits.max_page_bytes || e.samples_stored > limits.max_page_bytes)
      return {Error::limit_exceeded, "page " + num(p) + " exceeds the page size limit"};
    if ((e.record_count == 0) != (e.records_raw == 0) || uint64_t{e.record_count} * rs != e.records_raw)
      return {Error::corrupt_data, "page " + num(p) + " record count and size disagree"};
  }
  if (h.version >= 2 && ir.remaining() != 0)
    return {Error::corrupt_data, "page index has " + num(ir.remaining()) + " bytes after its last entry"};
  if (expect != dat_s->size) return {Error::corrupt_data, "page data section has bytes no page covers"};
  page_data_offset = dat_s->offset;
  page_data_size = dat_s->size;

  const std::span<const uint64_t> dims(h.dims.data(), static_cast<std::size_t>(h.rank));
  const auto pads = (h.flags & kHeaderFlagCentred) ? BonGeometry::centred_pads(dims, h.convention)
                                                   : std::array<uint32_t, kMaxDims>{};
  auto geo = BonGeometry::create(dims, h.convention, 0, std::span<const uint32_t>(pads.data(), dims.size()));
  if (!geo) return geo.status();
  geom = geo.value();
  if (geom.root_height() != h.root_height)
    return {Error::corrupt_data, "root height " + num(h.root_height) + " does not match the extents (" +
                                     num(geom.root_height()) + ")"};
  eval.conv = h.convention;
  eval.k = h.rank;
  eval.ncoef = coefficient_count(h.model, h.rank);
  eval.out_type = h.type;
  for (int j = 0; j < h.rank; ++j) eval.flat[j] = h.dims[j] == 1;
  MDT_RETURN_IF_ERROR(validate_top());

  info.format_version = h.version;
  info.rank = h.rank;
  info.dims.assign(h.dims.begin(), h.dims.begin() + h.rank);
  info.spacing.assign(h.spacing.begin(), h.spacing.begin() + h.rank);
  info.type = h.type;
  info.model = h.model;
  info.inner_product = h.inner_product;
  info.norm_q = h.norm_q;
  info.error = h.error;
  info.eps = h.eps;
  info.sigma = h.sigma;
  info.min = h.min;
  info.max = h.max;
  info.mean = h.mean;
  info.importance_weighted = (h.flags & kHeaderFlagImportance) != 0;
  info.centred_tree = (h.flags & kHeaderFlagCentred) != 0;
  info.bound_limited = (h.flags & kHeaderFlagLimited) != 0;
  info.cluster = h.prune_height == 2 ? 125 : 27;
  info.root_height = h.root_height;
  info.record_height = h.record_height;
  info.page_height = h.page_height;
  info.top_nodes = h.top_nodes;
  info.pages = h.pages;
  info.file_bytes = file_size;
  info.uncovered_bytes = uncovered + (file_size - prev_end);
  uint64_t n = 1;
  for (int j = 0; j < h.rank; ++j) n *= h.dims[j];
  info.input_bytes = n * sample_size(h.type);
  return Status::ok();
}

// BFS over the top records: branch patterns follow the BON rule, links are exactly the BFS
// numbering (hence forward and in range), pages are referenced once each, in order.
Status Reader::Impl::validate_top() {
  struct It { std::size_t i; NodeBox box; int height; };
  std::deque<It> q;
  q.push_back({0, geom.root_box(), h.root_height});
  uint64_t enq = 1, pages = 0, seen = 0;
  while (!q.empty()) {
    It it = q.front();
    q.pop_front();
    seen++;
    const Record& r = top[it.i];
    if (r.branch != geom.branch(it.box, it.height))
      return {Error::corrupt_data, "record " + num(it.i) + " has branch pattern " + num(r.branch) +
                                       ", the BON rule gives " + num(geom.branch(it.box, it.height))};
    if (!(r.error >= 0) || !std::isfinite(r.error))
      return {Error::corrupt_data, "record " + num(it.i) + " has a negative or non-finite error"};
    if (r.leaf()) {
      if (r.first_child != 0) return {Error::bad_link, "leaf record " + num(it.i) + " has a child link"};
      continue;
    }
    if (it.height > h.page_height) {
      if (r.first_child != enq)
        return {Error::bad_link, "record " + num(it.i) + " links to " + num(r.first_child) + ", expected " + num(enq)};
      const int nc = BonGeometry::child_count(r.branch);
      if (enq + static_cast<uint64_t>(nc) > top.size())
        return {Error::bad_link, "children of record " + num(it.i) + " lie outside the top node section"};
      for (int c = 0; c < nc; ++c)
        q.push_back({static_cast<std::size_t>(enq) + static_cast<std::size_t>(c),
                     geom.child(it.box, it.height, r.branch, static_cast<unsigned>(c)), it.height - 1});
      enq += static_cast<uint64_t>(nc);
    } else {
      if (r.first_child != pages)
        return {Error::bad_link, "record " + num(it.i) + " links to page " + num(r.first_child) + ", expected " + num(pages)};
      pages++;
    }
  }
  if (seen != top.size()) return {Error::corrupt_data, num(top.size() - seen) + " top records are unreachable"};
  if (pages != h.pages) return {Error::corrupt_data, "the tree references " + num(pages) + " pages, the header " + num(h.pages)};
  return Status::ok();
}

Status Reader::Impl::load_records(uint64_t p, const NodeBox& root, PageState& ps, uint64_t& fetched) const {
  const PageIndexEntry& e = index[p];
  const int P = h.page_height, H = h.record_height;
  if (e.records_stored > 0) {
    std::vector<uint8_t> st, raw;
    MDT_RETURN_IF_ERROR(fetch(page_data_offset + e.offset, e.records_stored, st, fetched));
    if (limits.verify_checksums && crc32(st) != e.records_crc) return Status(Error::checksum_mismatch, "records of page " + num(p) + " fail their checksum");
    MDT_RETURN_IF_ERROR(zlib_inflate(st, e.records_raw, raw));
    ByteReader rr(raw);
    ps.records.resize(e.record_count);
    for (auto& rec : ps.records) {
      if (!read_record(rr, h, rec)) return Status(Error::truncated, "page " + num(p) + " records are truncated");
      if (rec.flags & ~kRecordLeaf) return Status(Error::reserved_bits, "reserved record flag bits are set in page " + num(p));
    }
  }
  // Validate the records' BFS structure and collect leaves.
  struct It { std::size_t i; NodeBox box; int height; };
  std::deque<It> q;
  const Record& rootrec = top[0];
  (void)rootrec;
  const uint8_t rb = geom.branch(root, P);
  const int nc = BonGeometry::child_count(rb);
  if (P > H) {
    if (ps.records.size() < static_cast<std::size_t>(nc)) return Status(Error::corrupt_data, "page " + num(p) + " has too few records");
    for (int c = 0; c < nc; ++c) q.push_back({static_cast<std::size_t>(c), geom.child(root, P, rb, static_cast<unsigned>(c)), P - 1});
  } else if (!ps.records.empty()) {
    return Status(Error::corrupt_data, "page " + num(p) + " has records but the record height equals the page height");
  }
  uint64_t enq = static_cast<uint64_t>(P > H ? nc : 0), seen = 0;
  ps.leaves = PageLeaves{};
  ps.leaves.ncoef = static_cast<std::size_t>(coefficient_count(h.model, h.rank));
  std::vector<It> frontier;
  while (!q.empty()) {
    It itm = q.front();
    q.pop_front();
    seen++;
    const Record& r = ps.records[itm.i];
    if (r.branch != geom.branch(itm.box, itm.height))
      return Status(Error::corrupt_data, "page " + num(p) + " record " + num(itm.i) + " breaks the BON rule");
    if (!(r.error >= 0) || !std::isfinite(r.error)) return Status(Error::corrupt_data, "page record error is not finite");
    if (r.leaf()) {
      if (r.first_child != 0) return Status(Error::bad_link, "leaf record in page " + num(p) + " has a child link");
      if (r.coef.size() != ps.leaves.ncoef) return Status(Error::corrupt_data, "page leaf record has the wrong coefficient count");
      std::copy(r.coef.begin(), r.coef.end(), ps.leaves.add(itm.box));
      continue;
    }
    if (itm.height > H) {
      if (r.first_child != enq) return Status(Error::bad_link, "page " + num(p) + " record " + num(itm.i) + " links out of order");
      const int cc = BonGeometry::child_count(r.branch);
      if (enq + static_cast<uint64_t>(cc) > ps.records.size())
        return Status(Error::bad_link, "page " + num(p) + " record links past its records");
      for (int c = 0; c < cc; ++c)
        q.push_back({static_cast<std::size_t>(enq) + static_cast<std::size_t>(c),
                     geom.child(itm.box, itm.height, r.branch, static_cast<unsigned>(c)), itm.height - 1});
      enq += static_cast<uint64_t>(cc);
    } else {
      if (r.first_child != 0) return Status(Error::bad_link, "height-H record in page " + num(p) + " has a link");
      if (itm.height > 1)
        for (int c = 0; c < BonGeometry::child_count(r.branch); ++c)
          frontier.push_back({0, geom.child(itm.box, itm.height, r.branch, static_cast<unsigned>(c)), itm.height - 1});
    }
  }
  if (seen != ps.records.size()) return Status(Error::corrupt_data, "page " + num(p) + " has unreachable records");
  if (P == H && P > 1)
    for (int c = 0; c < nc; ++c) frontier.push_back({0, geom.child(root, P, rb, static_cast<unsigned>(c)), P - 1});
  ps.frontier.clear();
  for (auto& f : frontier) ps.frontier.push_back({f.box, f.height});
  return Status::ok();
}

Status Reader::Impl::load_samples(uint64_t p, const NodeBox& root, PageState& ps, PageWorkspace& w,
                                  uint64_t& fetched) const {
  const PageIndexEntry& e = index[p];
  std::vector<uint8_t> blk;
  MDT_RETURN_IF_ERROR(fetch(page_data_offset + e.offset + e.records_stored, e.samples_stored, blk, fetched));
  if (limits.verify_checksums && crc32(blk) != e.samples_crc) return Status(Error::checksum_mismatch, "samples of page " + num(p) + " fail their checksum");
  SampleBlock sb;
  MDT_RETURN_IF_ERROR(parse_sample_block(blk, h.version, limits, sb));
  // Implicit structure: one bit per node of height >= prune height, BFS by level.
  PageLeaves& leaves = w.leaves;
  leaves.ncoef = ps.leaves.ncoef;
  leaves.box.assign(ps.leaves.box.begin(), ps.leaves.box.end());
  leaves.coef.assign(ps.leaves.coef.begin(), ps.leaves.coef.end());
  const uint64_t ncoef = static_cast<uint64_t>(coefficient_count(h.model, h.rank));
  uint64_t bit = 0;
  auto& level = w.level;
  auto& next = w.next;
  // Implicit leaves go straight into `leaves` (their models are read once the bits are done).
  const std::size_t first_implicit = leaves.size();
  level.assign(ps.frontier.begin(), ps.frontier.end());
  const uint64_t max_bits = uint64_t{sb.structure.size()} * 8;
  while (!level.empty()) {
    next.clear();
    if (level.front().second == 2) {
      // The last two levels at once: height-1 nodes have no children, so of them only the
      // leaves are kept (their bits follow this level's, in order; their models follow
      // this level's leaves'). Height-1 nodes carry bits only when the prune height is 1.
      const bool child_bits = h.prune_height == 1;
      uint64_t cbit = bit + level.size();
      for (auto& [box, height] : level) {
        if (bit >= max_bits) return Status(Error::corrupt_data, "page " + num(p) + " structure has too few leaf bits");
        const bool is_leaf = (sb.structure[bit / 8] >> (bit % 8)) & 1u;
        bit++;
        if (is_leaf) {
          leaves.box.push_back(box);
          continue;
        }
        if (!child_bits) continue;
        const uint8_t br = geom.branch(box, 2);
        const int cc = BonGeometry::child_count(br);
        if (cbit + static_cast<uint64_t>(cc) > max_bits)
          return Status(Error::corrupt_data, "page " + num(p) + " structure has too few leaf bits");
        for (int c = 0; c < cc; ++c, ++cbit)
          if ((sb.structure[cbit / 8] >> (cbit % 8)) & 1u)
            next.emplace_back(geom.child(box, 2, br, static_cast<unsigned>(c)), 1);
      }
      if (child_bits) bit = cbit;
      for (const auto& [box, height] : next) leaves.box.push_back(box);  // models in this order
      break;
    }
    for (auto& [box, height] : level) {
      bool is_leaf = false;
      if (height >= h.prune_height) {
        if (bit >= max_bits) return Status(Error::corrupt_data, "page " + num(p) + " structure has too few leaf bits");
        is_leaf = (sb.structure[bit / 8] >> (bit % 8)) & 1u;
        bit++;
      }
      if (is_leaf) leaves.box.push_back(box);
      else if (height > 1) {
        const uint8_t br = geom.branch(box, height);
        for (int c = 0; c < BonGeometry::child_count(br); ++c)
          next.emplace_back(geom.child(box, height, br, static_cast<unsigned>(c)), height - 1);
      }
    }
    std::swap(level, next);
  }
  const uint64_t bit_bytes = (bit + 7) / 8;
  const std::size_t implicit = leaves.size() - first_implicit;
  const uint64_t model_bytes = implicit * ncoef * sample_size(h.coef_type);
  if (bit_bytes + model_bytes != sb.structure.size())
    return Status(Error::corrupt_data, "page " + num(p) + " structure has " + num(sb.structure.size()) +
                                           " bytes, its tree implies " + num(bit_bytes + model_bytes));
  for (uint64_t b = bit; b < bit_bytes * 8; ++b)
    if ((sb.structure[b / 8] >> (b % 8)) & 1u) return Status(Error::reserved_bits, "padding bits of page " + num(p) + " are set");
  ByteReader mr(std::span<const uint8_t>(sb.structure).subspan(bit_bytes));
  leaves.coef.resize(leaves.size() * ncoef);
  for (std::size_t j = first_implicit; j < leaves.size(); ++j) {
    double* c = leaves.coef.data() + j * ncoef;
    if (!read_coefficients(mr, h, c)) return Status(Error::truncated, "page leaf models are truncated");
    for (uint64_t m = 0; m < ncoef; ++m)
      if (!std::isfinite(c[m])) return Status(Error::corrupt_data, "a leaf model in page " + num(p) + " is not finite");
  }
  PageCoder coder(geom, h, eval);
  MDT_RETURN_IF_ERROR(coder.decode(root, leaves, sb, ps.grid, &w.scratch));
  if (is_float(h.type)) {
    const Status fin = check_finite(ps.grid);
    if (!fin) return Status(Error::corrupt_data, "page " + num(p) + " decodes to a non-finite sample");
  }
  ps.grid_range = page_grid_range(geom, root);
  ps.samples_loaded = true;
  return Status::ok();
}

uint64_t PageState::memory_bytes() const noexcept {
  uint64_t b = sizeof(PageState) + grid.byte_size() + (local ? local->memory_bytes() : 0);
  b += records.capacity() * sizeof(Record) + leaves.box.capacity() * sizeof(NodeBox) + leaves.coef.capacity() * sizeof(double);
  for (const Record& rec : records) b += rec.coef.capacity() * sizeof(double);
  return b + frontier.capacity() * sizeof(frontier[0]);
}

void Reader::Impl::drop_cache() {
  cache.clear();
  lru.clear();
  lru_total = 0;
}

void Reader::Impl::touch_page(uint64_t p, bool trim) {
  auto it = cache.find(p);
  if (it == cache.end()) return;
  PageState& ps = *it->second;
  if (ps.lru_stamp != 0) {
    lru.erase({ps.lru_stamp, p});
    lru_total -= ps.lru_bytes;
  }
  ps.lru_stamp = ++lru_clock;
  ps.frame_stamp = frame_id;
  ps.lru_bytes = ps.memory_bytes();
  lru.emplace(ps.lru_stamp, p);
  lru_total += ps.lru_bytes;
  if (trim) trim_cache();
}

void Reader::Impl::trim_cache() {
  // Drops the page of entry e unless a walk holds it; false when it stays. Stale entries
  // (the page gone, or walked again since) are erased on the way.
  auto drop = [&](std::set<std::pair<uint64_t, uint64_t>>::iterator e) {
    auto it = cache.find(e->second);
    if (it != cache.end() && it->second->lru_stamp == e->first) {
      if (it->second.use_count() > 1) return false;  // a walk holds it
      lru_total -= it->second->lru_bytes;
      keep_spare(std::move(it->second->grid));
      cache.erase(it);
    }
    lru.erase(e);
    return true;
  };
  // First the pages drawn in neither this traversal nor the last (a view that moved away
  // from them), least recently drawn first.
  for (auto e = lru.begin(); e != lru.end() && lru_total > cache_budget;) {
    auto it = cache.find(e->second);
    const bool stale = it == cache.end() || it->second->lru_stamp != e->first;
    if (!stale && it->second->frame_stamp + 1 >= frame_id) break;  // every later entry is as recent
    auto next = std::next(e);
    drop(e);
    e = next;
  }
  // Then the most recently drawn: a working set over the budget keeps a fixed part of itself
  // cached and decodes only the rest again each frame. (Dropping the least recent would cycle
  // through all of it: the depth-first walk meets its pages in about the same order every
  // frame, so each would be dropped just before it is needed.)
  while (lru_total > cache_budget && !lru.empty()) {
    bool dropped = false;
    for (auto e = std::prev(lru.end());;) {  // the newest entry no walk holds
      const auto prev = e == lru.begin() ? lru.end() : std::prev(e);
      if (drop(e)) { dropped = true; break; }
      if (prev == lru.end()) break;
      e = prev;
    }
    if (!dropped) break;  // every page left is held
  }
}

uint64_t Reader::Impl::cached_bytes() const {
  uint64_t b = 0;
  for (const auto& [p, ps] : cache) b += ps->memory_bytes();
  return b;
}

void Reader::Impl::keep_spare(Volume&& grid) {
  // One spare per page a batch decodes at once (one, decoding on the calling thread).
  const std::size_t keep = plan.empty() ? 1 : 4 * static_cast<std::size_t>(plan_threads);
  if (grid.byte_size() > 0 && spare_grids.size() < keep) spare_grids.push_back(std::move(grid));
}

void Reader::Impl::take_spare(Volume& grid) {
  if (grid.byte_size() > 0 || spare_grids.empty()) return;
  grid = std::move(spare_grids.back());
  spare_grids.pop_back();
}

Result<std::shared_ptr<PageState>> Reader::Impl::page(uint64_t p, const NodeBox& root, bool samples) {
  std::shared_ptr<PageState> ps;
  if (auto it = cache.find(p); it != cache.end()) {
    ps = it->second;
  } else {
    ps = std::make_shared<PageState>();
    MDT_RETURN_IF_ERROR(load_records(p, root, *ps, stats.bytes_read));
    cache[p] = ps;
  }
  if (samples && !ps->samples_loaded) {
    if (auto pos = plan_pos.find(p); pos != plan_pos.end() && plan_threads > 1) {
      MDT_RETURN_IF_ERROR(decode_batch(pos->second));
      return ps;
    }
    take_spare(ps->grid);
    MDT_RETURN_IF_ERROR(load_samples(p, root, *ps, ws, stats.bytes_read));
    stats.pages_decoded++;
  }
  return ps;
}

Status Reader::Impl::decode_batch(std::size_t first) {
  const std::size_t n = std::min(plan.size() - first, 4 * static_cast<std::size_t>(plan_threads));
  std::vector<std::shared_ptr<PageState>> st(n);
  std::vector<char> loaded(n, 0), had_records(n, 0);
  for (std::size_t j = 0; j < n; ++j) {
    auto it = cache.find(plan[first + j].first);
    had_records[j] = it != cache.end();
    st[j] = had_records[j] ? it->second : std::make_shared<PageState>();
    if (!st[j]->samples_loaded) take_spare(st[j]->grid);
  }
  std::vector<Status> status(n);
  std::vector<uint64_t> fetched(n, 0);
  const unsigned nthreads = static_cast<unsigned>(std::min<std::size_t>(plan_threads, n));
  if (worker_ws.size() + 1 < nthreads) worker_ws.resize(nthreads - 1);
  std::atomic<std::size_t> next{0};
  run_on_threads(nthreads, [&](unsigned t) {
    PageWorkspace& w = t == 0 ? ws : worker_ws[t - 1];
    for (std::size_t j; (j = next.fetch_add(1)) < n;) {
      PageState& s = *st[j];
      if (!s.samples_loaded) {
        const auto& [p, root] = plan[first + j];
        if (!had_records[j]) status[j] = load_records(p, root, s, fetched[j]);
        if (status[j]) status[j] = load_samples(p, root, s, w, fetched[j]);
        loaded[j] = status[j].is_ok();
        if (!loaded[j]) continue;
      }
      // A tree that fails to build is left unbuilt: the walk builds it and meets the error.
      if (!plan_local.empty() && plan_local[first + j] && !s.local) (void)build_local(s);
    }
  });
  // Counts in plan order: what the one-thread decode counts when the decode succeeds (after an
  // error, what was read). A failed page is not kept: the walk reaches it later, asks again
  // and gets its error then, as it would without threads (the first page's error is returned
  // now: the walk is asking for it).
  for (std::size_t j = 0; j < n; ++j) {
    stats.bytes_read += fetched[j];
    if (!loaded[j]) continue;
    stats.pages_decoded++;
    if (!had_records[j]) cache[plan[first + j].first] = st[j];
  }
  return status[0];
}

// ---------------------------------------------------------------- walker

std::vector<unsigned> Walker::order(uint8_t branch) const {
  const int nc = BonGeometry::child_count(branch);
  unsigned mask = 0, b = 0;
  for (int j = 0; j < kMaxDims; ++j)
    if (branch & (1u << j)) {
      if (flip[j]) mask |= 1u << b;
      b++;
    }
  std::vector<unsigned> o(static_cast<std::size_t>(nc));
  for (int c = 0; c < nc; ++c) o[static_cast<std::size_t>(c)] = static_cast<unsigned>(c) ^ mask;
  return o;
}

void Reader::Impl::clear_plan() {
  plan.clear();
  plan_local.clear();
  plan_pos.clear();
  plan_threads = 1;
}

void Reader::Impl::plan_by_dry_run(Walker w, unsigned nthreads) {
  clear_plan();
  if (nthreads <= 1) return;
  // A warm frame of a viewer (every page cached with its samples and tree) has nothing to plan.
  if (cache.size() == index.size() &&
      std::all_of(cache.begin(), cache.end(), [](const auto& e) { return e.second->samples_loaded && e.second->local; }))
    return;
  const auto cache0 = cache;
  const DecodeStats stats0 = stats;
  std::vector<std::pair<uint64_t, NodeBox>> pages;
  std::vector<char> local;
  w.emit = [](const NodeView&) {};
  w.release_pages = false;
  w.dry_run_pages = &pages;
  w.dry_run_local = &local;
  const Status s = w.run();
  const uint64_t bytes = stats.bytes_read;
  stats = stats0;
  if (!s) {
    cache = cache0;
    return;
  }
  stats.bytes_read = bytes;
  for (auto& [p, root] : pages) {
    plan_pos.emplace(p, plan.size());
    plan.emplace_back(p, root);
  }
  plan_local = std::move(local);
  plan_threads = nthreads;
}

void Walker::list_page(uint64_t p, const NodeBox& root, bool local) {
  left_page_ = true;
  if (auto it = r.cache.find(p); it != r.cache.end() && it->second->samples_loaded && (!local || it->second->local)) return;
  dry_run_pages->emplace_back(p, root);
  dry_run_local->push_back(local);
}

double Reader::Impl::cut_error(const NodeView& v, double bound, bool rounding) const {
  // A stored error, and a rebuilt one (TreeNode::error), is an f32 rounding of the computed
  // one: relative below 2^-23, and absolute up to 2^-150 where it is subnormal or 0, whatever
  // the sample type (f64 data of sigma 1e-50: every error rounds to 0, and a coarser decode
  // took the root's mean for the volume).
  // For integer samples a nonzero error is far above that (the model is within double rounding
  // of integers, whose differences are at least 1), so there a stored 0 is an exact node: at
  // threshold 0 traversal stops at it and draws it as one box, the paper's "until a node with
  // no error is found" (it refined every zero-error node to its samples, up to 10x the boxes).
  double e = v.error * (1 + 0x1p-23) + (is_float(h.type) ? 0x1p-150 : 0.0);
  // Rebuilt errors are against the decoded samples, each within Error_Bound of the original
  // (L2 files: RMS within it over every leaf), so the model is within their sum (Minkowski).
  // (Integer L-infinity files decode integers, so within floor(Error_Bound).)
  if (v.rebuilt) e += std::min(!is_float(h.type) && h.norm_q != 2 ? std::floor(h.eps) : h.eps, std::max(bound, 0.0));
  if (!rounding || !v.coef) return e;
  // S bounds every term a_i * b_i(x) of the evaluation (§4) over the node's box.
  const int k = h.rank;
  const int nc = eval.ncoef;
  // P: the same sum with every |a_i| taken as 1, for roundings that are absolute: an f32 below
  // 2^-126 (subnormal) is a multiple of 2^-149, so rounding to it errs by up to 2^-150 whatever
  // the value (subnormal f32 data: coefficients of 1e-41 are all subnormal).
  double s = 0, p = 0;
  for (int i = 0; i < nc; ++i) {
    double t = std::fabs(v.coef[i]), b = 1;
    for (int j = 0; j < k; ++j)
      if (i & (1 << j)) {
        t *= 0.5 * static_cast<double>(v.box.hi[j] - v.box.lo[j]);
        b *= 0.5 * static_cast<double>(v.box.hi[j] - v.box.lo[j]);
      }
    s += t;
    p += b;
  }
  const bool int_coef = !v.rebuilt && !is_float(h.coef_type);
  // Storing the coefficients: rounding to the sample type (narrow integer means), or to f32;
  // rebuilt ones are used as computed.
  double m = v.rebuilt ? 0 : (int_coef ? 0.5 : 0x1p-23 * s + 0x1p-150 * p);
  // Rounding the value to the sample type: an integer mean already is one.
  if (!is_float(h.type)) m += int_coef ? 0 : 0.5;
  else m += h.type == SampleType::f32 ? 0x1p-23 * s + 0x1p-150 : 0x1p-52 * s;
  // The binary64 evaluation itself.
  const double total = e + m + 0x1p-45 * s;
  // Integer samples decoded to integers: their L-infinity error is a whole number.
  return !is_float(h.type) && std::isinf(h.norm_q) ? std::floor(total) : total;
}

Status Reader::Impl::build_local(PageState& ps) const {
  TreeOptions to;
  to.model = h.model;
  to.inner_product = h.inner_product;
  to.norm_q = h.norm_q;
  to.root_height = h.page_height;
  // Importance-weighted files: the rebuilt nodes' importance from the decoded samples.
  to.importance = importance ? &*importance : nullptr;
  // The page's subtree is one lattice cell of its height: the part of that cell before the
  // grid (nonzero only for pages at the low faces of a centred tree) is the local offset.
  for (int j = 0; j < h.rank; ++j)
    to.pads[static_cast<std::size_t>(j)] = static_cast<uint32_t>(
        (uint64_t{ps.grid_range.lo[j]} + geom.pads()[static_cast<std::size_t>(j)]) & ((uint64_t{1} << h.page_height) - 1));
  auto t = BonTree::build(ps.grid, to);
  if (!t) return t.status();
  ps.local = std::move(t.value());
  return Status::ok();
}

void Walker::release(uint64_t p) {
  if (dry_run_pages) return;
  if (!release_pages) {
    if (r.cache_budget > 0) r.touch_page(p);
    return;
  }
  auto it = r.cache.find(p);
  if (it == r.cache.end()) return;
  if (it->second->lru_stamp != 0) {
    r.lru.erase({it->second->lru_stamp, p});
    r.lru_total -= it->second->lru_bytes;
  }
  if (it->second.use_count() == 1) r.keep_spare(std::move(it->second->grid));
  r.cache.erase(it);
}

Status Walker::run() {
  struct Frame { std::size_t i; NodeBox box; int depth; };
  // Recursive lambda over the top records.
  std::function<Status(std::size_t, const NodeBox&, int)> top = [&](std::size_t i, const NodeBox& box, int depth) -> Status {
    const Record& rec = r.top[i];
    NodeView v;
    v.box = box;
    v.height = r.h.root_height - depth;
    v.depth = depth;
    v.coef = rec.coef.data();
    v.error = rec.error;
    v.importance = rec.importance;
    v.file_leaf = rec.leaf();
    int d = decide(v);
    if (d == 0) return Status::ok();
    if (d == 1 || v.file_leaf) { emit(v); return Status::ok(); }
    if (v.height > r.h.page_height) {
      for (unsigned c : order(rec.branch))
        MDT_RETURN_IF_ERROR(top(rec.first_child + c, r.geom.child(box, v.height, rec.branch, c), depth + 1));
      return Status::ok();
    }
    if (d == 3) {
      if (dry_run_pages) {
        list_page(rec.first_child, box, false);
        left_page_ = false;
        return Status::ok();
      }
      {
        auto ps = r.page(rec.first_child, box, true);
        if (!ps) return ps.status();
        v.page = ps.value().get();
        v.from_grid = true;
        emit(v);
      }
      release(rec.first_child);
      return Status::ok();
    }
    const Status ws = walk_page(rec.first_child, box, depth);
    left_page_ = false;
    MDT_RETURN_IF_ERROR(ws);
    release(rec.first_child);
    return Status::ok();
  };
  left_page_ = false;
  return top(0, r.geom.root_box(), 0);
}

Status Walker::walk_page(uint64_t p, const NodeBox& root, int depth) {
  auto psr = r.page(p, root, false);
  if (!psr) return psr.status();
  std::shared_ptr<PageState> ps = psr.value();
  const int P = r.h.page_height, H = r.h.record_height;
  // In a dry run, the first need of the samples lists the page and leaves it (left_page_:
  // every caller returns at once).
  auto ensure_samples = [&]() -> Status {
    if (dry_run_pages) {
      list_page(p, root, false);
      return Status::ok();
    }
    if (ps->samples_loaded) return Status::ok();
    auto s = r.page(p, root, true);
    return s ? Status::ok() : s.status();
  };
  auto ensure_local = [&]() -> Status {
    if (dry_run_pages) {
      list_page(p, root, true);
      return Status::ok();
    }
    MDT_RETURN_IF_ERROR(ensure_samples());
    return ps->local ? Status::ok() : r.build_local(*ps);
  };
  // Local tree index of the node with global box `box` at `height` (descends from the root).
  auto find_local = [&](const NodeBox& box, int height) -> std::size_t {
    std::size_t li = 0;
    NodeBox cur = root;
    for (int hh = P; hh > height; --hh) {
      const TreeNode& n = ps->local->node(li);
      const int nc = BonGeometry::child_count(n.branch);
      for (int c = 0; c < nc; ++c) {
        NodeBox cb = r.geom.child(cur, hh, n.branch, static_cast<unsigned>(c));
        bool inside = true;
        for (int j = 0; j < r.h.rank; ++j) inside = inside && cb.lo[j] <= box.lo[j] && box.lo[j] < cb.hi[j];
        if (inside) { li = n.first_child + static_cast<std::size_t>(c); cur = cb; break; }
      }
    }
    return li;
  };

  std::function<Status(std::size_t, const NodeBox&, int)> rec_walk = [&](std::size_t ri, const NodeBox& box, int d) -> Status {
    const Record& rec = ps->records[ri];
    NodeView v;
    v.box = box;
    v.height = r.h.root_height - d;
    v.depth = d;
    v.coef = rec.coef.data();
    v.error = rec.error;
    v.importance = rec.importance;
    v.file_leaf = rec.leaf();
    v.exact_model = v.height == 1 && r.h.model == Model::voxel_linear && r.h.inner_product == InnerProduct::grid_sum;
    if (ps->samples_loaded) v.page = ps.get();
    int dd = decide(v);
    if (dd == 0) return Status::ok();
    if (dd == 3) {
      MDT_RETURN_IF_ERROR(ensure_samples());
      if (left_page_) return Status::ok();
      v.page = ps.get();
      v.from_grid = true;
      emit(v);
      return Status::ok();
    }
    if (dd == 1 || v.file_leaf) { emit(v); return Status::ok(); }
    if (v.height > H) {
      for (unsigned c : order(rec.branch)) {
        MDT_RETURN_IF_ERROR(rec_walk(rec.first_child + c, r.geom.child(box, v.height, rec.branch, c), d + 1));
        if (left_page_) break;
      }
      return Status::ok();
    }
    if (v.height == 1) {
      MDT_RETURN_IF_ERROR(ensure_samples());
      return left_page_ ? Status::ok() : walk_samples(*ps, box, 1, d + 1);
    }
    MDT_RETURN_IF_ERROR(ensure_local());
    if (left_page_) return Status::ok();
    const std::size_t li = find_local(box, v.height);
    const TreeNode& n = ps->local->node(li);
    for (unsigned c : order(n.branch))
      MDT_RETURN_IF_ERROR(walk_local(*ps, n.first_child + c, r.geom.child(box, v.height, n.branch, c), d + 1));
    return Status::ok();
  };

  if (P > H) {
    const uint8_t rb = r.geom.branch(root, P);
    for (unsigned c : order(rb)) {
      MDT_RETURN_IF_ERROR(rec_walk(c, r.geom.child(root, P, rb, c), depth + 1));
      if (left_page_) break;
    }
    return Status::ok();
  }
  MDT_RETURN_IF_ERROR(ensure_local());
  if (left_page_) return Status::ok();
  const TreeNode& n = ps->local->node(0);
  if (P == 1) return walk_samples(*ps, root, 1, depth + 1);
  for (unsigned c : order(n.branch))
    MDT_RETURN_IF_ERROR(walk_local(*ps, n.first_child + c, r.geom.child(root, P, n.branch, c), depth + 1));
  return Status::ok();
}

Status Walker::walk_local(PageState& ps, std::size_t li, const NodeBox& box, int depth) {
  const TreeNode& n = ps.local->node(li);
  NodeView v;
  v.box = box;
  v.height = r.h.root_height - depth;
  v.depth = depth;
  v.coef = ps.local->coefficients(li).data();
  v.error = n.error;
  v.importance = n.importance;  // 255 unless the file's importance function rebuilt it
  v.page = &ps;
  v.rebuilt = true;
  v.exact_model = v.height == 1 && r.h.model == Model::voxel_linear && r.h.inner_product == InnerProduct::grid_sum;
  const int d = decide(v);
  if (d == 0) return Status::ok();
  if (d == 3) v.from_grid = true;
  if (d == 1 || d == 3 || v.file_leaf) { emit(v); return Status::ok(); }
  if (v.height == 1) return walk_samples(ps, box, 1, depth + 1);
  for (unsigned c : order(n.branch))
    MDT_RETURN_IF_ERROR(walk_local(ps, n.first_child + c, r.geom.child(box, v.height, n.branch, c), depth + 1));
  return Status::ok();
}

Status Walker::walk_samples(const PageState& ps, const NodeBox& box, int height, int depth) {
  const uint8_t br = r.geom.branch(box, height);
  for (unsigned c : order(br)) {
    NodeView v;
    v.box = r.geom.child(box, height, br, c);
    v.height = 0;
    v.depth = depth;
    v.sample_level = true;
    v.from_grid = true;
    v.file_leaf = true;
    v.page = &ps;
    const int d = decide(v);
    if (d != 0) emit(v);
  }
  return Status::ok();
}

// ---------------------------------------------------------------- public API

Reader::Reader() = default;
Reader::~Reader() { delete impl_; }
Reader::Reader(Reader&& o) noexcept : impl_(o.impl_) { o.impl_ = nullptr; }
Reader& Reader::operator=(Reader&& o) noexcept {
  std::swap(impl_, o.impl_);
  return *this;
}

Result<Reader> Reader::open(const std::string& path, const DecodeLimits& limits) {
  return out_of_memory_is_an_error("opening the file", [&]() -> Result<Reader> { return open_unguarded(path, limits); });
}

Result<Reader> Reader::open_memory(std::span<const uint8_t> bytes, const DecodeLimits& limits) {
  return out_of_memory_is_an_error("opening the file", [&]() -> Result<Reader> { return open_memory_unguarded(bytes, limits); });
}

Result<Reader> Reader::open_unguarded(const std::string& path, const DecodeLimits& limits) {
  Reader rd;
  rd.impl_ = new Impl();
  rd.impl_->limits = limits;
  if (path.empty()) return Status(Error::io_open, "the file name is empty");
  rd.impl_->fd = internal::open_read_nowait(path);  // a FIFO is refused below, not waited on
  if (rd.impl_->fd < 0) return Status(Error::io_open, path + ": " + std::strerror(errno));
  struct stat st {};
  if (::fstat(rd.impl_->fd, &st) != 0 || !S_ISREG(st.st_mode))
    return Status(Error::io_open, path + ": not a regular file");
  rd.impl_->file_size = static_cast<uint64_t>(st.st_size);
  MDT_RETURN_IF_ERROR(rd.impl_->load({}));
  return rd;
}

Result<Reader> Reader::open_memory_unguarded(std::span<const uint8_t> bytes, const DecodeLimits& limits) {
  Reader rd;
  rd.impl_ = new Impl();
  rd.impl_->limits = limits;
  rd.impl_->mem = bytes;
  rd.impl_->file_size = bytes.size();
  MDT_RETURN_IF_ERROR(rd.impl_->load({}));
  return rd;
}

const FileInfo& Reader::info() const noexcept {
  static const FileInfo no_file;
  return impl_ ? impl_->info : no_file;
}
DecodeStats Reader::stats() const noexcept { return impl_ ? impl_->stats : DecodeStats{}; }
void Reader::reset_stats() noexcept {
  if (impl_) impl_->stats = {};
}

uint64_t Reader::cached_bytes() const { return impl_ ? impl_->cached_bytes() : 0; }

std::vector<PageStats> Reader::page_stats() const {
  std::vector<PageStats> out;
  if (!impl_) return out;
  const Impl& m = *impl_;
  for (std::size_t p = 0; p < m.index.size(); ++p) {
    PageStats s;
    s.index = p;
    s.record_bytes = m.index[p].records_stored;
    s.sample_bytes = m.index[p].samples_stored;
    out.push_back(s);
  }
  // Codec and retained counts live in each sample block header: read them.
  for (auto& s : out) {
    std::vector<uint8_t> hb;
    const auto& e = m.index[s.index];
    const uint64_t block_at = m.page_data_offset + e.offset + e.records_stored;
    const std::size_t max_head = m.h.version >= 2 ? kSampleBlockHeaderMaxV2 : kSampleBlockHeaderSize;
    const std::size_t head = std::min<std::size_t>(e.samples_stored, max_head);
    if (head == 0 || !const_cast<Impl&>(m).read_at(block_at, head, hb)) continue;
    SampleBlockHeader hd;
    if (!read_sample_block_header(hb, m.h.version, hd)) continue;
    s.codec = static_cast<SampleCodec>(hd.codec <= kSampleCodecMax ? hd.codec : 0);
    s.retained_samples = hd.retained;
    const uint64_t struct_stored = hd.structure_stored, header_bytes = hd.size;
    std::vector<uint8_t> ph;
    if (s.codec == SampleCodec::predictive && header_bytes + struct_stored + 4 <= e.samples_stored &&
        const_cast<Impl&>(m).read_at(block_at + header_bytes + struct_stored, 4, ph)) {
      // Payload header (predictive-codec.md §3): Version, Mode, Sample_Type, Flags (bit 3 Multi);
      // version 2 files leave out Sample_Type (mdt-format.md §7.3).
      const uint8_t flags = m.h.version >= 2 ? ph[2] : ph[3];
      s.predictive_mode = ph[1];
      s.predictive_multi_axis = (ph[0] == 3 || ph[0] == 4) && (flags & 8) != 0;  // versions 3, 4
    }
    if (s.codec == SampleCodec::scaled && header_bytes + struct_stored + kScaledHeadBytes <= e.samples_stored &&
        const_cast<Impl&>(m).read_at(block_at + header_bytes + struct_stored, kScaledHeadBytes, ph)) {
      // Inner_Type, Scale, Divisor, Inner_Codec (mdt-format.md §7.6); a damaged head shows as read.
      if (const std::optional<ScaledHead> sh = read_scaled_head(ph)) {
        s.scaled_type = sh->step.inner;
        s.scaled_scale = sh->step.scale;
        s.scaled_divisor = sh->step.divisor;
        s.scaled_signed_zero = sh->step.signed_zero;
        s.scaled_codec = static_cast<SampleCodec>(sh->inner_codec <= kSampleCodecMax ? sh->inner_codec : 0);
      }
    }
  }
  return out;
}

Result<Region> Region::parse(std::string_view text, int rank) {
  Region r;
  std::size_t pos = 0;
  int axis = 0;
  while (pos <= text.size()) {
    std::size_t comma = text.find(',', pos);
    if (comma == std::string_view::npos) comma = text.size();
    std::string_view part = text.substr(pos, comma - pos);
    const std::size_t colon = part.find(':');
    if (colon == std::string_view::npos)
      return Status(Error::parse_error, "region part '" + std::string(part) + "' is not lo:hi");
    auto parse_u = [](std::string_view s, uint64_t& out) {
      if (s.empty()) return false;
      uint64_t v = 0;
      for (char ch : s) {
        if (ch < '0' || ch > '9') return false;
        if (v > (UINT64_MAX - 9) / 10) return false;
        v = v * 10 + static_cast<uint64_t>(ch - '0');
      }
      out = v;
      return true;
    };
    uint64_t lo = 0, hi = 0;
    if (!parse_u(part.substr(0, colon), lo) || !parse_u(part.substr(colon + 1), hi) || hi <= lo)
      return Status(Error::parse_error, "region part '" + std::string(part) + "' needs integers lo < hi");
    r.lo.push_back(lo);
    r.hi.push_back(hi);
    axis++;
    if (comma == text.size()) break;
    pos = comma + 1;
  }
  if (axis > rank) return Status(Error::parse_error, "region has " + num(static_cast<uint64_t>(axis)) + " axes, the volume " + num(static_cast<uint64_t>(rank)));
  return r;
}

Result<Region> Region::parse(std::string_view text, std::span<const uint64_t> dims) {
  auto r = parse(text, static_cast<int>(dims.size()));
  if (!r) return r;
  MDT_RETURN_IF_ERROR(check_region(r.value(), dims));
  return r;
}

Status check_region(const Region& r, std::span<const uint64_t> dims) {
  if (r.lo.size() != r.hi.size())
    return {Error::invalid_argument, "region lo and hi differ in length (" + num(r.lo.size()) + " and " +
                                         num(r.hi.size()) + "): they need one entry per axis"};
  if (r.lo.size() > dims.size())
    return {Error::invalid_argument, "region has " + num(r.lo.size()) + " axes, the volume " + num(dims.size())};
  static const char* const names[] = {"x", "y", "z", "t"};
  for (std::size_t j = 0; j < r.lo.size(); ++j) {
    const std::string range = std::string("region ") + (j < 4 ? names[j] : "axis " + num(j)) + " range " +
                              num(r.lo[j]) + ":" + num(r.hi[j]);
    if (r.lo[j] >= r.hi[j]) return {Error::invalid_argument, range + " is empty"};
    if (r.hi[j] > dims[j]) return {Error::invalid_argument, range + " exceeds the extent " + num(dims[j])};
  }
  return Status::ok();
}

Result<Volume> Reader::decode(const DecodeOptions& opt) {
  if (!impl_) return Status(Error::invalid_argument, "the reader has no open file");
  // A decode caches its pages for the call only: a viewer's pages (traverse with
  // keep_page_cache) are set aside meanwhile and come back after, not dropped with them.
  // (Also when a progress callback throws.)
  struct SetAside {
    Impl& m;
    decltype(Impl::cache) cache;
    decltype(Impl::lru) lru;
    uint64_t total;
    bool restore = true;
    explicit SetAside(Impl& i) : m(i), cache(std::move(i.cache)), lru(std::move(i.lru)), total(i.lru_total) { m.drop_cache(); }
    ~SetAside() {
      m.drop_cache();
      if (!restore) return;
      m.cache = std::move(cache);
      m.lru = std::move(lru);
      m.lru_total = total;
    }
  } aside(*impl_);
  auto r = out_of_memory_is_an_error("decoding", [&] { return decode_unguarded(opt); });
  if (!r && r.code() == Error::limit_exceeded) aside.restore = false;  // memory ran out: nothing is kept
  return r;
}

namespace {
// Whether the file gives any axis a kind (axis descriptions may carry only units or labels):
// otherwise axes have their roles by position (0-2 space, 3 time) or by the frame.
bool has_kinds(const FileInfo& info) {
  if (info.axes.size() != static_cast<std::size_t>(info.rank)) return false;
  for (const auto& a : info.axes)
    if (!a.kind.empty()) return true;
  return false;
}

}  // namespace

Result<Volume> Reader::decode_unguarded(const DecodeOptions& opt) {
  Impl& m = *impl_;
  const int k = m.h.rank;
  if (!std::isfinite(opt.error))
    return Status(Error::invalid_argument, "error threshold must be finite (< 0: the file's own)");
  if (opt.max_depth < -1) return Status(Error::invalid_argument, "max depth must be >= 0 or -1");
  // Output box.
  std::array<uint64_t, kMaxDims> lo{}, hi{};
  for (int j = 0; j < kMaxDims; ++j) { lo[j] = 0; hi[j] = j < k ? m.h.dims[j] : 1; }
  if (opt.region) {
    MDT_RETURN_IF_ERROR(check_region(*opt.region, std::span<const uint64_t>(m.h.dims.data(), static_cast<std::size_t>(k))));
    for (std::size_t j = 0; j < opt.region->lo.size(); ++j) {
      lo[j] = opt.region->lo[j];
      hi[j] = opt.region->hi[j];
    }
  }
  std::array<bool, kMaxDims> fixed{};
  for (auto [axis, value] : opt.fixed) {
    if (axis < 0 || axis >= k || value >= m.h.dims[axis])
      return Status(Error::invalid_argument, "slice axis " + std::to_string(axis) + "=" + num(value) + " is outside the volume");
    if (fixed[axis])
      return Status(Error::invalid_argument, "axis " + std::to_string(axis) + " is fixed twice (at " + num(lo[axis]) + " and " +
                                                 num(value) + ")");
    if (value < lo[axis] || value >= hi[axis])  // the region's range on that axis
      return Status(Error::invalid_argument, "fixed index " + num(value) + " is outside the region range " + num(lo[axis]) +
                                                 ":" + num(hi[axis]) + " of axis " + std::to_string(axis));
    lo[axis] = value;
    hi[axis] = value + 1;
    fixed[axis] = true;
  }
  std::vector<uint64_t> odims;
  for (int j = 0; j < k; ++j)
    if (!fixed[j]) odims.push_back(hi[j] - lo[j]);
  if (odims.empty()) odims.push_back(1);
  auto ov = Volume::create(m.h.type, odims, VolumeLimits{m.limits.max_samples, m.limits.max_extent});
  if (!ov) return ov.status();
  Volume out = std::move(ov.value());
  std::vector<double> sp;
  for (int j = 0; j < k; ++j)
    if (!fixed[j]) sp.push_back(m.h.spacing[j]);
  if (sp.size() == odims.size()) MDT_RETURN_IF_ERROR(out.set_spacing(std::move(sp)));  // the header's: checked at open
  out.set_metadata(m.info.metadata);
  out.set_sample_info(m.info.sample_info);
  {
    // A slice drops its fixed axes' descriptions.
    std::vector<AxisInfo> axes;
    if (!m.info.axes.empty())
      for (int j = 0; j < k; ++j) {
        if (fixed[j]) continue;
        axes.push_back(m.info.axes[static_cast<std::size_t>(j)]);
        // A region starts lo samples further along: its first sample's position.
        if (std::optional<double>& mn = axes.back().min; mn && lo[j] > 0) *mn += static_cast<double>(lo[j]) * m.h.spacing[j];
      }
    // Without axis kinds or a frame, axes 0-2 are space and axis 3 time by position (as NIfTI
    // numbers them and --slice t names them). A slice that drops a spatial axis but keeps axis
    // 3 or beyond would move time into a spatial position (a z slice of a series written to
    // NIfTI became x x y x t as three spatial axes), so its output says which axis is which,
    // keeping whatever else the axes carry (units, labels).
    auto role = [](int j) { return j < 3 ? "space" : j == 3 ? "time" : "list"; };
    bool moves = false;  // a kept axis lands where position means another role
    for (int j = 0, at = 0; j < k; ++j)
      if (!fixed[j]) moves = moves || std::string_view(role(j)) != role(at++);
    if (!m.info.frame && !has_kinds(m.info) && k > 3 && moves) {
      axes.resize(odims.size());
      for (int j = 0, at = 0; j < k; ++j)
        if (!fixed[j]) axes[static_cast<std::size_t>(at++)].kind = role(j);
    }
    if (!axes.empty() && axes.size() == odims.size()) out.set_axes(std::move(axes));
  }
  if (m.info.frame) {
    // The output's first sample sits at origin + sum_j lo_j * direction_j; sliced axes go.
    SpaceFrame f = *m.info.frame;
    for (int j = 0; j < k; ++j) {
      const auto& d = f.directions[static_cast<std::size_t>(j)];
      if (lo[j] == 0 || d.empty()) continue;
      if (f.origin.empty()) f.origin.assign(static_cast<std::size_t>(f.dimension), 0.0);
      for (std::size_t c = 0; c < d.size(); ++c) f.origin[c] += static_cast<double>(lo[j]) * d[c];
    }
    std::vector<std::vector<double>> dirs;
    for (int j = 0; j < k; ++j)
      if (!fixed[j]) dirs.push_back(f.directions[static_cast<std::size_t>(j)]);
    if (odims.size() > dirs.size()) dirs.resize(odims.size());  // every axis sliced: one sample
    f.directions = std::move(dirs);
    if (check_space_frame(f, out.rank()).is_ok()) out.set_frame(std::move(f));
  }
  // Strides of the output over the full k axes (fixed axes have extent 1).
  std::array<uint64_t, kMaxDims> ext{};
  for (int j = 0; j < k; ++j) ext[j] = hi[j] - lo[j];
  const Strides os = make_strides(ext.data(), k);
  const std::size_t ss = sample_size(m.h.type);

  const double t = opt.error < 0 ? m.h.error : std::max(opt.error, m.h.error);
  const bool coarse = (opt.error >= 0 && opt.error > m.h.error) || opt.max_depth >= 0;
  const double bound = t * m.h.sigma;
  const bool weighted = (m.h.flags & kHeaderFlagImportance) != 0;

  auto clip = [&](OwnedRange r) {
    for (int j = 0; j < k; ++j) { r.lo[j] = std::max(r.lo[j], lo[j]); r.hi[j] = std::min(r.hi[j], hi[j]); }
    return r;
  };
  // With threads, the pages the walk below decodes whole, in its order (children in order:
  // it flips no axis): at the file's bound, every page root that overlaps the output.
  struct PlanReset {
    Reader::Impl& m;
    ~PlanReset() { m.clear_plan(); }
  } plan_reset{m};
  const unsigned nthreads = worker_threads(opt.threads);
  if (nthreads > 1 && !coarse) {
    std::function<void(std::size_t, const NodeBox&, int)> visit = [&](std::size_t i, const NodeBox& box, int height) {
      const Record& rec = m.top[i];
      if (rec.leaf() || clip(owned_samples(m.geom, box)).empty()) return;
      if (height == m.h.page_height) {
        m.plan_pos.emplace(rec.first_child, m.plan.size());
        m.plan.emplace_back(rec.first_child, box);
        return;
      }
      for (int c = 0; c < BonGeometry::child_count(rec.branch); ++c)
        visit(rec.first_child + static_cast<std::size_t>(c),
              m.geom.child(box, height, rec.branch, static_cast<unsigned>(c)), height - 1);
    };
    visit(0, m.geom.root_box(), m.h.root_height);
    m.plan_threads = nthreads;
  }
  Walker w{m, {}, {}, {}, true};
  w.release_pages = true;
  w.decide = [&](const NodeView& v) -> int {
    const OwnedRange r = clip(owned_samples(m.geom, v.box));
    if (r.empty()) return 0;
    m.stats.nodes_visited++;
    if (v.sample_level) return 3;
    if (!coarse) return v.height == m.h.page_height && !v.file_leaf ? 3 : (v.file_leaf ? 1 : 2);
    if (opt.max_depth >= 0 && v.depth >= opt.max_depth) return 1;
    const double e = m.cut_error(v, bound, true) * (weighted ? v.importance / 255.0 : 1.0);
    if (e <= bound) return 1;
    if (v.height == 1 && !v.file_leaf) return 3;
    return 2;
  };
  // Progress: the share of the output's samples written, reported every 1/256 of them.
  const uint64_t total = out.sample_count();
  uint64_t written = 0, next_report = 0;
  auto written_more = [&](const OwnedRange& r) {
    if (!opt.progress) return;
    uint64_t n = 1;
    for (int j = 0; j < k; ++j) n *= r.hi[j] - r.lo[j];
    written += n;
    if (written < next_report || written >= total) return;
    opt.progress(static_cast<double>(written) / static_cast<double>(total));
    next_report = written + std::max<uint64_t>(1, total / 256);
  };
  w.emit = [&](const NodeView& v) {
    const OwnedRange r = clip(owned_samples(m.geom, v.box));
    written_more(r);
    if (!v.from_grid) {
      dispatch_type(m.h.type, [&]<class T>() { fill_leaf<T>(out.as<T>(), r, k, lo, os, m.eval, v.coef, v.box); });
      return;
    }
    const PageState& ps = *v.page;
    std::array<uint64_t, kMaxDims> po{}, gd{};
    for (int j = 0; j < k; ++j) { po[j] = ps.grid_range.lo[j]; gd[j] = ps.grid_range.hi[j] - ps.grid_range.lo[j]; }
    const Strides gs = make_strides(gd.data(), k);
    for_each_row(r, k, lo, os, [&](const std::array<uint64_t, kMaxDims>& c, uint64_t off, uint64_t n) {
      uint64_t go = 0;
      for (int j = 0; j < k; ++j) go += (c[j] - po[j]) * gs[j];
      std::memcpy(out.data() + off * ss, ps.grid.data() + go * ss, n * ss);
    });
  };
  // A coarser decode's pages depend on the nodal errors inside them: a dry run lists them.
  if (nthreads > 1 && coarse) m.plan_by_dry_run(w, nthreads);
  MDT_RETURN_IF_ERROR(w.run());
  // Pages are cached per call only: drop them to bound memory.
  m.drop_cache();
  if (opt.progress) opt.progress(1);
  return out;
}

namespace {
Status uncovered_status(const FileInfo& info) {
  if (info.uncovered_bytes == 0) return Status::ok();
  return {Error::corrupt_data, std::to_string(info.uncovered_bytes) + " of the file's " + std::to_string(info.file_bytes) +
                                   " bytes lie outside the header, the section table and every section (bytes appended "
                                   "to the file?)"};
}
// The decoded samples against the header's statistics: a lossless file decodes to exactly
// the Min and Max it declares, an L-infinity file within Error_Bound of them (spec §9). Checksums
// cannot tell a forged record whose CRCs were recomputed (a leaf of 128 in a file of Max 12).
// The smallest and largest decoded sample of v (of a part of the volume), merged into lo, hi.
void merge_range(const Volume& v, double& lo, double& hi) {
  if (v.sample_count() == 0) return;
  dispatch_type(v.type(), [&]<class T>() {
    const T* p = v.as<T>();
    T a = p[0], b = p[0];
    for (uint64_t i = 1; i < v.sample_count(); ++i) {
      a = std::min(a, p[i]);
      b = std::max(b, p[i]);
    }
    lo = std::min(lo, static_cast<double>(a));
    hi = std::max(hi, static_cast<double>(b));
  });
}

Status range_status(const FileInfo& info, double lo, double hi) {
  // Importance-weighted files have no bound, at threshold 0 neither (spec §9): a node of
  // importance 0 is a leaf whatever its error.
  if (info.bound_limited || info.importance_weighted || !(lo <= hi)) return Status::ok();
  const bool exact = info.error == 0;
  if (!exact && !std::isinf(info.norm_q)) return Status::ok();
  const double slack = exact ? 0.0 : info.eps * (1 + 1e-9) + 1e-12 * std::max(std::fabs(info.min), std::fabs(info.max));
  if (exact ? (lo == info.min && hi == info.max) : (lo >= info.min - slack && hi <= info.max + slack)) return Status::ok();
  char buf[240];
  if (exact)
    std::snprintf(buf, sizeof buf, "the samples decode to [%.17g, %.17g], but the lossless file's header declares Min %.17g "
                  "and Max %.17g", lo, hi, info.min, info.max);
  else
    std::snprintf(buf, sizeof buf, "the samples decode to [%.17g, %.17g], farther than the L-infinity bound %.17g from the "
                  "header's Min %.17g and Max %.17g", lo, hi, info.eps, info.min, info.max);
  return {Error::corrupt_data, buf};
}

// Every page decoded, and the samples' range against the header. A volume of more than
// kCheckSlabBytes is decoded in slabs of whole page rows along its last axis (each page once),
// so verifying a file takes a slab's memory, not the volume's (512^3 f32: 533 MB before).
constexpr uint64_t kCheckSlabBytes = uint64_t{64} << 20;

Status check_reader(Reader& r) {
  const FileInfo& info = r.info();
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  uint64_t count = 1;
  for (uint64_t n : info.dims) count *= n;
  const uint64_t bytes = count * sample_size(info.type);
  const int j = info.rank - 1;
  if (bytes <= kCheckSlabBytes || j < 0 || info.dims[static_cast<std::size_t>(j)] < 2) {
    auto v = r.decode();
    if (!v) return v.status();
    merge_range(v.value(), lo, hi);
  } else {
    const auto uj = static_cast<std::size_t>(j);
    const uint64_t extent = info.dims[uj], row_bytes = bytes / extent;
    // Page rows along axis j: lattice cells [m 2^P - pad, (m + 1) 2^P - pad) (spec §3).
    const uint64_t side = uint64_t{1} << std::min(info.page_height, 62);
    const uint64_t pad = r.impl()->geom.pads()[uj] % side;
    const uint64_t want = std::max<uint64_t>(1, kCheckSlabBytes / row_bytes);
    DecodeOptions opt;
    opt.region = Region{std::vector<uint64_t>(uj + 1, 0), info.dims};
    for (uint64_t at = 0; at < extent;) {
      // The page row boundary past `at`, then whole rows while the slab stays within `want`.
      uint64_t end = (at + pad) / side * side + side - pad;
      while (end < extent && end + side - at <= want) end += side;
      end = std::min(end, extent);
      opt.region->lo[uj] = at;
      opt.region->hi[uj] = end;
      auto v = r.decode(opt);
      if (!v) return v.status();
      merge_range(v.value(), lo, hi);
      at = end;
    }
  }
  MDT_RETURN_IF_ERROR(range_status(info, lo, hi));
  return uncovered_status(info);
}
}  // namespace

Status check_memory(std::span<const uint8_t> bytes, const DecodeLimits& limits) {
  auto r = Reader::open_memory(bytes, limits);
  if (!r) return r.status();
  return check_reader(r.value());
}

Status check_file(const std::string& path, const DecodeLimits& limits) {
  auto r = Reader::open(path, limits);
  if (!r) return r.status();
  return check_reader(r.value());
}

bool axis_is_spatial(const FileInfo& info, int axis) noexcept {
  if (axis < 0 || axis >= info.rank) return false;
  const auto j = static_cast<std::size_t>(axis);
  if (info.frame) return j < info.frame->directions.size() && !info.frame->directions[j].empty();
  if (has_kinds(info)) return internal::spatial_kind(info.axes[j].kind);
  return axis < 3;
}

Result<int> axis_named(const FileInfo& info, std::string_view name) {
  const std::string quoted = "'" + std::string(name) + "'";
  if (!name.empty() && name.size() < 3 && name.find_first_not_of("0123456789") == std::string_view::npos) {
    const int axis = std::stoi(std::string(name));
    if (axis >= info.rank)
      return Status(Error::invalid_argument, "axis " + std::to_string(axis) + ": the file has " + std::to_string(info.rank) + " axes");
    return axis;
  }
  const bool described = has_kinds(info);
  auto kinds = [&] {
    std::string k;
    for (const auto& a : info.axes) k += (k.empty() ? "" : " ") + (a.kind.empty() ? std::string("-") : a.kind);
    return k;
  };
  if (name == "t") {
    if (described) {
      for (int j = 0; j < info.rank; ++j)
        if (info.axes[static_cast<std::size_t>(j)].kind == "time") return j;
      return Status(Error::invalid_argument, "the file has no time axis (axis kinds: " + kinds() +
                                                 "): name the axis by its number, 0.." + std::to_string(info.rank - 1));
    }
    // By position: axis 3, unless the frame gives it a space direction.
    if (info.rank > 3 && !axis_is_spatial(info, 3)) return 3;
    if (info.rank > 3)
      return Status(Error::invalid_argument, "the file has no time axis (axis 3 has a space direction): name the axis "
                                             "by its number, 0.." + std::to_string(info.rank - 1));
    return Status(Error::invalid_argument, "t is axis 3, and the file has " + std::to_string(info.rank) + " axes");
  }
  if (name == "x" || name == "y" || name == "z") {
    const int want = name[0] - 'x';
    int seen = 0;
    for (int j = 0; j < info.rank; ++j)
      if (axis_is_spatial(info, j) && seen++ == want) return j;
    return Status(Error::invalid_argument, std::string(name) + " is spatial axis " + std::to_string(want + 1) +
                                               ", and the file has " + std::to_string(seen) + " spatial axes" +
                                               (described ? " (axis kinds: " + kinds() + ")" : std::string()));
  }
  return Status(Error::invalid_argument, quoted + " names no axis: give x, y, z, t or an axis number");
}

}  // namespace mdt
