// mdtcodec compress IN OUT.mdt: prune the BON tree of a volume (paper §5) and write .mdt.
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>

#include "common.hpp"

namespace mdtcodec {
namespace {

struct CompressArgs {
  std::string in, out;
  RawInput raw;
  std::string model = "mean";
  std::string inner_product = "grid-sum";
  double error = 0;
  std::string norm = "inf";
  std::string importance;
  std::string region;
  int max_depth = -1;
  uint64_t max_nodes = 0;
  uint64_t max_bytes = 0;
  int cluster = 27;
  std::string codec = "auto";
  int record_height = mdt::EncodeOptions{}.record_height;
  int page_height = mdt::EncodeOptions{}.page_height;
  double page_budget = 0;  // percent
  int format_version = mdt::kFormatVersion;
  bool centred_tree = mdt::EncodeOptions{}.centred_tree;
  int lzma_preset = mdt::EncodeOptions{}.lzma_preset;
  std::string effort = mdt::effort_name(mdt::EncodeOptions{}.effort);
  std::string entropy = mdt::entropy_name(mdt::EncodeOptions{}.entropy);
  unsigned threads = mdt::EncodeOptions{}.threads;
  bool json = false;
  // Set by CLI11: whether the user gave these (the library caps them silently).
  const CLI::Option* record_height_opt = nullptr;
  const CLI::Option* cluster_opt = nullptr;
  const CLI::Option* inner_product_opt = nullptr;
  const CLI::Option* centred_opt = nullptr;
};

Json pages_by_codec(const mdt::EncodeReport& r) {
  Json j = Json::object();
  for (std::size_t c = 0; c < r.pages_by_codec.size(); ++c)
    j[mdt::sample_codec_name(static_cast<mdt::SampleCodec>(c))] = r.pages_by_codec[c];
  return j;
}

// Where the encoder did not do what the options asked for, a line each: the library caps a page
// height above the root, a record height above the page height, and keeps a chosen sample
// codec only on the pages it applies to (the auto choice codes the others).
std::vector<std::string> option_notes(const CompressArgs& a, const mdt::EncodeResult& enc) {
  std::vector<std::string> out;
  auto rd = mdt::Reader::open_memory(enc.bytes);
  if (!rd) return out;  // cannot happen for the encoder's own bytes; the file was checked
  const mdt::FileInfo& f = rd->info();
  if (!a.importance.empty() && !f.importance_weighted)
    out.push_back("--importance: every sample's importance is 1 (the function is 1 from " + fmt(f.min) + " to " +
                  fmt(f.max) + "): the file is encoded unweighted");
  if (a.page_height > 0 && f.page_height != a.page_height)
    out.push_back("--page-height " + std::to_string(a.page_height) + ": the tree's root height is " +
                  std::to_string(f.root_height) + ", so the pages are rooted at height " +
                  std::to_string(f.page_height));
  if (given(a.record_height_opt) && a.record_height > 0 && f.record_height != a.record_height)
    out.push_back("--record-height " + std::to_string(a.record_height) + ": capped at the page height " +
                  std::to_string(f.page_height));
  // Node records hold their models in float32 (spec §4): f64 data below its normal range loses
  // its digits there, and below 1.4e-45 becomes 0. Decodes and error-bounded traversals never
  // use such a record in place of what it stands for (its error plus the rounding misses any
  // bound that small), but a depth-limited view draws it.
  const double magnitude = std::max(std::fabs(f.min), std::fabs(f.max));
  if (f.type == mdt::SampleType::f64 && magnitude > 0 && magnitude < static_cast<double>(std::numeric_limits<float>::min()))
    out.push_back("the samples (largest magnitude " + fmt(magnitude) +
                  ") are below float32's normal range, in which node records store their models: a depth-limited "
                  "view (mdtrender --max-depth, --time-budget) draws coarse nodes with fewer digits, or as 0 below "
                  "1.4e-45; decodes and error-bounded views are unaffected. Rescale the volume to keep them");
  if (a.codec != "auto") {
    uint64_t pages = 0, other = 0;
    std::map<std::string, uint64_t> used;
    for (const mdt::PageStats& ps : rd->page_stats()) {
      if (ps.retained_samples == 0) continue;  // nothing to code: any codec would do
      ++pages;
      // A scaled page codes its floats as integers by another codec: that one is what it used.
      const mdt::SampleCodec c = ps.codec == mdt::SampleCodec::scaled ? ps.scaled_codec : ps.codec;
      const bool plain = c == mdt::SampleCodec::raw || c == mdt::SampleCodec::zlib || c == mdt::SampleCodec::zstd ||
                         c == mdt::SampleCodec::lzma || c == mdt::SampleCodec::rank;
      const bool match = a.codec == "plain"        ? plain
                         : a.codec == "predictive" ? c == mdt::SampleCodec::predictive
                                                   : c == mdt::SampleCodec::context;
      if (!match) {
        ++other;
        ++used[mdt::sample_codec_name(ps.codec)];
      }
    }
    if (other > 0) {
      std::string mix;
      for (const auto& [name, n] : used) mix += (mix.empty() ? "" : ", ") + name + " " + std::to_string(n);
      const std::string why = a.codec == "context" ? " (it codes exact integer pages of at most 256 distinct values)" : "";
      out.push_back("--codec " + a.codec + ": " + std::to_string(other) + " of " + std::to_string(pages) +
                    " pages could not use it" + why + " and have the automatic choice: " + mix);
    }
  }
  return out;
}

int run_compress(const CompressArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  if (auto s = check_raw_options_apply({a.in}, a.raw); !s) return fail("--dims", s, kExitUsage);
  mdt::EncodeOptions opt;
  auto model = parse_model_option(a.model);
  if (!model) return fail("--model", model.status(), kExitUsage);
  auto ip = parse_inner_product(a.inner_product);
  if (!ip) return fail("--inner-product", ip.status(), kExitUsage);
  auto q = parse_norm(a.norm);
  if (!q) return fail("--norm", q.status(), kExitUsage);
  if (!(a.error >= 0) || !std::isfinite(a.error)) return usage_error("--error", "must be a finite number >= 0 (0 = lossless)");
  if (a.max_depth < -1) return usage_error("--max-depth", "must be >= 0 or -1 (no limit)");
  // NaN passes CLI11's range check (every comparison with it is false).
  if (!(a.page_budget >= 0 && a.page_budget <= 1000)) return usage_error("--page-budget", "must be a percentage 0..1000");
  if (a.page_budget > 0 && a.page_height > 0)
    return usage_error("--page-budget", "applies to the automatic page height only (not with --page-height)");
  if (a.format_version < 2 && given(a.centred_opt) && a.centred_tree)
    return usage_error("--centred-tree", "needs format version 2 (version 1 files hold the paper's tree)");
  if (given(a.cluster_opt) && *model != mdt::Model::cell_linear)
    return usage_error("--cluster", "applies to --model cell-linear only");
  if (given(a.inner_product_opt) && *model == mdt::Model::cell_linear)
    return usage_error("--inner-product", "applies to the voxel models only (the cell model integrates over each cell)");
  opt.model = *model;
  opt.inner_product = *ip;
  opt.norm_q = *q;
  opt.error = a.error;
  opt.max_depth = a.max_depth;
  opt.max_nodes = a.max_nodes;
  opt.max_bytes = a.max_bytes;
  opt.cluster = a.cluster;
  opt.codec = a.codec == "plain"        ? mdt::CodecChoice::plain
              : a.codec == "predictive" ? mdt::CodecChoice::predictive
              : a.codec == "context"    ? mdt::CodecChoice::context
                                        : mdt::CodecChoice::auto_select;
  opt.record_height = a.record_height;
  opt.page_height = a.page_height;
  opt.page_budget = a.page_budget / 100.0;
  opt.format_version = static_cast<uint16_t>(a.format_version);
  opt.centred_tree = a.centred_tree;
  opt.lzma_preset = a.lzma_preset;
  opt.effort = a.effort == "fast" ? mdt::Effort::fast : a.effort == "balanced" ? mdt::Effort::balanced : mdt::Effort::best;
  opt.entropy = a.entropy == "range" ? mdt::Entropy::range : a.entropy == "streams" ? mdt::Entropy::streams : mdt::Entropy::auto_select;
  opt.threads = a.threads;
  if (!a.importance.empty()) {
    auto tf = mdt::ImportanceFunction::load(a.importance);
    if (!tf) return fail(a.importance, tf.status());
    opt.importance = std::move(tf.value());
  }
  if (kind_of(a.in) == FileKind::mdt)
    return usage_error(a.in, "is an .mdt file: compress reads a volume (decompress it first to encode it again)");
  if (auto s = check_distinct(a.in, a.out); !s) return fail(a.out, s, kExitUsage);
  // An .mdt file under a volume's name is a swapped or mistyped argument, and would pass for a
  // volume later.
  if (kind_of(a.out) == FileKind::volume || kind_of(a.out) == FileKind::raw)
    return usage_error(a.out, "is a volume file name (" + std::string(kVolumeNames) + ", .raw); compress writes an .mdt file");
  // ".mdt" alone is a hidden file without an extension, most likely a name left out.
  if (const std::string name = std::filesystem::path(a.out).filename().string();
      name.size() == 4 && name[0] == '.' && kind_of("x" + name) == FileKind::mdt)
    return usage_error(a.out, "the output name is only an extension: give it a name before .mdt (out.mdt)");
  if (!a.importance.empty())
    if (auto s = check_distinct(a.importance, a.out); !s) return fail(a.out, s, kExitUsage);
  if (auto s = check_output_path(a.out); !s) return fail(a.out, s);

  Progress progress(input_size_hint(a.in));
  progress.stage("reading " + a.in);
  auto vol = load_volume(a.in, a.raw, /*allow_mdt=*/false);
  if (!vol) return fail(a.in, vol.status());
  const mdt::Volume& v = vol.value();
  if (!a.region.empty()) {
    auto region = mdt::Region::parse(a.region, v.dims());
    if (!region) return fail("--region", region.status(), kExitUsage);
    opt.region = std::move(region.value());
  }

  progress.stage("encoding " + a.in);
  opt.progress = [&progress](double f) { progress.fraction(f); };
  auto enc = mdt::encode(v, opt);
  if (!enc) return fail(a.in, enc.status());
  progress.stage("writing " + a.out);
  if (auto s = mdt::write_file_atomic(a.out, enc->bytes); !s) return fail(a.out, s);
  progress.done();
  const mdt::EncodeReport& r = enc->report;
  const std::vector<std::string> notes = option_notes(a, enc.value());
  for (const std::string& n : notes) note(1, "note: " + n);
  const double secs = seconds_since(t0);
  const double bps = v.sample_count() ? 8.0 * static_cast<double>(r.output_bytes) /
                                            static_cast<double>(v.sample_count())
                                      : 0.0;
  if (a.json) {
    Json j{{"input", a.in},
           {"output", a.out},
           {"dims", v.dims()},
           {"type", mdt::sample_type_name(v.type())},
           {"model", mdt::model_name(opt.model)},
           {"error", number(r.error)},
           {"requested_error", opt.error},
           {"norm", norm_name(opt.norm_q)},
           {"codec", a.codec},
           {"effort", a.effort},
           {"entropy", a.entropy},
           {"input_bytes", r.input_bytes},
           {"output_bytes", r.output_bytes},
           {"ratio", number(r.ratio)},
           {"bits_per_sample", number(bps)},
           {"nodes", r.nodes},
           {"leaves", r.leaves},
           {"record_nodes", r.record_nodes},
           {"retained_samples", r.retained_samples},
           {"pages", r.pages},
           {"page_height", r.page_height},
           {"pages_by_codec", pages_by_codec(r)},
           {"record_bytes", r.record_bytes},
           {"max_nodal_error", number(r.max_nodal_error)},
           {"rmse", number(r.rmse)},
           {"max_abs_error", number(r.max_abs_error)},
           {"sigma", number(r.sigma)},
           {"eps", number(r.eps)},
           {"notes", notes},
           {"seconds", secs}};
    print_json(j);
  } else {
    Summary()
        .add("in", a.in)
        .add("out", a.out)
        .add("model", mdt::model_name(opt.model))
        .add("error", r.error)
        .add("norm", norm_name(opt.norm_q))
        .add("input_bytes", r.input_bytes)
        .add("output_bytes", r.output_bytes)
        .add("ratio", r.ratio)
        .add("bits_per_sample", bps)
        .add("nodes", r.nodes)
        .add("retained_samples", r.retained_samples)
        .add("pages", r.pages)
        .add("page_height", r.page_height)
        .add("max_nodal_error", r.max_nodal_error)
        .add("rmse", r.rmse)
        .add("max_abs_error", r.max_abs_error)
        .add("seconds", secs)
        .print();
  }
  return kExitOk;
}

}  // namespace

Command add_compress(CLI::App& app) {
  auto a = std::make_shared<CompressArgs>();
  CLI::App* c =
      app.add_subcommand("compress", "Encode a volume (" + std::string(kInputVolumeNames) + ", .raw) into an .mdt file");
  c->add_option("IN", a->in, "Input volume")->required();
  c->add_option("OUT", a->out, "Output .mdt file (written atomically)")->required();
  add_raw_options(c, a->raw);
  c->add_option("--model", a->model, "Node model: mean | voxel-linear | cell-linear")
      ->capture_default_str();
  c->add_option("--error", a->error,
                "Error bound relative to the data's standard deviation (0 = lossless)")
      ->capture_default_str();
  c->add_option("--norm", a->norm, "Norm of the bound: a number q >= 1 (2 = RMSE per leaf) or inf")
      ->capture_default_str();
  a->inner_product_opt = c->add_option("--inner-product", a->inner_product, "Voxel models: grid-sum | integral")
      ->capture_default_str();
  c->add_option("--importance", a->importance,
                "Importance transfer function file ('value importance' lines)");
  c->add_option("--region", a->region,
                "Keep detail only in x0:x1,y0:y1,... (half-open sample ranges; axes left out: their whole extent)");
  c->add_option("--max-depth", a->max_depth, "Nodes at this depth become leaves (-1 = no limit)")
      ->capture_default_str();
  c->add_option("--max-nodes", a->max_nodes, "Node budget: raise the bound until the pruned tree keeps at most N nodes (0 = none)")
      ->check(non_negative_integer())
      ->capture_default_str();
  c->add_option("--max-bytes", a->max_bytes, "File size budget in bytes: raise the error threshold until the file fits (0 = none)")
      ->check(non_negative_integer());
  a->cluster_opt = c->add_option("--cluster", a->cluster, "Cell model cluster size: 27 or 125")
      ->check(CLI::IsMember({27, 125}))
      ->capture_default_str();
  c->add_option("--codec", a->codec,
                 "Retained-sample codec: auto | plain | predictive | context (exact integer pages of at most 256 values)")
      ->check(CLI::IsMember({"auto", "plain", "predictive", "context"}))
      ->capture_default_str();
  a->record_height_opt =
      c->add_option("--record-height", a->record_height,
                    "Full node records for heights >= H (0 = automatic: 4, 8 for 2-D, 16 for 1-D, or only above the pages where records "
                    "inside them would keep a small volume from finer pages)")
          ->check(CLI::Range(0, 30))
          ->capture_default_str();
  c->add_option("--lzma-preset", a->lzma_preset,
                "Exactly coded pages also try LZMA2 at this preset, 0-9 (-1 = never: about 3x faster lossless encodes, 10-25 % larger on some volumes)")
      ->capture_default_str()
      ->check(CLI::Range(-1, 9));
  c->add_option("--effort", a->effort,
                "Encoder search: fast | balanced | best (smaller files, slower encodes)")
      ->check(CLI::IsMember({"fast", "balanced", "best"}))
      ->capture_default_str();
  c->add_option("--entropy", a->entropy,
                "Predictive entropy back end: auto | range (smallest) | streams (2-3x faster decodes; with --lzma-preset -1 for the fastest)")
      ->check(CLI::IsMember({"auto", "range", "streams"}))
      ->capture_default_str();
  c->add_option("--page-height", a->page_height, "Pages are subtrees rooted at height P (P >= H; 0 = automatic)")
      ->capture_default_str();
  c->add_option("--page-budget", a->page_budget,
                "Automatic page height: take finer pages (faster region decodes) while the file grows at most PCT % over the automatic choice; each height tried costs about one more encode")
      ->check(CLI::Range(0.0, 1000.0))
      ->capture_default_str();
  c->add_option("--format-version", a->format_version,
                "The .mdt format version to write: 2 (compact page index) or 1, for readers that predate version 2; the decoded volume is the same")
      ->check(CLI::Range(1, static_cast<int>(mdt::kFormatVersion)))
      ->capture_default_str();
  a->centred_opt = c->add_flag("--centred-tree,!--plain-tree", a->centred_tree,
              "Centre the BON tree on the volume (the default): each axis' first split falls at its half, so each 1/8 region is made of whole pages; --plain-tree: the paper's tree, split at powers of two from the origin (format version 1 files always are)");
  c->add_option("-T,--threads", a->threads,
                "Threads for the tree build, pruning and page encodes (0 = one per hardware thread); the file is the same for any count")
      ->check(CLI::Range(0u, 256u))
      ->capture_default_str();
  c->add_flag("--json", a->json, "Print the encode report as one JSON object on stdout");
  return {c, [a] { return run_compress(*a); }};
}

}  // namespace mdtcodec
