// mdtcodec synth KIND OUT: write a synthetic volume (mdt::synthesize).
#include <cmath>
#include <memory>

#include "common.hpp"

namespace mdtcodec {
namespace {

struct SynthArgs {
  std::string kind, out;
  std::vector<uint64_t> size;
  std::string type = "f32";
  uint64_t seed = 1;
  double value = 0;
  bool gzip = false;
  CLI::Option* seed_opt = nullptr;
  CLI::Option* value_opt = nullptr;
};


int run_synth(const SynthArgs& a) {
  const auto kind = mdt::parse_synth_kind(a.kind);
  if (!kind)
    return usage_error("KIND",
                       "unknown kind '" + a.kind +
                           "' (marschner-lobb, mandelbrot, blobs, constant, noise, ramp, blobs4d, labels)");
  const auto type = mdt::parse_sample_type(a.type);
  if (!type) return usage_error("--type", "unknown sample type '" + a.type + "'");
  if (const std::string why = output_volume_problem(a.out); !why.empty()) return usage_error(a.out, why);
  if (auto s = check_output_path(a.out); !s) return fail(a.out, s);
  if (auto s = check_output_options(a.out, a.gzip); !s) return fail(a.gzip ? "--gzip" : a.out, s, kExitUsage);
  // An option the kind does not use is said, not silently dropped.
  if (given(a.seed_opt) && !mdt::synth_kind_is_seeded(*kind))
    note(1, "note: --seed: " + std::string(mdt::synth_kind_name(*kind)) +
                " has no seed (blobs, blobs4d, labels and noise have one); the volume is the same for every seed");
  if (given(a.value_opt) && *kind != mdt::SynthKind::constant)
    note(1, "note: --value: only 'constant' takes a value; " + std::string(mdt::synth_kind_name(*kind)) +
                " does not use it");
  mdt::SynthOptions opt;
  opt.dims = a.size;
  // One extent means a cube: N^3, or N^4 for the 4-D time series.
  if (opt.dims.size() == 1) opt.dims.assign(*kind == mdt::SynthKind::blobs4d ? 4 : 3, a.size[0]);
  opt.type = *type;
  opt.seed = a.seed;
  opt.value = a.value;
  if (*kind == mdt::SynthKind::constant) {
    // synthesize converts the value to the type, clamping and rounding: refuse a value the
    // type does not hold (integers exactly, floats finite) instead of writing another one.
    mdt::SynthOptions one = opt;
    one.dims.assign(1, 1);
    auto probe = mdt::synthesize(*kind, one);
    const double got = probe ? probe->get(0) : std::nan("");
    if (!std::isfinite(a.value) || !std::isfinite(got) || (!mdt::is_float(*type) && got != a.value))
      return usage_error("--value", fmt(a.value) + " is not a value of type " + mdt::sample_type_name(*type));
  }
  // Extents a volume cannot have (zero, overflowing, over the limits) are a bad --size (exit 1,
  // not 2); running out of memory for a valid one stays a failure.
  if (auto need = mdt::volume_byte_size(*type, opt.dims); !need) return fail("--size", need.status(), kExitUsage);
  auto vol = mdt::synthesize(*kind, opt);
  // Extents the kind refuses (mandelbrot takes 2 or 3, blobs4d 4) are a bad --size too.
  if (!vol && vol.code() == mdt::Error::invalid_argument) return fail("--size", vol.status(), kExitUsage);
  if (!vol) return fail(a.kind, vol.status());
  OutputOptions out;
  out.gzip = a.gzip;
  if (auto s = save_volume(vol.value(), a.out, out); !s) return fail(a.out, s);
  Summary sum;
  sum.add("kind", mdt::synth_kind_name(*kind))
      .add("out", a.out)
      .add("dims", dims_string(vol->dims()))
      .add("type", mdt::sample_type_name(vol->type()))
      .add("bytes", uint64_t{vol->byte_size()});
  if (mdt::synth_kind_is_seeded(*kind)) sum.add("seed", a.seed);
  sum.print();
  return kExitOk;
}

}  // namespace

Command add_synth(CLI::App& app) {
  auto a = std::make_shared<SynthArgs>();
  CLI::App* c = app.add_subcommand("synth", "Write a synthetic volume (" + std::string(kVolumeNames) + " or .raw)");
  c->add_option("KIND", a->kind,
                "marschner-lobb | mandelbrot | blobs | constant | noise | ramp | blobs4d | labels")
      ->required();
  c->add_option("OUT", a->out, "Output volume: .nhdr (+ .raw beside it), .nrrd, .nii, .nii.gz, .mha, .mhd (+ .raw beside it), .tif or .raw")
      ->required();
  c->add_option("--size", a->size, "Extents N[,N...]; one N means N^3 (N^4 for blobs4d)")
      ->delimiter(',')
      ->allow_extra_args(false)  // one argument: the positionals after it stay positionals
      ->check(non_negative_integer())
      ->required();
  c->add_option("--type", a->type, "Sample type: u8 i8 u16 i16 u32 i32 f32 f64")
      ->capture_default_str();
  a->seed_opt = c->add_option("--seed", a->seed, "Seed of the seeded kinds: blobs, blobs4d, labels, noise")
                    ->check(non_negative_integer())
                    ->capture_default_str();
  a->value_opt = c->add_option("--value", a->value, "constant: the value")->capture_default_str();
  c->add_flag("--gzip", a->gzip, "Compressed output: NRRD gzip encoding, MetaImage CompressedData, TIFF Deflate (for NIfTI, name it .nii.gz)");
  return {c, [a] { return run_synth(*a); }};
}

}  // namespace mdtcodec
