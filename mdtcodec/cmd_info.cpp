// mdtcodec info FILE: header fields, sizes and the per-page codec mix of an .mdt file (read
// from the header and page index only), or the header and statistics of a volume.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <memory>

#include "common.hpp"

namespace mdtcodec {
namespace {

struct InfoArgs {
  std::string file;
  RawInput raw;
  bool pages = false;
  bool json = false;
};

// A scaled page's integers (mdt-format.md §7.6): "u8 context", the integer type and codec.
std::string scaled_label(const mdt::PageStats& p) {
  return std::string(mdt::sample_type_name(p.scaled_type)) + " " + mdt::sample_codec_name(p.scaled_codec);
}

double bits_per(uint64_t bytes, uint64_t samples) {
  return samples ? 8.0 * static_cast<double>(bytes) / static_cast<double>(samples) : 0.0;
}

void print_lines(const std::vector<std::pair<std::string, std::string>>& rows) {
  std::size_t w = 0;
  for (const auto& r : rows) w = std::max(w, r.first.size());
  for (const auto& r : rows)
    std::cout << r.first << ':' << std::string(w + 1 - r.first.size(), ' ') << printable(r.second) << '\n';
}

std::string spacing_text(const std::vector<double>& sp) {
  std::string r;
  for (double x : sp) r += (r.empty() ? "" : " ") + fmt(x);
  return r;
}

std::string vector_text(const std::vector<double>& x) {
  if (x.empty()) return "none";
  std::string r = "(";
  for (std::size_t i = 0; i < x.size(); ++i) r += (i ? "," : "") + fmt(x[i]);
  return r + ")";
}

// The NRRD-style space fields, as text rows or as one JSON value (null without a frame).
void add_frame_rows(const std::optional<mdt::SpaceFrame>& f, std::vector<std::pair<std::string, std::string>>& rows) {
  if (!f) return;
  rows.emplace_back("space", f->space.empty() ? "dimension " + std::to_string(f->dimension) : f->space);
  std::string dirs;
  for (const auto& d : f->directions) dirs += (dirs.empty() ? "" : " ") + vector_text(d);
  rows.emplace_back("space_directions", dirs);
  if (!f->origin.empty()) rows.emplace_back("space_origin", vector_text(f->origin));
  if (!f->measurement_frame.empty()) {
    std::string m;
    for (const auto& v : f->measurement_frame) m += (m.empty() ? "" : " ") + vector_text(v);
    rows.emplace_back("measurement_frame", m);
  }
  if (!f->units.empty()) {
    std::string u;
    for (const auto& x : f->units) u += (u.empty() ? "" : " ") + ("\"" + x + "\"");
    rows.emplace_back("space_units", u);
  }
}

void add_metadata_rows(const std::vector<std::pair<std::string, std::string>>& m,
                       std::vector<std::pair<std::string, std::string>>& rows) {
  for (const auto& [k, v] : m) rows.emplace_back("metadata", k + ":=" + v);
}

void add_axes_rows(const std::vector<mdt::AxisInfo>& axes, std::vector<std::pair<std::string, std::string>>& rows) {
  for (std::size_t j = 0; j < axes.size(); ++j) {
    const mdt::AxisInfo& a = axes[j];
    std::string t;
    for (auto [name, val] : {std::pair<const char*, const std::string*>{"kind", &a.kind}, {"label", &a.label},
                             {"unit", &a.unit}, {"center", &a.center}})
      if (!val->empty()) t += (t.empty() ? "" : " ") + std::string(name) + "=" + *val;
    if (a.min) t += (t.empty() ? "" : " ") + std::string("min=") + fmt(*a.min);
    if (a.thickness) t += (t.empty() ? "" : " ") + std::string("thickness=") + fmt(*a.thickness);
    rows.emplace_back("axis " + std::to_string(j), t.empty() ? "-" : t);
  }
}

void add_sample_info_rows(const mdt::SampleInfo& s, std::vector<std::pair<std::string, std::string>>& rows) {
  if (!s.units.empty()) rows.emplace_back("sample_units", s.units);
  if (!s.content.empty()) rows.emplace_back("content", s.content);
  if (s.old_min || s.old_max)
    rows.emplace_back("old_range", (s.old_min ? fmt(*s.old_min) : std::string("?")) + " .. " +
                                       (s.old_max ? fmt(*s.old_max) : std::string("?")));
}

Json sample_info_json(const mdt::SampleInfo& s) {
  auto opt = [](const std::optional<double>& x) { return x ? Json(*x) : Json(nullptr); };
  return Json{{"units", s.units.empty() ? Json(nullptr) : Json(s.units)},
              {"content", s.content.empty() ? Json(nullptr) : Json(s.content)},
              {"old_min", opt(s.old_min)},
              {"old_max", opt(s.old_max)}};
}

Json axes_json(const std::vector<mdt::AxisInfo>& axes) {
  Json a = Json::array();
  for (const mdt::AxisInfo& x : axes)
    a.push_back({{"kind", x.kind}, {"label", x.label}, {"unit", x.unit}, {"center", x.center},
                 {"min", x.min ? Json(*x.min) : Json(nullptr)},
                 {"thickness", x.thickness ? Json(*x.thickness) : Json(nullptr)}});
  return a;
}

Json metadata_json(const std::vector<std::pair<std::string, std::string>>& m) {
  Json a = Json::array();
  for (const auto& [k, v] : m) a.push_back(Json::array({k, v}));
  return a;
}

Json frame_json(const std::optional<mdt::SpaceFrame>& f) {
  if (!f) return nullptr;
  Json dirs = Json::array();
  for (const auto& d : f->directions) dirs.push_back(d.empty() ? Json(nullptr) : Json(d));
  return Json{{"name", f->space.empty() ? Json(nullptr) : Json(f->space)},
              {"dimension", f->dimension},
              {"origin", f->origin.empty() ? Json(nullptr) : Json(f->origin)},
              {"directions", dirs},
              {"measurement_frame", f->measurement_frame.empty() ? Json(nullptr) : Json(f->measurement_frame)},
              {"units", f->units.empty() ? Json(nullptr) : Json(f->units)}};
}

int info_volume(const InfoArgs& a) {
  auto vol = load_volume(a.file, a.raw, /*allow_mdt=*/true);
  if (!vol) return fail(a.file, vol.status());
  const mdt::Volume& v = vol.value();
  if (a.pages) note(1, "note: --pages: " + a.file + " is a volume, not an .mdt file: it has no pages to list");
  const mdt::VolumeStats st = mdt::compute_stats(v);
  // NaN or Inf samples make the statistics NaN: say how many and where the first is (compress
  // refuses such a volume with the same words).
  uint64_t non_finite = 0;
  if (v.type() == mdt::SampleType::f32 || v.type() == mdt::SampleType::f64)
    for (uint64_t i = 0; i < v.sample_count(); ++i) non_finite += !std::isfinite(v.get(i));
  const mdt::Status first_bad = mdt::check_finite(v);
  if (a.json) {
    print_json({{"file", a.file},
                {"kind", "volume"},
                {"rank", v.rank()},
                {"dims", v.dims()},
                {"spacing", v.spacing()},
                {"space", frame_json(v.frame())},
                {"metadata", metadata_json(v.metadata())},
                {"axes", axes_json(v.axes())},
                {"sample_info", sample_info_json(v.sample_info())},
                {"type", mdt::sample_type_name(v.type())},
                {"samples", v.sample_count()},
                {"bytes", v.byte_size()},
                {"min", number(st.min)},
                {"max", number(st.max)},
                {"mean", number(st.mean)},
                {"sigma", number(st.stddev)},
                {"non_finite_samples", non_finite},
                {"first_non_finite", first_bad ? Json(nullptr) : Json(first_bad.message())}});
    return kExitOk;
  }
  std::vector<std::pair<std::string, std::string>> rows{{"file", a.file},
                                                        {"kind", "volume"},
                                                        {"dims", dims_string(v.dims())},
                                                        {"spacing", spacing_text(v.spacing())}};
  add_frame_rows(v.frame(), rows);
  add_axes_rows(v.axes(), rows);
  add_sample_info_rows(v.sample_info(), rows);
  add_metadata_rows(v.metadata(), rows);
  rows.insert(rows.end(), {{"type", mdt::sample_type_name(v.type())},
                           {"samples", std::to_string(v.sample_count())},
                           {"bytes", std::to_string(v.byte_size())},
                           {"min", fmt(st.min)},
                           {"max", fmt(st.max)},
                           {"mean", fmt(st.mean)},
                           {"sigma", fmt(st.stddev)}});
  if (non_finite > 0)
    rows.emplace_back("non_finite", std::to_string(non_finite) + " samples; first: " + first_bad.message());
  print_lines(rows);
  return kExitOk;
}

int info_mdt(const InfoArgs& a) {
  auto reader = mdt::Reader::open(a.file);
  if (!reader) return fail(a.file, reader.status());
  const mdt::FileInfo& f = reader->info();
  const std::vector<mdt::PageStats> pages = reader->page_stats();

  uint64_t samples = 1;
  for (auto d : f.dims) samples *= d;
  if (f.dims.empty()) samples = 0;
  std::map<std::string, uint64_t> mix, pmix, smix;
  uint64_t record_bytes = 0, sample_bytes = 0, retained = 0;
  for (const auto& p : pages) {
    ++mix[mdt::sample_codec_name(p.codec)];
    if (p.predictive_mode == 1) ++pmix["range_coder"];
    if (p.predictive_mode == 2) ++pmix["exact"];
    if (p.predictive_mode == 3) ++pmix["rans_streams"];
    if (p.predictive_multi_axis) ++pmix["multi_axis"];
    if (p.codec == mdt::SampleCodec::scaled) ++smix[scaled_label(p)];
    record_bytes += p.record_bytes;
    sample_bytes += p.sample_bytes;
    retained += p.retained_samples;
  }
  const double bps = bits_per(f.file_bytes, samples);
  const double ratio =
      f.file_bytes ? static_cast<double>(f.input_bytes) / static_cast<double>(f.file_bytes) : 0.0;

  if (a.json) {
    Json j{
        {"file", a.file},
        {"kind", "mdt"},
        {"format_version", f.format_version},
        {"centred_tree", f.centred_tree},
        {"rank", f.rank},
        {"dims", f.dims},
        {"spacing", f.spacing},
        {"space", frame_json(f.frame)},
        {"metadata", metadata_json(f.metadata)},
        {"axes", axes_json(f.axes)},
        {"sample_info", sample_info_json(f.sample_info)},
        {"type", mdt::sample_type_name(f.type)},
        {"model", mdt::model_name(f.model)},
        {"inner_product", f.inner_product == mdt::InnerProduct::integral ? "integral" : "grid-sum"},
        {"norm", norm_name(f.norm_q)},
        {"error", number(f.error)},
        {"eps", number(f.eps)},
        {"sigma", number(f.sigma)},
        {"min", number(f.min)},
        {"max", number(f.max)},
        {"mean", number(f.mean)},
        {"importance_weighted", f.importance_weighted},
        {"bound_limited", f.bound_limited},
        {"cluster", f.cluster},
        {"root_height", f.root_height},
        {"record_height", f.record_height},
        {"page_height", f.page_height},
        {"top_nodes", f.top_nodes},
        {"pages", f.pages},
        {"file_bytes", f.file_bytes},
        {"input_bytes", f.input_bytes},
        {"ratio", number(ratio)},
        {"bits_per_sample", number(bps)},
        {"page_record_bytes", record_bytes},
        {"page_sample_bytes", sample_bytes},
        {"retained_samples", retained},
        {"codec_mix", mix},
        {"predictive_modes", pmix},
        {"scaled_integers", smix}};
    if (a.pages) {
      Json list = Json::array();
      for (const auto& p : pages)
        list.push_back({{"index", p.index},
                        {"codec", mdt::sample_codec_name(p.codec)},
                        {"record_bytes", p.record_bytes},
                        {"sample_bytes", p.sample_bytes},
                        {"retained_samples", p.retained_samples},
                        {"predictive_mode", p.predictive_mode},
                        {"predictive_multi_axis", p.predictive_multi_axis},
                        {"scaled", p.codec != mdt::SampleCodec::scaled
                                       ? Json(nullptr)
                                       : Json{{"integer_type", mdt::sample_type_name(p.scaled_type)},
                                              {"integer_codec", mdt::sample_codec_name(p.scaled_codec)},
                                              {"scale", number(p.scaled_scale)},
                                              {"divisor", number(p.scaled_divisor)},
                                              {"signed_zero", p.scaled_signed_zero}}},
                        {"bits_per_retained_sample",
                         number(bits_per(p.record_bytes + p.sample_bytes, p.retained_samples))}});
      j["page_list"] = std::move(list);
    }
    print_json(j);
    return kExitOk;
  }
  std::string mix_text, pmix_text;
  for (const auto& [name, n] : mix)
    mix_text += (mix_text.empty() ? "" : " ") + name + "=" + std::to_string(n);
  for (const auto& [name, n] : pmix)
    pmix_text += (pmix_text.empty() ? "" : " ") + name + "=" + std::to_string(n);
  std::string smix_text;
  for (const auto& [name, n] : smix)
    smix_text += (smix_text.empty() ? "" : " ") + name + "=" + std::to_string(n);
  std::vector<std::pair<std::string, std::string>> rows{{"file", a.file},
                                                        {"kind", "mdt"},
                                                        {"format_version", std::to_string(f.format_version)},
                                                        {"tree", f.centred_tree ? "centred" : "origin"},
                                                        {"dims", dims_string(f.dims)},
                                                        {"spacing", spacing_text(f.spacing)}};
  add_frame_rows(f.frame, rows);
  add_axes_rows(f.axes, rows);
  add_sample_info_rows(f.sample_info, rows);
  add_metadata_rows(f.metadata, rows);
  rows.insert(rows.end(),
      {{"type", mdt::sample_type_name(f.type)},
       {"model", mdt::model_name(f.model)},
       {"inner_product", f.inner_product == mdt::InnerProduct::integral ? "integral" : "grid-sum"},
       {"norm", norm_name(f.norm_q)},
       {"error", fmt(f.error) + " (eps " + fmt(f.eps) + " = error x sigma)" +
                     (f.bound_limited ? ", only where the encoder was not limited (--region, --max-depth)" : "") +
                     (!f.importance_weighted ? ""
                      : std::isinf(f.norm_q)
                          ? ", weighted by importance: samples of importance w are within eps / w (importance 0: no bound)"
                          // An Lq nodal error bounds no single sample: only the leaf's norm.
                          : ", weighted by importance: a leaf of importance w has its L" + fmt(f.norm_q) +
                                " error within eps / w (no bound per sample)")},
       {"stats", "min " + fmt(f.min) + " max " + fmt(f.max) + " mean " + fmt(f.mean) + " sigma " +
                     fmt(f.sigma)},
       {"importance", f.importance_weighted ? "weighted" : "off"},
       {"cluster", std::to_string(f.cluster)},
       {"heights", "root " + std::to_string(f.root_height) + " record " +
                       std::to_string(f.record_height) + " page " + std::to_string(f.page_height)},
       {"top_nodes", std::to_string(f.top_nodes)},
       {"pages", std::to_string(f.pages)},
       {"codec_mix", mix_text.empty() ? "-" : mix_text},
       {"predictive_modes", pmix_text.empty() ? "-" : pmix_text},
       {"scaled_integers", smix_text.empty() ? "-" : smix_text},
       {"file_bytes", std::to_string(f.file_bytes)},
       {"input_bytes", std::to_string(f.input_bytes)},
       {"ratio", fmt(ratio)},
       {"bits_per_sample", fmt(bps)}});
  print_lines(rows);
  if (a.pages) {
    // Codec labels: the codec name, its predictive mode and "+multi" (at most 22 characters).
    auto label = [](const auto& p) {
      std::string codec = mdt::sample_codec_name(p.codec);
      if (p.predictive_mode == 1) codec += "/rc";
      if (p.predictive_mode == 2) codec += "/exact";
      if (p.predictive_mode == 3) codec += "/rans";
      if (p.predictive_multi_axis) codec += "+multi";
      if (p.codec == mdt::SampleCodec::scaled)
        codec += std::string("/") + mdt::sample_type_name(p.scaled_type) + "/" + mdt::sample_codec_name(p.scaled_codec);
      return codec;
    };
    int width = 5;  // "codec"
    for (const auto& p : pages) width = std::max(width, static_cast<int>(label(p).size()));
    char head[200];
    std::snprintf(head, sizeof head, "%-5s %-*s %12s  %12s  %8s  %s\n", "page", width, "codec", "record_bytes",
                  "sample_bytes", "retained", "bits/retained");
    std::cout << head;
    for (const auto& p : pages) {
      char buf[200];
      const std::string codec = label(p);
      std::snprintf(buf, sizeof buf, "%-5llu %-*s %12llu  %12llu  %8llu  %s\n",
                    static_cast<unsigned long long>(p.index), width, codec.c_str(),
                    static_cast<unsigned long long>(p.record_bytes),
                    static_cast<unsigned long long>(p.sample_bytes),
                    static_cast<unsigned long long>(p.retained_samples),
                    fmt(bits_per(p.record_bytes + p.sample_bytes, p.retained_samples)).c_str());
      std::cout << buf;
    }
  }
  return kExitOk;
}

}  // namespace

Command add_info(CLI::App& app) {
  auto a = std::make_shared<InfoArgs>();
  CLI::App* c =
      app.add_subcommand("info", "Describe an .mdt file (header, sizes, codec mix) or a volume");
  c->add_option("FILE", a->file, "An .mdt file, or a volume (" + std::string(kInputVolumeNames) + ", .raw)")->required();
  add_raw_options(c, a->raw);
  c->add_flag("--pages", a->pages, "Also list every page (codec, sizes, bits per sample)");
  c->add_flag("--json", a->json, "Print one JSON object on stdout");
  return {c, [a] {
    if (auto s = check_raw_options_apply({a->file}, a->raw); !s) return fail("--dims", s, kExitUsage);
    return kind_of(a->file) == FileKind::mdt ? info_mdt(*a) : info_volume(*a);
  }};
}

}  // namespace mdtcodec
