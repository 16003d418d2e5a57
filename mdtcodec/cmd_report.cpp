// mdtcodec report IN: the paper's Table 2 for one volume. For each model and error bound (L2,
// relative to sigma) it encodes twice: once with every node a full record (record height 1)
// for the paper's storage accounting, and once per requested codec with the default layout
// for the bytes an .mdt file really takes.
//
// Paper accounting (Wilhelms & Van Gelder 1994, Table 2): every data value is 4 bytes and a
// node is 12 bytes plus 4 per coefficient (16 for the mean model, 44 for the trilinear ones
// in 3-D), so  fraction = (retained_samples * 4 + nodes * node_bytes) / (samples * 4).
// The cell model keeps its samples in clusters (pages here) whose boundary samples are shared,
// so its retained count can exceed the sample count; the paper "either retains the entire
// data, or retains clusters of 27 data points (in 3D), whichever is smaller" (section 8.1),
// so the accounting takes the smaller of the two.
#include <cstdio>
#include <iostream>
#include <memory>

#include "common.hpp"

namespace mdtcodec {
namespace {

struct ReportArgs {
  std::string in;
  RawInput raw;
  std::vector<std::string> models{"mean", "voxel-linear", "cell-linear"};
  std::vector<double> errors{0.0, 0.01, 0.05};
  std::vector<std::string> codecs{"plain", "predictive"};
  bool json = false;
};

mdt::CodecChoice codec_choice(const std::string& c) {
  if (c == "plain") return mdt::CodecChoice::plain;
  if (c == "predictive") return mdt::CodecChoice::predictive;
  return mdt::CodecChoice::auto_select;
}

int run_report(const ReportArgs& a) {
  if (auto s = check_raw_options_apply({a.in}, a.raw); !s) return fail("--dims", s, kExitUsage);
  std::vector<mdt::Model> models;
  for (const auto& m : a.models) {
    auto pm = parse_model_option(m);
    if (!pm) return fail("--models", pm.status(), kExitUsage);
    models.push_back(*pm);
  }
  for (double e : a.errors)
    if (!(e >= 0)) return usage_error("--errors", "every error must be a number >= 0");

  auto vol = load_volume(a.in, a.raw, /*allow_mdt=*/false);
  if (!vol) return fail(a.in, vol.status());
  const mdt::Volume& v = vol.value();
  const uint64_t n = v.sample_count();
  const mdt::VolumeStats st = mdt::compute_stats(v);

  Json rows = Json::array();
  Progress progress(v.byte_size() / 4);  // dozens of encodes: show progress sooner
  for (mdt::Model m : models) {
    const uint64_t node_bytes = 12 + 4 * static_cast<uint64_t>(mdt::coefficient_count(m, v.rank()));
    for (double e : a.errors) {
      const std::string what = std::string(mdt::model_name(m)) + " error " + fmt(e);
      progress.stage("report: " + what + " (paper accounting)");
      mdt::EncodeOptions paper = mdt::EncodeOptions::rms_error(e, m);
      paper.record_height = 1;
      // The paper's accounting is of the pruned tree: its leaves as pruned, every page's
      // (no page coded without its leaves, which the predictive codec would win on smooth data).
      paper.codec = mdt::CodecChoice::plain;
      paper.try_unpruned_pages = false;
      auto rp = mdt::encode(v, paper);
      if (!rp) return fail(a.in, rp.status());
      const mdt::EncodeReport& P = rp->report;
      const uint64_t paper_retained = std::min(P.retained_samples, n);
      const double paper_fraction = n ? (static_cast<double>(paper_retained) * 4.0 +
                                         static_cast<double>(P.nodes * node_bytes)) /
                                            (static_cast<double>(n) * 4.0)
                                      : 0.0;
      for (const auto& c : a.codecs) {
        progress.stage("report: " + what + " codec " + c);
        mdt::EncodeOptions real = mdt::EncodeOptions::rms_error(e, m);
        real.codec = codec_choice(c);
        auto rf = mdt::encode(v, real);
        if (!rf) return fail(a.in, rf.status());
        const mdt::EncodeReport& F = rf->report;
        rows.push_back(
            {{"model", mdt::model_name(m)},
             {"error", e},
             {"codec", c},
             {"paper_nodes", P.nodes},
             {"paper_retained_samples", paper_retained},
             {"node_bytes", node_bytes},
             {"paper_fraction", number(paper_fraction)},
             {"file_bytes", F.output_bytes},
             {"input_bytes", F.input_bytes},
             {"file_fraction", number(F.input_bytes ? static_cast<double>(F.output_bytes) /
                                                          static_cast<double>(F.input_bytes)
                                                    : 0.0)},
             {"nodes", F.nodes},
             {"retained_samples", F.retained_samples},
             {"max_nodal_error", number(F.max_nodal_error)},
             {"rmse", number(F.rmse)},
             {"max_abs_error", number(F.max_abs_error)},
             {"rmse_sigma", number(st.stddev > 0 ? F.rmse / st.stddev : 0.0)},
             {"max_abs_error_sigma", number(st.stddev > 0 ? F.max_abs_error / st.stddev : 0.0)}});
      }
    }
  }

  progress.done();
  if (a.json) {
    print_json({{"input", a.in},
                {"dims", v.dims()},
                {"type", mdt::sample_type_name(v.type())},
                {"samples", n},
                {"sigma", number(st.stddev)},
                {"norm", "2"},
                {"paper_accounting",
                 "(paper_retained_samples*4 + paper_nodes*node_bytes) / (samples*4), record_height 1; "
                 "paper_retained_samples: the cell model's clusters or the entire data, whichever is smaller"},
                {"rows", rows}});
    return kExitOk;
  }
  std::cout
      << "# " << a.in << ": " << dims_string(v.dims()) << ' ' << mdt::sample_type_name(v.type())
      << ", " << n << " samples, sigma " << fmt(st.stddev)
      << "; L2 bound, error relative to sigma\n"
      << "# paper%: (retained x 4 B + nodes x node_bytes) / (samples x 4 B), every node a record\n"
      << "# paper_retained: samples no leaf model represents (cell model: its clusters, which share\n"
      << "#   boundary samples, or the entire data, whichever is smaller, as in the paper)\n"
      << "# file%:  .mdt file bytes / native sample bytes (default layout)\n";
  char buf[256];
  // nodes and retained samples are the paper accounting's (every node a record), not the file's
  // (--json has both).
  std::snprintf(buf, sizeof buf, "%-13s %6s %-10s %11s %14s %9s %11s %8s %10s %12s\n", "model",
                "error", "codec", "paper_nodes", "paper_retained", "paper%", "file_bytes", "file%", "rmse/sig",
                "maxabs/sig");
  std::cout << buf;
  for (const auto& r : rows) {
    auto pct = [](const Json& x) {
      return x.is_null() ? std::string("-") : fmt(100.0 * x.get<double>());
    };
    std::snprintf(buf, sizeof buf, "%-13s %6s %-10s %11llu %14llu %9s %11llu %8s %10s %12s\n",
                  r["model"].get<std::string>().c_str(), fmt(r["error"].get<double>()).c_str(),
                  r["codec"].get<std::string>().c_str(),
                  static_cast<unsigned long long>(r["paper_nodes"].get<uint64_t>()),
                  static_cast<unsigned long long>(r["paper_retained_samples"].get<uint64_t>()),
                  pct(r["paper_fraction"]).c_str(),
                  static_cast<unsigned long long>(r["file_bytes"].get<uint64_t>()),
                  pct(r["file_fraction"]).c_str(),
                  r["rmse_sigma"].is_null() ? "-" : fmt(r["rmse_sigma"].get<double>()).c_str(),
                  r["max_abs_error_sigma"].is_null()
                      ? "-"
                      : fmt(r["max_abs_error_sigma"].get<double>()).c_str());
    std::cout << buf;
  }
  return kExitOk;
}

}  // namespace

Command add_report(CLI::App& app) {
  auto a = std::make_shared<ReportArgs>();
  CLI::App* c = app.add_subcommand("report",
                                   "The paper's Table 2 for a volume: models x error bounds, paper "
                                   "accounting and real file bytes");
  c->add_option("IN", a->in, "Input volume (" + std::string(kInputVolumeNames) + ", .raw)")->required();
  add_raw_options(c, a->raw);
  // Lists are one comma-separated argument each (allow_extra_args(false)), so that the input
  // after them is never taken for another list item.
  c->add_option("--models", a->models, "Models to run")->delimiter(',')->allow_extra_args(false)->capture_default_str();
  c->add_option("--errors", a->errors, "L2 error bounds relative to sigma")
      ->delimiter(',')
      ->allow_extra_args(false)
      ->capture_default_str();
  c->add_option("--codec", a->codecs,
                "Retained-sample codecs for the file rows: auto, plain, predictive")
      ->delimiter(',')
      ->allow_extra_args(false)
      ->check(CLI::IsMember({"auto", "plain", "predictive"}))
      ->capture_default_str();
  c->add_flag("--json", a->json, "Print one JSON object with a row per model, error and codec");
  return {c, [a] { return run_report(*a); }};
}

}  // namespace mdtcodec
