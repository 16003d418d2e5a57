// mdtcodec tree IN: build the full (unpruned) BON tree of a volume and print, level by level,
// the node count and the max and mean nodal error (BonTree::level_summary). For the demo and
// for looking at how error falls with depth before choosing a bound.
#include <cstdio>
#include <iostream>
#include <memory>

#include "common.hpp"

namespace mdtcodec {
namespace {

struct TreeArgs {
  std::string in;
  RawInput raw;
  std::string model = "mean";
  std::string inner_product = "grid-sum";
  std::string norm = "inf";  // compress's default (it was 2: not the tree compress builds)
  std::string importance;
  bool json = false;
  bool centred_tree = mdt::EncodeOptions{}.centred_tree;  // compress's default lattice
  // Set by CLI11: whether the user gave these (an .mdt input supplies its own otherwise).
  const CLI::Option* model_opt = nullptr;
  const CLI::Option* inner_product_opt = nullptr;
  const CLI::Option* norm_opt = nullptr;
  const CLI::Option* centred_opt = nullptr;
};

int run_tree(const TreeArgs& a) {
  if (auto s = check_raw_options_apply({a.in}, a.raw); !s) return fail("--dims", s, kExitUsage);
  auto model = parse_model_option(a.model);
  if (!model) return fail("--model", model.status(), kExitUsage);
  auto ip = parse_inner_product(a.inner_product);
  if (!ip) return fail("--inner-product", ip.status(), kExitUsage);
  auto q = parse_norm(a.norm);
  if (!q) return fail("--norm", q.status(), kExitUsage);
  // An .mdt file: the tree of its decoded samples with the file's model, inner product and
  // norm, unless the options say otherwise (it showed the default mean / L2 tree).
  // The lattice compress builds by default (centred) for a volume, the file's own for an .mdt
  // file; --centred-tree / --plain-tree choose (a volume's tree used to be the paper's, not the
  // one compress prunes).
  bool centred = a.centred_tree;
  if (kind_of(a.in) == FileKind::mdt) {
    auto r = mdt::Reader::open(a.in);
    if (!r) return fail(a.in, r.status());
    if (!given(a.model_opt)) *model = r->info().model;
    if (!given(a.inner_product_opt)) *ip = r->info().inner_product;
    if (!given(a.norm_opt)) *q = r->info().norm_q;
    if (!given(a.centred_opt)) centred = r->info().centred_tree;
  }
  std::optional<mdt::ImportanceFunction> tf;
  if (!a.importance.empty()) {
    auto loaded = mdt::ImportanceFunction::load(a.importance);
    if (!loaded) return fail(a.importance, loaded.status());
    tf = std::move(loaded.value());
  }
  auto vol = load_volume(a.in, a.raw, /*allow_mdt=*/true);
  if (!vol) return fail(a.in, vol.status());
  const mdt::Volume& v = vol.value();

  mdt::TreeOptions opt;
  opt.model = *model;
  opt.inner_product = *ip;
  opt.norm_q = *q;
  opt.importance = tf ? &*tf : nullptr;
  if (centred)
    opt.pads = mdt::BonGeometry::centred_pads(v.dims(), *model == mdt::Model::cell_linear ? mdt::Convention::cell : mdt::Convention::voxel);
  const auto t0 = std::chrono::steady_clock::now();
  mdt::Result<mdt::BonTree> built = mdt::Status();
  {
    Progress progress(v.byte_size());
    progress.stage("building the tree of " + a.in);
    built = mdt::BonTree::build(v, opt);
  }
  if (!built) return fail(a.in, built.status());
  const double secs = seconds_since(t0);
  const mdt::BonTree& t = built.value();
  const std::vector<mdt::LevelSummary> levels = t.level_summary();
  const int root = t.geometry().root_height();

  if (a.json) {
    Json lv = Json::array();
    for (const auto& l : levels)
      lv.push_back({{"depth", root - l.height},
                    {"height", l.height},
                    {"nodes", l.nodes},
                    {"max_error", number(l.max_error)},
                    {"mean_error", number(l.mean_error)},
                    {"max_weighted_error", number(l.max_weighted_error)},
                    {"mean_weighted_error", number(l.mean_weighted_error)}});
    print_json({{"input", a.in},
                {"dims", v.dims()},
                {"model", mdt::model_name(t.model())},
                {"norm", norm_name(t.norm_q())},
                {"lattice", centred ? "centred" : "plain"},
                {"nodes", t.node_count()},
                {"depth", root},
                {"root_height", root},
                {"coefficients_per_node", t.coefficients_per_node()},
                {"memory_bytes", t.memory_bytes()},
                {"seconds", secs},
                {"levels", lv}});
    return kExitOk;
  }
  std::cout << "# " << a.in << ": " << dims_string(v.dims()) << ", model "
            << mdt::model_name(t.model()) << ", L" << norm_name(t.norm_q())
            << " nodal error in data units\n"
            << Summary()
                   .add("model", mdt::model_name(t.model()))
                   .add("lattice", centred ? "centred" : "plain")
                   .add("nodes", uint64_t{t.node_count()})
                   .add("depth", root)
                   .add("coefficients_per_node", t.coefficients_per_node())
                   .add("memory_bytes", uint64_t{t.memory_bytes()})
                   .add("seconds", secs)
                   .str()
            << '\n';
  char buf[160];
  // With an importance function, also the weighted errors its pruning compares with the bound.
  const bool weighted = tf.has_value();
  std::snprintf(buf, sizeof buf, weighted ? "%5s %6s %12s %14s %14s %14s %14s\n" : "%5s %6s %12s %14s %14s\n", "depth",
                "height", "nodes", "max_error", "mean_error", "max_weighted", "mean_weighted");
  std::cout << buf;
  for (const auto& l : levels) {
    std::snprintf(buf, sizeof buf, weighted ? "%5d %6d %12llu %14s %14s %14s %14s\n" : "%5d %6d %12llu %14s %14s\n",
                  root - l.height, l.height, static_cast<unsigned long long>(l.nodes), fmt(l.max_error).c_str(),
                  fmt(l.mean_error).c_str(), fmt(l.max_weighted_error).c_str(), fmt(l.mean_weighted_error).c_str());
    std::cout << buf;
  }
  return kExitOk;
}

}  // namespace

Command add_tree(CLI::App& app) {
  auto a = std::make_shared<TreeArgs>();
  CLI::App* c = app.add_subcommand(
      "tree", "Build a volume's full BON tree and print nodes and nodal error per level");
  c->add_option("IN", a->in, "Input volume (" + std::string(kInputVolumeNames) + ", .raw) or .mdt file")->required();
  add_raw_options(c, a->raw);
  a->model_opt = c->add_option("--model", a->model, "Node model: mean | voxel-linear | cell-linear (an .mdt file: its own)")
      ->capture_default_str();
  a->inner_product_opt = c->add_option("--inner-product", a->inner_product, "Voxel models: grid-sum | integral (an .mdt file: its own)")
      ->capture_default_str();
  a->norm_opt = c->add_option("--norm", a->norm, "Nodal error norm: q >= 1 or inf (an .mdt file: its own)")->capture_default_str();
  a->centred_opt = c->add_flag("--centred-tree,!--plain-tree", a->centred_tree,
                               "The centred BON tree compress builds by default, or the paper's tree split at powers of two "
                               "from the origin (an .mdt file: its own)");
  c->add_option("--importance", a->importance, "Importance transfer function file: adds the errors weighted by node importance");
  c->add_flag("--json", a->json, "Print one JSON object on stdout");
  return {c, [a] { return run_tree(*a); }};
}

}  // namespace mdtcodec
