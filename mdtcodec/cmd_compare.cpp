// mdtcodec compare A B: error of B against A (volumes or .mdt files, decoded in full).
#include <cmath>
#include <cstring>
#include <iostream>
#include <memory>

#include "common.hpp"

namespace mdtcodec {
namespace {

struct CompareArgs {
  std::string a, b;
  RawInput raw;
  bool json = false;
};

int run_compare(const CompareArgs& args) {
  if (auto s = check_raw_options_apply({args.a, args.b}, args.raw); !s) return fail("--dims", s, kExitUsage);
  auto va = load_volume(args.a, args.raw, /*allow_mdt=*/true);
  if (!va) return fail(args.a, va.status());
  auto vb = load_volume(args.b, args.raw, /*allow_mdt=*/true);
  if (!vb) return fail(args.b, vb.status());
  const mdt::Volume& A = va.value();
  const mdt::Volume& B = vb.value();
  // Trailing axes of extent 1 hold no samples of their own (x runs fastest): a time step
  // decoded as a one-step region (128x128x128x1) is the same array as the step decoded as a
  // slice (128x128x128).
  auto core = [](std::vector<uint64_t> d) {
    while (d.size() > 1 && d.back() == 1) d.pop_back();
    return d;
  };
  if (A.dims() != B.dims() && core(A.dims()) == core(B.dims()))
    note(1, "note: dims " + dims_string(B.dims()) + " and " + dims_string(A.dims()) +
                " differ only by trailing axes of extent 1: compared as the same samples");
  else if (A.dims() != B.dims())
    return fail(args.b,
                mdt::Status(mdt::Error::invalid_argument, "dims " + dims_string(B.dims()) +
                                                              " differ from " + args.a + "'s " +
                                                              dims_string(A.dims())),
                kExitFailure);

  // Non-finite samples (compare reads any volume): equal values, infinities included, are no
  // difference; a NaN makes every error measure NaN (max_abs_error_index: the first NaN); an
  // infinite difference makes rmse and max_abs_error infinite.
  double max_abs = 0;
  uint64_t worst = 0;
  const uint64_t n = A.sample_count();
  auto diff = [&](uint64_t i) {
    const double x = A.get(i), y = B.get(i);
    return x == y ? 0.0 : y - x;
  };
  for (uint64_t i = 0; i < n; ++i) {
    const double d = diff(i);
    if (!std::isnan(max_abs) && (std::fabs(d) > max_abs || std::isnan(d))) {
      max_abs = std::fabs(d);
      worst = i;
    }
  }
  // RMS as max_abs * RMS(d / max_abs): squares of differences near 1e300 would overflow and
  // of subnormal ones vanish. A Neumaier-compensated sum stays accurate over billions of samples.
  double rmse = std::isfinite(max_abs) ? 0.0 : max_abs;
  if (std::isfinite(max_abs) && max_abs > 0) {
    double sum = 0, comp = 0;
    for (uint64_t i = 0; i < n; ++i) {
      const double r = diff(i) / max_abs;
      const double sq = r * r;
      const double t = sum + sq;
      comp += std::fabs(sum) >= sq ? (sum - t) + sq : (sq - t) + sum;
      sum = t;
    }
    rmse = max_abs * std::sqrt((sum + comp) / static_cast<double>(n));
  }
  const mdt::VolumeStats st = mdt::compute_stats(A);
  const double peak = st.max - st.min;
  const double inf = std::numeric_limits<double>::infinity();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  // Identical volumes have an infinite PSNR.
  const double psnr = std::isnan(rmse) ? nan : rmse > 0 ? 20.0 * std::log10(peak / rmse) : inf;
  // In units of sigma: NaN when a nonzero error or sigma is NaN (a NaN sample), never 0 then.
  auto in_sigma = [&](double e) {
    if (e == 0) return 0.0;
    if (std::isnan(e) || std::isnan(st.stddev)) return nan;
    if (st.stddev > 0) return e / st.stddev;
    return e > 0 ? inf : 0.0;
  };
  const double rmse_sigma = in_sigma(rmse);
  const double max_sigma = in_sigma(max_abs);

  // Identical: for one sample type, the same bytes (a -0.0 against +0.0 is no difference but
  // not identical; NaNs of the same bits are identical, though no difference is defined);
  // across types, no difference.
  const bool identical = A.type() == B.type() ? std::memcmp(A.data(), B.data(), A.byte_size()) == 0 : max_abs == 0;
  if (args.json) {
    // JSON has no infinity or NaN: a lossless match gives "psnr": "inf" and "identical": true, a
    // NaN against a number "nan" (number() spells them as strings).
    print_json({{"a", args.a},
                {"b", args.b},
                {"dims", A.dims()},
                {"samples", n},
                {"identical", identical},
                {"rmse", number(rmse)},
                {"max_abs_error", number(max_abs)},
                {"max_abs_error_index", worst},
                {"psnr", number(psnr)},
                {"peak", number(peak)},
                {"sigma", number(st.stddev)},
                {"rmse_sigma", number(rmse_sigma)},
                {"max_abs_error_sigma", number(max_sigma)}});
  } else {
    std::cout << Summary()
                     .add("rmse", rmse)
                     .add("max_abs_error", max_abs)
                     .add("psnr", psnr)
                     .add("rmse_sigma", rmse_sigma)
                     .add("max_abs_error_sigma", max_sigma)
                     .add("peak", peak)
                     .add("sigma", st.stddev)
                     .add("samples", n)
                     .str()
              << '\n';
  }
  return kExitOk;
}

}  // namespace

Command add_compare(CLI::App& app) {
  auto a = std::make_shared<CompareArgs>();
  CLI::App* c = app.add_subcommand("compare",
                                   "Error of B against A: rmse, max_abs_error, psnr (peak = max - "
                                   "min of A), also in sigma of A");
  c->add_option("A", a->a, "Reference: a volume or an .mdt file")->required();
  c->add_option("B", a->b, "Compared: a volume or an .mdt file")->required();
  add_raw_options(c, a->raw);
  c->add_flag("--json", a->json, "Print one JSON object on stdout");
  return {c, [a] { return run_compare(*a); }};
}

}  // namespace mdtcodec
