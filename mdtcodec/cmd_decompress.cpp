// mdtcodec decompress IN.mdt OUT: decode a whole file, a region, a coarser level or a slice.
#include <cctype>
#include <cmath>
#include <memory>

#include "common.hpp"

namespace mdtcodec {
namespace {

struct DecompressArgs {
  std::string in, out;
  double error = -1;
  std::string region;
  int max_depth = -1;
  std::vector<std::string> slices;
  std::string endian = "little";
  bool gzip = false;
  unsigned threads = mdt::DecodeOptions{}.threads;
  bool json = false;
};

// "DIM=VALUE" with DIM an axis number or one of x, y, z, t (mdt::axis_named: by the file's axis
// kinds and frame, by position when it has neither; t was always axis 3, which in a list-first
// Slicer sequence cut a z plane).
mdt::Result<std::pair<int, uint64_t>> parse_slice(const std::string& text,
                                                  const mdt::FileInfo& info) {
  const auto eq = text.find('=');
  auto bad = [&](const std::string& why) {
    return mdt::Status(mdt::Error::invalid_argument, "'" + text + "': " + why);
  };
  if (eq == std::string::npos || eq == 0 || eq + 1 == text.size()) return bad("expected DIM=VALUE");
  const std::string dim = text.substr(0, eq), value = text.substr(eq + 1);
  const auto named = mdt::axis_named(info, dim);
  if (!named) return bad(named.status().message());
  const int axis = named.value();
  if (value.find_first_not_of("0123456789") != std::string::npos || value.size() > 19)
    return bad("VALUE must be a sample index");
  const uint64_t index = std::stoull(value);
  if (index >= info.dims[static_cast<std::size_t>(axis)])
    return bad("index " + value + " is outside 0.." +
               std::to_string(info.dims[static_cast<std::size_t>(axis)] - 1));
  return std::pair<int, uint64_t>{axis, index};
}

int run_decompress(const DecompressArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  if (!std::isfinite(a.error)) return usage_error("--error", "must be a finite number (< 0: the file's own bound)");
  if (a.max_depth < -1) return usage_error("--max-depth", "must be >= 0 or -1 (none)");
  if (const std::string why = output_volume_problem(a.out); !why.empty()) return usage_error(a.out, why);
  if (auto s = check_output_options(a.out, a.gzip); !s) return fail(a.gzip ? "--gzip" : a.out, s, kExitUsage);
  if (a.endian == "big" && kind_of(a.out) != FileKind::raw)
    return usage_error("--endian", "applies to .raw outputs; volume files are little-endian and say so in their header");
  if (auto s = check_distinct(a.in, a.out); !s) return fail(a.out, s, kExitUsage);
  if (auto s = check_output_path(a.out); !s) return fail(a.out, s);
  auto reader = mdt::Reader::open(a.in);
  if (!reader) return fail(a.in, reader.status());
  const mdt::FileInfo& info = reader->info();

  mdt::DecodeOptions opt;
  opt.error = a.error;
  // The threshold the output keeps: the file's own where --error is finer (a decode cannot add
  // detail the encoder pruned), which is said.
  const double delivered = a.error > info.error ? a.error : info.error;
  std::vector<std::string> notes;  // also the `notes` list of --json, as compress has
  if (a.error >= 0 && a.error < info.error) {
    notes.push_back("--error " + fmt(a.error) + " is finer than the file's bound " + fmt(info.error) +
                    "; the output keeps the file's bound");
    note(1, "note: " + notes.back());
  }
  opt.max_depth = a.max_depth;
  // A depth limit above the samples cuts wherever it reaches, whatever the error there: the
  // output's error is then not the bound's (blobs4d at --max-depth 2: 4.8 sigma for 0.5).
  if (a.max_depth >= 0 && a.max_depth < info.root_height) {
    notes.push_back("--max-depth " + std::to_string(a.max_depth) + " cuts the tree at that depth whatever the error " +
                    "there: the bound " + fmt(delivered) + " holds only where the depth limit did not stop the decode");
    note(1, "note: " + notes.back());
  }
  opt.threads = a.threads;
  if (!a.region.empty()) {
    auto region = mdt::Region::parse(a.region, info.dims);
    if (!region) return fail("--region", region.status(), kExitUsage);
    opt.region = std::move(region.value());
  }
  for (const auto& s : a.slices) {
    auto fixed = parse_slice(s, info);
    if (!fixed) return fail("--slice", fixed.status(), kExitUsage);
    const auto [axis, index] = fixed.value();
    // The library refuses a second entry for the same axis and a fixed index outside the
    // region's range on that axis too; here the message quotes the --slice as given.
    for (const auto& [seen, at] : opt.fixed)
      if (seen == axis)
        return usage_error("--slice", "'" + s + "': axis " + std::to_string(axis) + " is already fixed at " +
                                          std::to_string(at));
    const auto j = static_cast<std::size_t>(axis);
    if (opt.region && j < opt.region->lo.size() && (index < opt.region->lo[j] || index >= opt.region->hi[j]))
      return usage_error("--slice", "'" + s + "': index " + std::to_string(index) + " is outside the --region range " +
                                        std::to_string(opt.region->lo[j]) + ":" + std::to_string(opt.region->hi[j]) +
                                        " of axis " + std::to_string(axis));
    opt.fixed.push_back(fixed.value());
  }

  mdt::Result<mdt::Volume> vol = mdt::Status();
  {
    Progress progress(info.input_bytes);
    progress.stage("decoding " + a.in);
    opt.progress = [&progress](double f) { progress.fraction(f); };
    vol = reader->decode(opt);
    if (!vol) return fail(a.in, vol.status());
    progress.stage("writing " + a.out);
    OutputOptions out;
    out.endian = a.endian == "big" ? mdt::Endian::big : mdt::Endian::little;
    out.gzip = a.gzip;
    if (auto s = save_volume(vol.value(), a.out, out); !s) return fail(a.out, s);
  }
  const mdt::Volume& v = vol.value();
  if (const mdt::VolumeFormat format = mdt::volume_format_of(a.out);
      format != mdt::VolumeFormat::raw && !mdt::format_keeps_frame(v, format)) {
    const auto& f = *v.frame();
    notes.push_back(a.out + " cannot hold the volume's space frame (" +
                    (f.space.empty() ? std::to_string(f.dimension) + "-D space" : "space " + f.space) +
                    "): it keeps only the spacings; .nhdr or .nrrd keep the frame");
    note(1, "note: " + notes.back());
  }
  const mdt::DecodeStats st = reader->stats();
  const double secs = seconds_since(t0);
  if (a.json) {
    print_json({{"input", a.in},
                {"output", a.out},
                {"dims", v.dims()},
                {"type", mdt::sample_type_name(v.type())},
                {"output_bytes", v.byte_size()},
                {"file_bytes", info.file_bytes},
                {"bytes_read", st.bytes_read},
                {"pages_decoded", st.pages_decoded},
                {"pages", info.pages},
                {"nodes_visited", st.nodes_visited},
                {"error", number(delivered)},
                {"notes", notes},
                {"seconds", secs}});
  } else {
    Summary()
        .add("in", a.in)
        .add("out", a.out)
        .add("dims", dims_string(v.dims()))
        .add("type", mdt::sample_type_name(v.type()))
        .add("output_bytes", uint64_t{v.byte_size()})
        .add("bytes_read", st.bytes_read)
        .add("pages_decoded", st.pages_decoded)
        .add("seconds", secs)
        .print();
  }
  return kExitOk;
}

}  // namespace

Command add_decompress(CLI::App& app) {
  auto a = std::make_shared<DecompressArgs>();
  CLI::App* c =
      app.add_subcommand("decompress", "Decode an .mdt file into a volume (" + std::string(kVolumeNames) + ", .raw)");
  c->add_option("IN", a->in, "Input .mdt file")->required();
  c->add_option("OUT", a->out, "Output volume: .nhdr (+ .raw beside it), .nrrd, .nii, .nii.gz, .mha, .mhd (+ .raw beside it), .tif or .raw")
      ->required();
  c->add_option("--error", a->error,
                "Coarser error relative to sigma: nodes whose model is within it of the original are "
                "evaluated from it, so the output keeps the file's bound at this error (< 0 = the file's own)")
      ->capture_default_str();
  c->add_option("--region", a->region, "Decode only x0:x1,y0:y1,... (half-open sample ranges; axes left out: their whole extent)");
  c->add_option("--max-depth", a->max_depth,
                "Nodes at this depth are evaluated from their model (-1 = none)")
      ->capture_default_str();
  c->add_option("--slice", a->slices,
                "Fix an axis: DIM=VALUE, DIM a number or x|y|z|t (repeatable); "
                "the output drops that axis")
      ->allow_extra_args(false);  // one value per --slice: never the positionals after it
  c->add_option("--endian", a->endian, "Byte order of a .raw output")
      ->check(CLI::IsMember({"little", "big"}))
      ->capture_default_str();
  c->add_flag("--gzip", a->gzip, "Compressed output: NRRD gzip encoding, MetaImage CompressedData, TIFF Deflate (for NIfTI, name it .nii.gz)");
  c->add_option("-T,--threads", a->threads,
                "Threads for the page decodes at the file's bound (0 = one per hardware thread)")
      ->check(CLI::Range(0u, 256u))
      ->capture_default_str();
  c->add_flag("--json", a->json, "Print a JSON object (bytes_read, pages_decoded, ...) on stdout");
  return {c, [a] { return run_decompress(*a); }};
}

}  // namespace mdtcodec
