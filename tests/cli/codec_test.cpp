// The codec subcommands end to end: JSON reports parse and carry their keys, lossless round
// trips are exact, error bounds hold, key=value summaries go to stderr, inputs stay intact.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "cli_run.hpp"
#include "mdt/mdt.hpp"
#include "test_support.hpp"

using mdt_cli::run;
using nlohmann::json;

namespace {

json parse_json(const mdt_cli::Run& r) {
  EXPECT_EQ(r.status, 0) << r.err;
  json j = json::parse(r.out, nullptr, /*allow_exceptions=*/false);
  EXPECT_TRUE(j.is_object()) << "stdout is not one JSON object: " << r.out;
  return j;
}

void expect_keys(const json& j, std::initializer_list<const char*> keys) {
  for (const char* k : keys)
    EXPECT_TRUE(j.contains(k)) << "missing key " << k << " in " << j.dump();
}

TEST(CliCodec, SynthWritesAVolumeThatInfoDescribes) {
  const auto dir = mdt_test::temp_dir();
  auto r = run(dir, {"synth", "ramp", dir + "/r.nhdr", "--size", "8,4,2", "--type", "u16"});
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(r.out.empty());
  ASSERT_EQ(r.err_lines().size(), 1u) << r.err;
  EXPECT_NE(r.err.find("dims=8x4x2"), std::string::npos) << r.err;
  EXPECT_TRUE(mdt_cli::exists(dir + "/r.raw"));
  const json j = parse_json(run(dir, {"info", dir + "/r.nhdr", "--json"}));
  EXPECT_EQ(j["dims"], json({8, 4, 2}));
  EXPECT_EQ(j["type"], "u16");
  EXPECT_EQ(j["samples"], 64);
  // One extent means a cube.
  ASSERT_EQ(run(dir, {"synth", "blobs", dir + "/c.nrrd", "--size", "6", "-q"}).status, 0);
  EXPECT_EQ(parse_json(run(dir, {"info", dir + "/c.nrrd", "--json"}))["dims"], json({6, 6, 6}));
}

TEST(CliCodec, CompressJsonHasTheReportAndLeavesTheInputAlone) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir);
  const uint64_t h_hdr = mdt_cli::file_hash(vol), h_data = mdt_cli::file_hash(dir + "/vol.raw");
  const auto r = run(dir, {"compress", vol, dir + "/v.mdt", "--error", "0.01", "--json"});
  const json j = parse_json(r);
  expect_keys(j, {"input_bytes", "output_bytes", "ratio", "nodes", "max_nodal_error", "rmse",
                  "max_abs_error", "leaves", "record_nodes", "retained_samples", "pages",
                  "pages_by_codec", "record_bytes", "sigma", "eps"});
  EXPECT_EQ(j["input_bytes"], 16 * 16 * 16 * 4);
  EXPECT_GT(j["output_bytes"].get<uint64_t>(), 0u);
  EXPECT_EQ(j["output_bytes"].get<uint64_t>(), std::filesystem::file_size(dir + "/v.mdt"));
  EXPECT_EQ(mdt_cli::file_hash(vol), h_hdr);
  EXPECT_EQ(mdt_cli::file_hash(dir + "/vol.raw"), h_data);
  EXPECT_TRUE(r.err.empty()) << r.err;  // --json: the report is the output
}

TEST(CliCodec, PlainSummaryIsOneKeyValueLineOnStderr) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir);
  auto r = run(dir, {"compress", vol, dir + "/v.mdt"});
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  ASSERT_EQ(r.err_lines().size(), 1u) << r.err;
  for (const char* k : {"output_bytes=", "ratio=", "nodes=", "rmse=", "max_abs_error="})
    EXPECT_NE(r.err.find(k), std::string::npos) << k << " in " << r.err;
  EXPECT_EQ(r.err.find('\r'), std::string::npos) << "progress drawn on a non-terminal";
  r = run(dir, {"compress", "-q", vol, dir + "/w.mdt"});
  EXPECT_EQ(r.status, 0);
  EXPECT_TRUE(r.err.empty()) << r.err;
}

TEST(CliCodec, LosslessRoundTripIsExact) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "mandelbrot", "16");
  for (const char* model : {"mean", "voxel-linear", "cell-linear"}) {
    SCOPED_TRACE(model);
    const std::string mdt = dir + "/" + model + ".mdt", back = dir + "/" + model + ".nhdr";
    ASSERT_EQ(run(dir, {"compress", vol, mdt, "--model", model, "-q"}).status, 0);
    const uint64_t h_mdt = mdt_cli::file_hash(mdt);
    const json d = parse_json(run(dir, {"decompress", mdt, back, "--json"}));
    EXPECT_EQ(mdt_cli::file_hash(mdt), h_mdt);
    expect_keys(d, {"bytes_read", "pages_decoded", "dims", "output_bytes"});
    EXPECT_EQ(d["dims"], json({16, 16, 16}));
    const json c = parse_json(run(dir, {"compare", vol, back, "--json"}));
    expect_keys(c, {"rmse", "max_abs_error", "psnr", "rmse_sigma", "max_abs_error_sigma"});
    EXPECT_EQ(c["max_abs_error"], 0.0);
    EXPECT_EQ(c["rmse"], 0.0);
    EXPECT_EQ(c["psnr"], "inf");  // infinite: JSON has no number for it
    // compare also reads the .mdt directly.
    EXPECT_EQ(parse_json(run(dir, {"compare", vol, mdt, "--json"}))["max_abs_error"], 0.0);
  }
}

TEST(CliCodec, MaxErrorBoundHolds) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "marschner-lobb", "24");
  for (const char* model : {"mean", "voxel-linear", "cell-linear"}) {
    SCOPED_TRACE(model);
    const std::string mdt = dir + "/" + model + ".mdt";
    const json e = parse_json(run(dir, {"compress", vol, mdt, "--model", model, "--error", "0.05",
                                        "--norm", "inf", "--json"}));
    const json c = parse_json(run(dir, {"compare", vol, mdt, "--json"}));
    EXPECT_LE(c["max_abs_error_sigma"].get<double>(), 0.05 * (1 + 1e-6));
    EXPECT_NEAR(c["max_abs_error"].get<double>(), e["max_abs_error"].get<double>(),
                1e-6 * (1 + e["max_abs_error"].get<double>()));
    const json l =
        parse_json(run(dir, {"compress", vol, dir + "/l.mdt", "--model", model, "--json"}));
    EXPECT_LT(e["output_bytes"].get<uint64_t>(), l["output_bytes"].get<uint64_t>());
  }
}

// --effort changes only the encoder's search: every level gives a file that meets the bound,
// the JSON report names the effort, and best is never larger than balanced.
TEST(CliCodec, EffortLevelsAllMeetTheBound) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "marschner-lobb", "24");
  uint64_t bytes[3] = {};
  int i = 0;
  for (const char* effort : {"fast", "balanced", "best"}) {
    SCOPED_TRACE(effort);
    const std::string mdt = dir + "/" + effort + ".mdt";
    const json e = parse_json(run(dir, {"compress", vol, mdt, "--error", "0.05", "--page-height", "3",
                                        "--effort", effort, "--json"}));
    EXPECT_EQ(e["effort"], effort);
    bytes[i++] = e["output_bytes"].get<uint64_t>();
    const json c = parse_json(run(dir, {"compare", vol, mdt, "--json"}));
    EXPECT_LE(c["max_abs_error_sigma"].get<double>(), 0.05 * (1 + 1e-6));
  }
  EXPECT_LE(bytes[2], bytes[1]);
}

// --page-budget: the JSON report and info give the page height laid out; a budget that lets
// any height through takes finer pages than the automatic choice, and the file stays exact;
// a negative budget is a usage error.
TEST(CliCodec, PageBudgetTakesFinerPages) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "marschner-lobb", "40");
  const std::string a = dir + "/a.mdt", b = dir + "/b.mdt";
  const json ea = parse_json(run(dir, {"compress", vol, a, "--json"}));
  const json eb = parse_json(run(dir, {"compress", vol, b, "--page-budget", "1000", "--json"}));
  EXPECT_EQ(parse_json(run(dir, {"info", a, "--json"}))["page_height"], ea["page_height"]);
  EXPECT_EQ(parse_json(run(dir, {"info", b, "--json"}))["page_height"], eb["page_height"]);
  EXPECT_LT(eb["page_height"].get<int>(), ea["page_height"].get<int>());
  EXPECT_GT(eb["pages"].get<uint64_t>(), ea["pages"].get<uint64_t>());
  EXPECT_LE(eb["output_bytes"].get<double>(), 11.0 * ea["output_bytes"].get<double>());
  EXPECT_TRUE(parse_json(run(dir, {"compare", vol, b, "--json"}))["identical"].get<bool>());
  const auto bad = run(dir, {"compress", vol, dir + "/c.mdt", "--page-budget", "-5"});
  EXPECT_EQ(bad.status, 1);
  EXPECT_NE(bad.err.find("--page-budget"), std::string::npos) << bad.err;
}

// --format-version: 1 writes the version 1 layout (info says so), larger by its 32-byte page
// index entries and 16-byte sample block headers, and both decode to the input exactly; a
// version this tool does not write is a usage error naming the option.
TEST(CliCodec, FormatVersionOneIsWrittenOnRequest) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "blobs", "40");
  const std::string a = dir + "/v2.mdt", b = dir + "/v1.mdt";
  const json e2 = parse_json(run(dir, {"compress", vol, a, "--page-height", "3", "--plain-tree", "--json"}));
  const json e1 = parse_json(run(dir, {"compress", vol, b, "--page-height", "3", "--format-version", "1", "--json"}));
  EXPECT_EQ(parse_json(run(dir, {"info", a, "--json"}))["format_version"], 2);
  EXPECT_EQ(parse_json(run(dir, {"info", b, "--json"}))["format_version"], 1);
  ASSERT_EQ(e1["pages"], e2["pages"]);
  // An index entry of 7-13 bytes instead of 32, a block header of 4-8 instead of 16: at
  // least 25 bytes a page.
  EXPECT_GE(e1["output_bytes"].get<double>() - e2["output_bytes"].get<double>(), 25.0 * e2["pages"].get<double>());
  for (const std::string& f : {a, b})
    EXPECT_TRUE(parse_json(run(dir, {"compare", vol, f, "--json"}))["identical"].get<bool>()) << f;
  for (const char* v : {"0", "3"}) {
    const auto bad = run(dir, {"compress", vol, dir + "/c.mdt", "--format-version", v});
    EXPECT_EQ(bad.status, 1) << v;
    EXPECT_NE(bad.err.find("--format-version"), std::string::npos) << bad.err;
  }
}

TEST(CliCodec, CentredTreeShowsInInfoAndKeepsOctantsToTheirPages) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "blobs", "66");
  const std::string c = dir + "/c.mdt", raw = dir + "/o.raw";
  const json e = parse_json(run(dir, {"compress", vol, c, "--centred-tree", "--page-height", "5", "--json"}));
  EXPECT_TRUE(parse_json(run(dir, {"info", c, "--json"}))["centred_tree"].get<bool>());
  EXPECT_NE(run(dir, {"info", c}).out.find("centred"), std::string::npos);
  EXPECT_TRUE(parse_json(run(dir, {"compare", vol, c, "--json"}))["identical"].get<bool>());
  const json d = parse_json(run(dir, {"decompress", c, raw, "--region", "33:66,0:33,33:66", "--json"}));
  EXPECT_LE(d["bytes_read"].get<double>(), 0.3 * e["output_bytes"].get<double>());
  const std::string d2 = dir + "/d.mdt", p = dir + "/p.mdt", v1 = dir + "/v1.mdt";
  run(dir, {"compress", vol, d2, "--page-height", "5"});
  run(dir, {"compress", vol, p, "--plain-tree", "--page-height", "5"});
  run(dir, {"compress", vol, v1, "--format-version", "1"});
  EXPECT_TRUE(parse_json(run(dir, {"info", d2, "--json"}))["centred_tree"].get<bool>()) << "the default";
  EXPECT_FALSE(parse_json(run(dir, {"info", p, "--json"}))["centred_tree"].get<bool>());
  EXPECT_FALSE(parse_json(run(dir, {"info", v1, "--json"}))["centred_tree"].get<bool>());
  EXPECT_NE(run(dir, {"info", p}).out.find("origin"), std::string::npos);
  EXPECT_TRUE(parse_json(run(dir, {"compare", vol, p, "--json"}))["identical"].get<bool>());
}

TEST(CliCodec, EntropyStreamsMeetsTheBoundAndShowsInInfo) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "marschner-lobb", "24");
  const std::string mdt = dir + "/s.mdt";
  const json e = parse_json(run(dir, {"compress", vol, mdt, "--error", "0.05", "--page-height", "3",
                                      "--codec", "predictive", "--entropy", "streams", "--json"}));
  EXPECT_EQ(e["entropy"], "streams");
  const json c = parse_json(run(dir, {"compare", vol, mdt, "--json"}));
  EXPECT_LE(c["max_abs_error_sigma"].get<double>(), 0.05 * (1 + 1e-6));
  const json i = parse_json(run(dir, {"info", mdt, "--json"}));
  EXPECT_GT(i["predictive_modes"].value("rans_streams", 0), 0) << i.dump();
  EXPECT_EQ(i["predictive_modes"].value("range_coder", 0), 0) << i.dump();
}

// --codec context on a label map: every page with samples is context-coded (info and the JSON
// report say so), the decode is exact; the same labels as floats are context-coded as the
// integers they are (scaled pages, no note); a float volume of fractions falls back, says so,
// and stays exact.
TEST(CliCodec, ContextCodecOnALabelMap) {
  const auto dir = mdt_test::temp_dir();
  const std::string vol = dir + "/lab.nhdr";
  ASSERT_EQ(run(dir, {"synth", "labels", vol, "--size", "40", "--type", "u16", "-q"}).status, 0);
  const std::string mdt = dir + "/lab.mdt";
  const json e = parse_json(run(dir, {"compress", vol, mdt, "--codec", "context", "--json"}));
  EXPECT_GT(e["pages_by_codec"].value("context", 0), 0) << e.dump();
  const json i = parse_json(run(dir, {"info", mdt, "--json"}));
  EXPECT_EQ(i["codec_mix"].value("context", 0), e["pages_by_codec"].value("context", 0)) << i.dump();
  const json c = parse_json(run(dir, {"compare", vol, mdt, "--json"}));
  EXPECT_EQ(c["max_abs_error"].get<double>(), 0.0);
  // The default (auto) picks it too.
  const json a = parse_json(run(dir, {"compress", vol, dir + "/auto.mdt", "--json"}));
  EXPECT_GT(a["pages_by_codec"].value("context", 0), 0) << a.dump();
  const std::string lvol = dir + "/labf.nhdr";
  ASSERT_EQ(run(dir, {"synth", "labels", lvol, "--size", "24", "--type", "f32", "-q"}).status, 0);
  const auto lr = run(dir, {"compress", lvol, dir + "/l.mdt", "--codec", "context", "--json"});
  const json l = parse_json(lr);
  EXPECT_EQ(l["pages_by_codec"].value("scaled", 0), 1) << l.dump();
  EXPECT_EQ(parse_json(run(dir, {"info", dir + "/l.mdt", "--json"}))["scaled_integers"].value("u8 context", 0), 1);
  EXPECT_TRUE(l["notes"].empty()) << l.dump();
  EXPECT_EQ(lr.err.find("could not use it"), std::string::npos) << lr.err;
  EXPECT_EQ(parse_json(run(dir, {"compare", lvol, dir + "/l.mdt", "--json"}))["max_abs_error"].get<double>(), 0.0);
  const std::string fvol = dir + "/blobf.nhdr";
  ASSERT_EQ(run(dir, {"synth", "blobs", fvol, "--size", "24", "--type", "f32", "-q"}).status, 0);
  const auto fr = run(dir, {"compress", fvol, dir + "/f.mdt", "--codec", "context", "--json"});
  const json f = parse_json(fr);
  EXPECT_EQ(f["pages_by_codec"].value("context", 0) + f["pages_by_codec"].value("scaled", 0), 0) << f.dump();
  // ... and says so: on stderr and in the report's notes.
  EXPECT_NE(fr.err.find("note: --codec context: 8 of 8 pages could not use it"), std::string::npos) << fr.err;
  ASSERT_EQ(f["notes"].size(), 1u) << f.dump();
  EXPECT_NE(f["notes"][0].get<std::string>().find("exact integer pages"), std::string::npos) << f.dump();
  EXPECT_TRUE(e["notes"].empty()) << e.dump();
  EXPECT_EQ(parse_json(run(dir, {"compare", fvol, dir + "/f.mdt", "--json"}))["max_abs_error"].get<double>(), 0.0);
}

// Whole numbers stored as floats: the automatic choice codes them as integers (the scaled codec,
// mdt-format.md §7.6), and info names the integers' type, codec and step, per file and per page.
TEST(CliCodec, InfoShowsScaledPagesIntegers) {
  const auto dir = mdt_test::temp_dir();
  const std::string vol = dir + "/labf.nhdr";
  ASSERT_EQ(run(dir, {"synth", "labels", vol, "--size", "24", "--type", "f32", "-q"}).status, 0);
  const std::string mdt = dir + "/labf.mdt";
  const json e = parse_json(run(dir, {"compress", vol, mdt, "--json"}));
  const int scaled = e["pages_by_codec"].value("scaled", 0);
  EXPECT_GT(scaled, 0) << e.dump();
  const json i = parse_json(run(dir, {"info", mdt, "--json", "--pages"}));
  EXPECT_EQ(i["codec_mix"].value("scaled", 0), scaled) << i.dump();
  int listed = 0;
  for (const auto& [k, n] : i["scaled_integers"].items()) {
    EXPECT_EQ(k.rfind("u8 ", 0), 0u) << k;  // labels 0..12: u8 integers
    listed += n.get<int>();
  }
  EXPECT_EQ(listed, scaled) << i.dump();
  int pages = 0;
  for (const auto& p : i["page_list"]) {
    if (p["codec"] != "scaled") {
      EXPECT_TRUE(p["scaled"].is_null()) << p.dump();
      continue;
    }
    ++pages;
    EXPECT_EQ(p["scaled"]["integer_type"], "u8") << p.dump();
    EXPECT_EQ(p["scaled"]["scale"].get<double>(), 1.0) << p.dump();
    EXPECT_EQ(p["scaled"]["divisor"].get<double>(), 1.0) << p.dump();
    EXPECT_EQ(p["scaled"]["signed_zero"], false) << p.dump();  // no -0 in the volume
  }
  EXPECT_EQ(pages, scaled);
  const auto text = run(dir, {"info", mdt, "--pages"});
  EXPECT_NE(text.out.find("scaled_integers:"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("scaled/u8/"), std::string::npos) << text.out;
  EXPECT_EQ(parse_json(run(dir, {"compare", vol, mdt, "--json"}))["max_abs_error"].get<double>(), 0.0);
  // The labels times -1: every 0 becomes -0, stored by Signed_Zero (the integers -13 .. -1), and
  // decoded bit for bit.
  mdt::Volume neg = mdt::read_nrrd(vol).value();
  for (uint64_t j = 0; j < neg.sample_count(); ++j) neg.as<float>()[j] = -neg.as<float>()[j];
  const std::string nvol = dir + "/neg.nhdr", nmdt = dir + "/neg.mdt", back = dir + "/back.nhdr";
  ASSERT_TRUE(mdt::write_nrrd(neg, nvol).is_ok());
  ASSERT_EQ(run(dir, {"compress", nvol, nmdt, "-q"}).status, 0);
  int signed_pages = 0;
  const json ni = parse_json(run(dir, {"info", nmdt, "--json", "--pages"}));
  for (const auto& p : ni["page_list"])
    if (p["codec"] == "scaled") {
      EXPECT_EQ(p["scaled"]["integer_type"], "i8") << p.dump();
      signed_pages += p["scaled"]["signed_zero"].get<bool>();
    }
  EXPECT_GT(signed_pages, 0) << ni.dump();
  ASSERT_EQ(run(dir, {"decompress", nmdt, back, "-q"}).status, 0);
  const mdt::Volume b = mdt::read_nrrd(back).value();
  ASSERT_EQ(b.byte_size(), neg.byte_size());
  EXPECT_EQ(std::memcmp(b.data(), neg.data(), neg.byte_size()), 0);
}

// Heights the tree cannot have are capped by the encoder, and the tool says what it used
// instead of passing it over in silence; -q keeps stderr clean.
TEST(CliCodec, CappedHeightsAreNoted) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "blobs", "20");  // 20^3: root height 5
  const std::string out = dir + "/o.mdt";
  auto r = run(dir, {"compress", vol, out, "--page-height", "9", "--json"});
  ASSERT_EQ(r.status, 0) << r.err;
  json j = parse_json(r);
  EXPECT_EQ(j["page_height"].get<int>(), 5);
  EXPECT_NE(r.err.find("note: --page-height 9: the tree's root height is 5, so the pages are rooted at height 5"),
            std::string::npos) << r.err;
  ASSERT_EQ(j["notes"].size(), 1u) << j.dump();
  r = run(dir, {"compress", vol, out, "--page-height", "3", "--record-height", "4", "-q", "--json"});
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(r.err.empty()) << r.err;
  j = parse_json(r);
  ASSERT_EQ(j["notes"].size(), 1u) << j.dump();
  EXPECT_EQ(j["notes"][0].get<std::string>(), "--record-height 4: capped at the page height 3");
  EXPECT_EQ(parse_json(run(dir, {"info", out, "--json"}))["record_height"].get<int>(), 3);
  // The default record height is capped as documented, without a note.
  r = run(dir, {"compress", vol, out, "--page-height", "3", "--json"});
  EXPECT_TRUE(parse_json(r)["notes"].empty()) << r.out;
  EXPECT_EQ(r.err.find("note:"), std::string::npos) << r.err;
}

// synth options a kind does not use, and info --pages on a volume, are noted (they were
// silently dropped); the summary gives a seed only for the kinds that have one.
TEST(CliCodec, OptionsThatCannotActAreNoted) {
  const auto dir = mdt_test::temp_dir();
  auto r = run(dir, {"synth", "ramp", dir + "/r.nhdr", "--size", "8", "--seed", "4"});
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find("note: --seed: ramp has no seed"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("seed="), std::string::npos) << r.err;
  r = run(dir, {"synth", "noise", dir + "/n.nhdr", "--size", "8", "--seed", "4"});
  EXPECT_EQ(r.err.find("note:"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("seed=4"), std::string::npos) << r.err;
  r = run(dir, {"synth", "blobs", dir + "/b.nhdr", "--size", "8", "--value", "3"});
  EXPECT_NE(r.err.find("note: --value: only 'constant' takes a value"), std::string::npos) << r.err;
  EXPECT_TRUE(run(dir, {"synth", "ramp", dir + "/r.nhdr", "--size", "8", "--seed", "4", "-q"}).err.empty());
  r = run(dir, {"info", dir + "/r.nhdr", "--pages"});
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find("note: --pages: " + dir + "/r.nhdr is a volume, not an .mdt file"), std::string::npos) << r.err;
  EXPECT_NE(r.out.find("kind:"), std::string::npos) << r.out;
}

// -T/--threads encodes pages on worker threads; the file does not depend on the count.
TEST(CliCodec, ThreadsGiveTheSameFile) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "blobs", "40");
  uint64_t hash = 0;
  for (const char* t : {"1", "2", "0"}) {
    SCOPED_TRACE(t);
    const std::string mdt = dir + "/t" + t + ".mdt";
    const json e = parse_json(run(dir, {"compress", vol, mdt, "--error", "0.02", "--page-height", "3",
                                        "--threads", t, "--json"}));
    EXPECT_GT(e["pages"].get<uint64_t>(), 8u);
    const uint64_t h = mdt_cli::file_hash(mdt);
    ASSERT_NE(h, 0u);
    if (hash == 0) hash = h;
    EXPECT_EQ(h, hash);
  }
  const json e = parse_json(run(dir, {"compress", vol, dir + "/s.mdt", "-T", "3", "--error", "0.02",
                                      "--page-height", "3", "--json"}));
  EXPECT_GT(e["pages"].get<uint64_t>(), 8u);
  EXPECT_EQ(mdt_cli::file_hash(dir + "/s.mdt"), hash);
  // decompress -T: the same volume and the same read counts.
  const json d1 = parse_json(run(dir, {"decompress", dir + "/s.mdt", dir + "/d1.raw", "--json"}));
  const json d2 = parse_json(run(dir, {"decompress", dir + "/s.mdt", dir + "/d2.raw", "-T", "2", "--json"}));
  EXPECT_EQ(mdt_cli::file_hash(dir + "/d1.raw"), mdt_cli::file_hash(dir + "/d2.raw"));
  EXPECT_NE(mdt_cli::file_hash(dir + "/d1.raw"), 0u);
  EXPECT_EQ(d1["bytes_read"], d2["bytes_read"]);
  EXPECT_EQ(d1["pages_decoded"], d2["pages_decoded"]);
}

TEST(CliCodec, CompareUnitsAndPsnr) {
  const auto dir = mdt_test::temp_dir();
  const auto a = mdt_cli::synth_volume(dir, "blobs", "8", "a.nhdr");
  const auto b = mdt_cli::synth_volume(dir, "noise", "8", "b.nhdr");
  const json c = parse_json(run(dir, {"compare", a, b, "--json"}));
  const json ia = parse_json(run(dir, {"info", a, "--json"}));
  const double rmse = c["rmse"].get<double>(), sigma = ia["sigma"].get<double>();
  const double peak = ia["max"].get<double>() - ia["min"].get<double>();
  EXPECT_GT(rmse, 0);
  EXPECT_NEAR(c["rmse_sigma"].get<double>(), rmse / sigma, 1e-9 * rmse / sigma);
  EXPECT_NEAR(c["psnr"].get<double>(), 20 * std::log10(peak / rmse), 1e-6);
  // Plain output is one key=value line on stdout.
  const auto r = run(dir, {"compare", a, b});
  EXPECT_EQ(r.status, 0);
  EXPECT_EQ(r.out.find("rmse="), 0u) << r.out;
  // Different extents cannot be compared.
  const auto s = mdt_cli::synth_volume(dir, "blobs", "4", "s.nhdr");
  const auto bad = run(dir, {"compare", a, s});
  EXPECT_EQ(bad.status, 2);
  EXPECT_EQ(bad.err_lines().size(), 1u) << bad.err;
}

// Non-finite samples (compare reads any volume, not only what the codec wrote): a NaN makes
// every error measure NaN, in units of sigma too (it used to give rmse_sigma 0 when the
// reference held the NaN); an infinite difference is an infinite error, not NaN; equal
// infinities at the same sample are no difference.
// info of a volume with NaN or Inf samples counts them and names the first (its statistics
// are NaN); a finite volume says 0 and null.
TEST(CliCodec, InfoNamesNonFiniteSamples) {
  const auto dir = mdt_test::temp_dir();
  const float nan = std::nanf(""), inf = INFINITY;
  const std::vector<float> v{0, 1, 2, 3, 4, nan, 6, 7, 8, -inf, 10, 11};
  std::ofstream(dir + "/v.raw", std::ios::binary)
      .write(reinterpret_cast<const char*>(v.data()), static_cast<std::streamsize>(v.size() * 4));
  const std::vector<std::string> base{"info", dir + "/v.raw", "--dims", "3,2,2", "--type", "f32"};
  auto args = base;
  args.push_back("--json");
  const json j = parse_json(run(dir, args));
  EXPECT_EQ(j["non_finite_samples"], 2);
  EXPECT_EQ(j["first_non_finite"], "sample 5 at (2, 1, 0) is NaN");
  const auto t = run(dir, base);
  EXPECT_EQ(t.status, 0) << t.err;
  EXPECT_NE(t.out.find("2 samples; first: sample 5 at (2, 1, 0) is NaN"), std::string::npos) << t.out;
  const json f = parse_json(run(dir, {"info", mdt_cli::synth_volume(dir, "blobs", "6"), "--json"}));
  EXPECT_EQ(f["non_finite_samples"], 0);
  EXPECT_TRUE(f["first_non_finite"].is_null());
}

TEST(CliCodec, CompareWithNonFiniteSamples) {
  const auto dir = mdt_test::temp_dir();
  auto write_f32 = [&](const std::string& name, std::vector<float> v) {
    std::ofstream(dir + "/" + name, std::ios::binary)
        .write(reinterpret_cast<const char*>(v.data()), static_cast<std::streamsize>(v.size() * 4));
    return dir + "/" + name;
  };
  const float nan = std::nanf(""), inf = INFINITY;
  const auto fin = write_f32("fin.raw", {1, 2, 3, 4});
  const auto has_nan = write_f32("nan.raw", {1, 2, nan, 4});
  const auto has_inf = write_f32("inf.raw", {1, 2, 3, inf});
  const auto has_inf2 = write_f32("inf2.raw", {1, 2, 3, inf});
  auto cmp = [&](const std::string& a, const std::string& b, bool as_json) {
    std::vector<std::string> args{"compare", a, b, "--dims", "2,2", "--type", "f32"};
    if (as_json) args.push_back("--json");
    return run(dir, args);
  };
  for (const auto& [a, b] : {std::pair{fin, has_nan}, std::pair{has_nan, fin}, std::pair{has_nan, has_nan}}) {
    const json c = parse_json(cmp(a, b, true));
    // The same bytes are identical, NaNs included (their difference is still undefined).
    EXPECT_EQ(c["identical"].get<bool>(), a == b) << a << " " << b;
    for (const char* k : {"rmse", "max_abs_error", "psnr", "rmse_sigma", "max_abs_error_sigma"})
      EXPECT_EQ(c[k], "nan") << k << " of " << a << " against " << b << ": " << c.dump();
    const auto t = cmp(a, b, false);
    EXPECT_NE(t.out.find("rmse=nan max_abs_error=nan psnr=nan rmse_sigma=nan max_abs_error_sigma=nan"),
              std::string::npos) << t.out;
  }
  // An infinite difference: rmse and max_abs_error are inf.
  for (const auto& [a, b] : {std::pair{fin, has_inf}, std::pair{has_inf, fin}}) {
    const auto t = cmp(a, b, false);
    EXPECT_EQ(t.out.find("rmse=inf max_abs_error=inf"), 0u) << a << " " << b << ": " << t.out;
    // ... and JSON tells them from NaN (it printed null for all three).
    const json c = parse_json(cmp(a, b, true));
    EXPECT_EQ(c["rmse"], "inf") << c.dump();
    EXPECT_EQ(c["max_abs_error"], "inf") << c.dump();
  }
  const json same = parse_json(cmp(has_inf, has_inf2, true));
  EXPECT_TRUE(same["identical"].get<bool>()) << same.dump();
  EXPECT_EQ(same["rmse"], 0.0) << same.dump();
  EXPECT_EQ(same["max_abs_error"], 0.0) << same.dump();
  EXPECT_EQ(same["rmse_sigma"], 0.0) << same.dump();
  // A negative zero against +0: no difference, but not identical (the bytes differ).
  const auto pz = write_f32("pz.raw", {1, 0.0f, 3, 4}), nz = write_f32("nz.raw", {1, -0.0f, 3, 4});
  const json zero = parse_json(cmp(pz, nz, true));
  EXPECT_EQ(zero["max_abs_error"], 0.0) << zero.dump();
  EXPECT_FALSE(zero["identical"].get<bool>()) << zero.dump();
  EXPECT_TRUE(parse_json(cmp(nz, nz, true))["identical"].get<bool>());
}

// Text from files need not be UTF-8 (a Latin-1 NRRD content line, a NIfTI descrip): --json
// prints such bytes as U+FFFD instead of aborting on nlohmann's exception (exit 134); text
// output escapes C1 controls (U+009B is CSI) and turns U+2028 into a space.
TEST(CliCodec, JsonAndTextOfNonUtf8AndC1Text) {
  const auto dir = mdt_test::temp_dir();
  std::ofstream(dir + "/d8.raw", std::ios::binary).write("\0\1\2\3\4\5\6\7", 8);
  mdt_cli::write_text(dir + "/lat.nhdr",
                      "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n"
                      "content: Gr\xf6\xdf" "e \xc2\x9b" "31m X\xe2\x80\xa8Y \x9b" "2J \xe2\x82\xac\ndata file: d8.raw\n");
  const std::string mdt = dir + "/lat.mdt";
  const json c = parse_json(run(dir, {"compress", dir + "/lat.nhdr", mdt, "--json"}));
  EXPECT_EQ(c["output_bytes"].get<uint64_t>(), std::filesystem::file_size(mdt));
  for (const std::string& f : {dir + "/lat.nhdr", mdt}) {
    const json j = parse_json(run(dir, {"info", f, "--json"}));
    EXPECT_EQ(j["sample_info"]["content"].get<std::string>().find("Gr\xef\xbf\xbd\xef\xbf\xbd" "e"), 0u)
        << j.dump(-1, ' ', false, json::error_handler_t::replace);
  }
  // A file name that is not UTF-8 (Latin-1 "n\xe9.mdt").
  const std::string latin = dir + "/n\xe9.mdt";
  const json n = parse_json(run(dir, {"compress", dir + "/lat.nhdr", latin, "--json"}));
  EXPECT_NE(n["output"].get<std::string>().find("n\xef\xbf\xbd.mdt"), std::string::npos);
  EXPECT_TRUE(mdt_cli::exists(latin));
  for (const char* cmd : {"check", "tree"})
    EXPECT_EQ(run(dir, {cmd, mdt, "--json"}).status, 0) << cmd;
  const auto t = run(dir, {"info", mdt});
  EXPECT_EQ(t.status, 0) << t.err;
  EXPECT_NE(t.out.find("\\xc2\\x9b31m X Y"), std::string::npos) << t.out;
  EXPECT_EQ(t.out.find("\xc2\x9b"), std::string::npos);
  // Bytes that are not UTF-8 are escaped too: a lone 0x9B is CSI to a terminal in 8-bit mode,
  // and Latin-1 letters are not text a UTF-8 terminal reads; well-formed UTF-8 (the euro sign)
  // is kept.
  EXPECT_NE(t.out.find("Gr\\xf6\\xdfe"), std::string::npos) << t.out;
  EXPECT_NE(t.out.find("Y \\x9b2J \xe2\x82\xac"), std::string::npos) << t.out;
  for (char ch : t.out) EXPECT_NE(static_cast<unsigned char>(ch), 0x9bu);
  // An .mdt file is known by its magic whatever its name.
  std::filesystem::copy_file(mdt, dir + "/copy.dat");
  const auto i = run(dir, {"info", dir + "/copy.dat"});
  EXPECT_EQ(i.status, 0) << i.err;
  EXPECT_NE(i.out.find("kind:             mdt"), std::string::npos) << i.out;
}

// compare's RMS stays finite and nonzero at the ends of the f64 range: squares of differences
// near 1e300 overflowed (rmse=inf, psnr=-inf) and of subnormal ones vanished (rmse=0 beside
// "identical": false).
TEST(CliCodec, CompareAtTheEndsOfTheDoubleRange) {
  const auto dir = mdt_test::temp_dir();
  auto write_f64 = [&](const std::string& name, std::vector<double> v) {
    std::ofstream(dir + "/" + name, std::ios::binary)
        .write(reinterpret_cast<const char*>(v.data()), static_cast<std::streamsize>(v.size() * 8));
    return dir + "/" + name;
  };
  struct Case { std::vector<double> a, b; long double rmse; };
  const double tiny = 4.9406564584124654e-324;  // the least subnormal
  const std::vector<Case> cases{
      {{1e300, -1e300, 3e300, 0}, {2e300, -1e300, 1e300, 0}, std::sqrt((1e300L * 1e300L + 4e600L) / 4)},
      {{0, 3 * tiny, 0, 0}, {tiny, 0, 0, 0}, std::sqrt((1.0L + 9.0L) / 4) * tiny},
  };
  for (const Case& k : cases) {
    const auto a = write_f64("a.raw", k.a), b = write_f64("b.raw", k.b);
    const json c = parse_json(run(dir, {"compare", a, b, "--dims", "2,2", "--type", "f64", "--json"}));
    ASSERT_TRUE(c["rmse"].is_number()) << c.dump();
    EXPECT_NEAR(c["rmse"].get<double>() / static_cast<double>(k.rmse), 1.0, 1e-12) << c.dump();
    EXPECT_TRUE(c["psnr"].is_number()) << c.dump();
    EXPECT_FALSE(c["identical"].get<bool>());
  }
}

TEST(CliCodec, InfoJsonOfAnMdtFile) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "marschner-lobb", "20");
  ASSERT_EQ(run(dir, {"compress", vol, dir + "/v.mdt", "--model", "voxel-linear", "--error", "0.01",
                      "-q"})
                .status,
            0);
  const json j = parse_json(run(dir, {"info", dir + "/v.mdt", "--json", "--pages"}));
  expect_keys(j, {"format_version", "dims", "type", "model", "error", "sigma", "pages",
                  "file_bytes", "input_bytes", "bits_per_sample", "codec_mix", "page_list"});
  EXPECT_EQ(j["dims"], json({20, 20, 20}));
  EXPECT_EQ(j["model"], "voxel-linear");
  EXPECT_EQ(j["file_bytes"].get<uint64_t>(), std::filesystem::file_size(dir + "/v.mdt"));
  EXPECT_EQ(j["page_list"].size(), j["pages"].get<uint64_t>());
  uint64_t pages = 0;
  for (const auto& [codec, n] : j["codec_mix"].items()) pages += n.get<uint64_t>();
  EXPECT_EQ(pages, j["pages"].get<uint64_t>());
  // Every predictive page names its payload mode, and the modes add up to the predictive pages.
  uint64_t modes = 0;
  for (const auto& [mode, n] : j["predictive_modes"].items()) modes += n.get<uint64_t>();
  EXPECT_EQ(modes, j["codec_mix"].value("predictive", uint64_t{0}));
  for (const auto& p : j["page_list"]) {
    if (p["codec"] == "predictive") {
      const int m = p["predictive_mode"].get<int>();
      EXPECT_TRUE(m == 1 || m == 2 || m == 3) << m;
    }
    EXPECT_GT(p["bits_per_retained_sample"].get<double>(), 0.0);
  }
  const auto plain = run(dir, {"info", dir + "/v.mdt"});
  EXPECT_EQ(plain.status, 0);
  EXPECT_NE(plain.out.find("bits_per_sample:"), std::string::npos) << plain.out;
}

// `info --pages` is a table: every row's columns end where the header's do, whatever the
// codec labels (the longest, such as "predictive/rc+multi", once pushed the numbers right).
TEST(CliCodec, InfoPagesIsAnAlignedTable) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "marschner-lobb", "40");
  ASSERT_EQ(run(dir, {"compress", vol, dir + "/v.mdt", "--error", "0.01", "--page-height", "4", "--codec",
                      "predictive", "-q"})
                .status,
            0);
  const auto t = run(dir, {"info", dir + "/v.mdt", "--pages"});
  ASSERT_EQ(t.status, 0) << t.err;
  std::vector<std::string> lines;
  std::istringstream in(t.out);
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  std::size_t head = 0;
  while (head < lines.size() && lines[head].rfind("page ", 0) != 0) ++head;
  ASSERT_LT(head + 1, lines.size()) << t.out;
  // The end of each column: the last character before a run of spaces, and the line's end.
  auto ends = [](const std::string& l) {
    std::vector<std::size_t> e;
    for (std::size_t i = 0; i + 1 < l.size(); ++i)
      if (l[i] != ' ' && l[i + 1] == ' ') e.push_back(i);
    return e;
  };
  const auto h = ends(lines[head]);
  ASSERT_EQ(h.size(), 5u) << lines[head];
  std::size_t rows = 0;
  for (std::size_t i = head + 1; i < lines.size(); ++i, ++rows) {
    const auto e = ends(lines[i]);
    ASSERT_EQ(e.size(), 5u) << lines[i];
    // Numbers are right-aligned under their headers (record_bytes, sample_bytes, retained).
    for (std::size_t c = 2; c < 5; ++c) EXPECT_EQ(e[c], h[c]) << "column " << c << ":\n" << lines[head] << "\n" << lines[i];
    // The codec column is left-aligned: the record_bytes column starts after it in every row.
    EXPECT_LT(e[1], h[2] - std::string("record_bytes").size() + 1) << lines[i];
  }
  EXPECT_GT(rows, 1u) << t.out;
}

// NIfTI and MetaImage volumes go through every command like NRRD ones: a .nii.gz in, the
// same samples out as .mha, .mhd and .nii, compared exactly by `compare`.
TEST(CliCodec, NiftiAndMetaImageInAndOut) {
  const auto dir = mdt_test::temp_dir();
  ASSERT_EQ(run(dir, {"synth", "blobs", dir + "/v.nii.gz", "--size", "18", "--type", "i16", "-q"}).status, 0);
  const json info = parse_json(run(dir, {"info", dir + "/v.nii.gz", "--json"}));
  EXPECT_EQ(info["dims"], json({18, 18, 18}));
  EXPECT_EQ(info["type"], "i16");
  ASSERT_EQ(run(dir, {"compress", dir + "/v.nii.gz", dir + "/v.mdt", "-q"}).status, 0);
  for (const char* out : {"o.mha", "o.mhd", "o.nii", "o2.nii.gz"}) {
    ASSERT_EQ(run(dir, {"decompress", dir + "/v.mdt", dir + "/" + out, "-q"}).status, 0) << out;
    const json c = parse_json(run(dir, {"compare", dir + "/v.nii.gz", dir + "/" + out, "--json"}));
    EXPECT_TRUE(c["identical"].get<bool>()) << out << ": " << c.dump();
  }
  EXPECT_TRUE(std::filesystem::exists(dir + "/o.raw"));  // the .mhd's data file
  ASSERT_EQ(run(dir, {"decompress", dir + "/v.mdt", dir + "/z.mhd", "--gzip", "-q"}).status, 0);
  EXPECT_TRUE(std::filesystem::exists(dir + "/z.zraw"));
  // Options an output would ignore, and outputs we do not write: usage errors, nothing written.
  for (const auto& [args, text] : std::vector<std::pair<std::vector<std::string>, std::string>>{
           {{"decompress", dir + "/v.mdt", dir + "/g.nii", "--gzip"}, "write .nii.gz"},
           {{"decompress", dir + "/v.mdt", dir + "/g.hdr"}, "single file"},
           {{"synth", "blobs", dir + "/g.nii.gz", "--size", "4", "--gzip"}, "gzipped already"}}) {
    const auto r = run(dir, args);
    EXPECT_EQ(r.status, 1) << r.err;
    ASSERT_EQ(r.err_lines().size(), 1u) << r.err;
    EXPECT_NE(r.err.find(text), std::string::npos) << r.err;
  }
  EXPECT_FALSE(std::filesystem::exists(dir + "/g.nii"));
  EXPECT_FALSE(std::filesystem::exists(dir + "/g.hdr"));
  // A .mhd with its data file is an input like any other.
  ASSERT_EQ(run(dir, {"compress", dir + "/o.mhd", dir + "/o.mdt", "-q"}).status, 0);
  const json c = parse_json(run(dir, {"compare", dir + "/o.mdt", dir + "/v.nii.gz", "--json"}));
  EXPECT_TRUE(c["identical"].get<bool>()) << c.dump();
}

// A TIFF stack through the tools: a 4-D series in (an ImageJ hyperstack), Deflate out with
// --gzip, the same samples both ways.
TEST(CliCodec, TiffStacksInAndOut) {
  const auto dir = mdt_test::temp_dir();
  ASSERT_EQ(run(dir, {"synth", "blobs4d", dir + "/s.tif", "--size", "12,10,6,3", "-q"}).status, 0);
  const json info = parse_json(run(dir, {"info", dir + "/s.tif", "--json"}));
  EXPECT_EQ(info["dims"], json({12, 10, 6, 3}));
  ASSERT_EQ(run(dir, {"compress", dir + "/s.tif", dir + "/s.mdt", "-q"}).status, 0);
  ASSERT_EQ(run(dir, {"decompress", dir + "/s.mdt", dir + "/o.tif", "--gzip", "-q"}).status, 0);
  const json c = parse_json(run(dir, {"compare", dir + "/s.tif", dir + "/o.tif", "--json"}));
  EXPECT_TRUE(c["identical"].get<bool>()) << c.dump();
  // One time step as a 3-D stack.
  ASSERT_EQ(run(dir, {"decompress", dir + "/s.mdt", dir + "/t1.tif", "--slice", "t=1", "-q"}).status, 0);
  const json t1 = parse_json(run(dir, {"info", dir + "/t1.tif", "--json"}));
  EXPECT_EQ(t1["dims"], json({12, 10, 6}));
  // A 1-D volume (a row: three axes fixed) has no TIFF form: a one-line failure, nothing written.
  const auto row = run(dir, {"decompress", dir + "/s.mdt", dir + "/row.tif", "--slice", "t=1", "--slice", "z=2",
                             "--slice", "y=3"});
  EXPECT_EQ(row.status, 2) << row.err;
  ASSERT_EQ(row.err_lines().size(), 1u) << row.err;
  EXPECT_NE(row.err.find("2 to 4 axes"), std::string::npos) << row.err;
  EXPECT_FALSE(std::filesystem::exists(dir + "/row.tif"));
}

TEST(CliCodec, DecompressRegionAndSlice) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "blobs", "12");
  ASSERT_EQ(run(dir, {"compress", vol, dir + "/v.mdt", "-q"}).status, 0);
  json d = parse_json(run(
      dir, {"decompress", dir + "/v.mdt", dir + "/r.nhdr", "--region", "2:6,0:12,4:5", "--json"}));
  EXPECT_EQ(d["dims"], json({4, 12, 1}));
  d = parse_json(
      run(dir, {"decompress", dir + "/v.mdt", dir + "/s.raw", "--slice", "z=3", "--json"}));
  EXPECT_EQ(d["dims"], json({12, 12}));
  EXPECT_EQ(std::filesystem::file_size(dir + "/s.raw"), 12u * 12u * 4u);
  // The same z step as a one-step region (12x12x1) and as a slice (12x12) compare as the same
  // samples, with a note (compare refused them: "dims differ").
  ASSERT_EQ(run(dir, {"decompress", dir + "/v.mdt", dir + "/z.nhdr", "--region", "0:12,0:12,3:4", "-q"}).status, 0);
  ASSERT_EQ(run(dir, {"decompress", dir + "/v.mdt", dir + "/zs.nhdr", "--slice", "z=3", "-q"}).status, 0);
  const auto same = run(dir, {"compare", dir + "/zs.nhdr", dir + "/z.nhdr", "--json"});
  ASSERT_EQ(same.status, 0) << same.err;
  EXPECT_TRUE(parse_json(same)["identical"].get<bool>());
  EXPECT_NE(same.err.find("differ only by trailing axes of extent 1"), std::string::npos) << same.err;
  EXPECT_EQ(run(dir, {"compare", dir + "/zs.nhdr", dir + "/r.nhdr"}).status, 2);  // 12x12 against 4x12x1
  const auto bad = run(dir, {"decompress", dir + "/v.mdt", dir + "/t.nhdr", "--slice", "z=12"});
  EXPECT_EQ(bad.status, 1);
  EXPECT_EQ(bad.err_lines().size(), 1u) << bad.err;
  EXPECT_NE(bad.err.find("--slice"), std::string::npos) << bad.err;
  // A region outside the volume is a usage error naming --region and the axis, for both tools.
  for (const auto& args : {std::vector<std::string>{"decompress", dir + "/v.mdt", dir + "/u.nhdr", "--region", "0:4,0:13"},
                           std::vector<std::string>{"compress", vol, dir + "/u.mdt", "--region", "0:4,0:4,5:40"}}) {
    const auto out = run(dir, args);
    EXPECT_EQ(out.status, 1) << out.err;
    EXPECT_EQ(out.err_lines().size(), 1u) << out.err;
    EXPECT_NE(out.err.find("--region"), std::string::npos) << out.err;
    EXPECT_NE(out.err.find("exceeds the extent 12"), std::string::npos) << out.err;
  }
  EXPECT_FALSE(std::filesystem::exists(dir + "/u.nhdr"));
  EXPECT_FALSE(std::filesystem::exists(dir + "/u.mdt"));
}

// A slice must say one thing: the same axis fixed twice, or fixed outside the --region range
// of that axis, is a usage error naming --slice (both used to decode silently: the last
// index won, and the slice replaced the region's range). mdtrender refuses the first too.
TEST(CliCodec, DecompressSliceConflictsAreUsageErrors) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "blobs", "8");
  ASSERT_EQ(run(dir, {"compress", vol, dir + "/v.mdt", "-q"}).status, 0);
  const std::string out = dir + "/o.nhdr";
  for (const auto& extra : {std::vector<std::string>{"--slice", "z=4", "--slice", "z=3"},
                            std::vector<std::string>{"--slice", "z=4", "--slice", "2=4"},
                            std::vector<std::string>{"--slice", "z=1", "--region", "0:8,0:8,2:3"},
                            std::vector<std::string>{"--slice", "x=7", "--region", "0:7"}}) {
    std::vector<std::string> args{"decompress", dir + "/v.mdt", out};
    args.insert(args.end(), extra.begin(), extra.end());
    const auto r = run(dir, args);
    EXPECT_EQ(r.status, 1) << extra[1] << " " << extra[3] << ": " << r.err;
    ASSERT_EQ(r.err_lines().size(), 1u) << r.err;
    EXPECT_EQ(r.err.rfind("mdtcodec: --slice: invalid_argument: ", 0), 0u) << r.err;
    EXPECT_FALSE(mdt_cli::exists(out));
  }
  // A slice inside the region's range of its axis is fine: the region's other axes apply.
  const json d = parse_json(run(dir, {"decompress", dir + "/v.mdt", out, "--slice", "z=2", "--region",
                                      "1:3,0:8,2:3", "--json"}));
  EXPECT_EQ(d["dims"], json({2, 8}));
}

// A 3D Slicer style header (space, space directions, space origin, no spacings): the placement
// survives compress and decompress, a region's origin moves to its first sample, and info shows it.
TEST(CliCodec, SpaceFieldsKeyValuesAndAxesSurviveCompressAndDecompress) {
  const auto dir = mdt_test::temp_dir();
  ASSERT_EQ(run(dir, {"synth", "blobs", dir + "/b.raw", "--size", "12,10,8", "--type", "i16", "-q"}).status, 0);
  {
    std::ofstream h(dir + "/lps.nhdr");
    h << "NRRD0004\ntype: short\ndimension: 3\nspace: left-posterior-superior\nsizes: 12 10 8\n"
         "space directions: (0.75,0,0) (0,0.75,0) (0,0,2.5)\nkinds: domain domain space\nunits: \"mm\" \"mm\" \"mm\"\n"
         "endian: little\nencoding: raw\nspace origin: (-90,-120.5,40)\nmodality:=CT\ndata file: b.raw\n";
  }
  ASSERT_EQ(run(dir, {"compress", dir + "/lps.nhdr", dir + "/v.mdt", "-q"}).status, 0);
  const json i = parse_json(run(dir, {"info", dir + "/v.mdt", "--json"}));
  EXPECT_EQ(i["spacing"], json({0.75, 0.75, 2.5}));
  EXPECT_EQ(i["space"]["name"], "left-posterior-superior");
  EXPECT_EQ(i["space"]["origin"], json({-90, -120.5, 40}));
  ASSERT_EQ(run(dir, {"decompress", dir + "/v.mdt", dir + "/out.nhdr", "-q"}).status, 0);
  const json o = parse_json(run(dir, {"info", dir + "/out.nhdr", "--json"}));
  EXPECT_EQ(o["space"], i["space"]);
  EXPECT_EQ(i["metadata"], json::parse(R"([["modality", "CT"]])"));
  EXPECT_EQ(o["metadata"], i["metadata"]);
  EXPECT_EQ(i["axes"][2]["kind"], "space");
  EXPECT_EQ(i["axes"][1]["unit"], "mm");
  EXPECT_EQ(o["axes"], i["axes"]);
  EXPECT_EQ(o["spacing"], i["spacing"]);
  ASSERT_EQ(run(dir, {"decompress", dir + "/v.mdt", dir + "/reg.nhdr", "--region", "4:12,0:10,2:8", "-q"}).status, 0);
  const json r = parse_json(run(dir, {"info", dir + "/reg.nhdr", "--json"}));
  EXPECT_EQ(r["space"]["origin"], json({-87, -120.5, 45}));  // + 4 x 0.75, + 2 x 2.5
  const auto text = run(dir, {"info", dir + "/v.mdt"});
  EXPECT_NE(text.out.find("space_directions: (0.75,0,0) (0,0.75,0) (0,0,2.5)"), std::string::npos) << text.out;
}

TEST(CliCodec, RawInputWithDimsAndType) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "ramp", "8");
  const auto r = run(dir, {"compress", dir + "/vol.raw", dir + "/v.mdt", "--dims", "8,8,8",
                           "--type", "f32", "--json"});
  const json j = parse_json(r);
  EXPECT_EQ(j["input_bytes"], 8 * 8 * 8 * 4);
  EXPECT_EQ(parse_json(run(dir, {"compare", vol, dir + "/v.mdt", "--json"}))["max_abs_error"], 0.0);
}

TEST(CliCodec, ReportHasARowPerModelErrorAndCodec) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "marschner-lobb", "12");
  const json j = parse_json(run(dir, {"report", vol, "--json"}));
  ASSERT_TRUE(j["rows"].is_array());
  EXPECT_EQ(j["rows"].size(), 3u * 3u * 2u);
  for (const auto& row : j["rows"]) {
    expect_keys(row,
                {"model", "error", "codec", "paper_nodes", "paper_retained_samples", "node_bytes",
                 "paper_fraction", "file_bytes", "file_fraction", "rmse", "max_abs_error"});
    EXPECT_EQ(row["node_bytes"], row["model"] == "mean" ? 16 : 44);
    EXPECT_GT(row["paper_fraction"].get<double>(), 0);
  }
  const auto plain =
      run(dir, {"report", vol, "--models", "mean", "--errors", "0,0.05", "--codec", "auto"});
  EXPECT_EQ(plain.status, 0) << plain.err;
  EXPECT_NE(plain.out.find("paper%"), std::string::npos) << plain.out;
}

// The paper's accounting counts the pruned tree's leaves as pruned: on a smooth volume a 5 %
// RMS bound prunes, so fewer samples are retained than at 1 % and at 0 (it had said no pruning
// at all at 5 %: its encode kept pages coded without their leaves, which win on smooth data).
TEST(CliCodec, ReportPaperAccountingIsOfThePrunedTree) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "marschner-lobb", "32");
  const json j = parse_json(run(dir, {"report", vol, "--models", "mean", "--errors", "0,0.01,0.05", "--codec", "plain", "--json"}));
  const uint64_t n = j["samples"].get<uint64_t>();
  ASSERT_EQ(j["rows"].size(), 3u) << j.dump();
  std::vector<uint64_t> kept;
  for (const auto& row : j["rows"]) kept.push_back(row["paper_retained_samples"].get<uint64_t>());
  EXPECT_EQ(kept[0], n);
  EXPECT_LE(kept[1], kept[0]);
  EXPECT_LT(kept[2], kept[1]) << j.dump();
}

// The cell model's clusters share their boundary samples, so the encoder stores more samples
// than the volume has where nothing prunes; the paper's accounting then takes the entire data
// (section 8.1: "whichever is smaller"). Lossless noise prunes nothing: every model retains
// exactly the sample count, and a 1x1x5 column (two clusters sharing a sample) too.
TEST(CliCodec, ReportRetainsAtMostTheWholeData) {
  const auto dir = mdt_test::temp_dir();
  for (const std::string size : {"37,21,9", "1,1,5"}) {
    SCOPED_TRACE(size);
    const auto vol = dir + "/noise.nhdr";
    auto r = run(dir, {"synth", "noise", vol, "--size", size, "-q"});
    ASSERT_EQ(r.status, 0) << r.err;
    const json j = parse_json(run(dir, {"report", vol, "--errors", "0,0.5", "--codec", "plain", "--json"}));
    const uint64_t n = j["samples"].get<uint64_t>();
    for (const auto& row : j["rows"]) {
      SCOPED_TRACE(row.dump());
      EXPECT_LE(row["paper_retained_samples"].get<uint64_t>(), n);
      if (row["error"] == 0) EXPECT_EQ(row["paper_retained_samples"].get<uint64_t>(), n);
    }
  }
}

TEST(CliCodec, TreeLevelSummary) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "mandelbrot", "16");
  for (const char* model : {"mean", "voxel-linear", "cell-linear"}) {
    SCOPED_TRACE(model);
    const json j = parse_json(run(dir, {"tree", vol, "--model", model, "--json"}));
    expect_keys(j, {"nodes", "depth", "memory_bytes", "levels"});
    ASSERT_FALSE(j["levels"].empty());
    uint64_t nodes = 0;
    for (const auto& l : j["levels"]) {
      expect_keys(l, {"height", "nodes", "max_error", "mean_error"});
      nodes += l["nodes"].get<uint64_t>();
      EXPECT_LE(l["mean_error"].get<double>(), l["max_error"].get<double>() * (1 + 1e-9) + 1e-12);
    }
    EXPECT_EQ(nodes, j["nodes"].get<uint64_t>());
    EXPECT_EQ(j["levels"][0]["nodes"], 1);  // the root
  }
}

// tree of an .mdt file describes the file's tree: its model, norm and lattice (it built the
// default mean L2 tree of the plain lattice), so its node count is the file's unpruned count.
// --importance adds the weighted errors (it changed nothing before): 0 where the weights are.
TEST(CliCodec, TreeOfAFileAndWithImportance) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "blobs", "24");
  const std::string mdt = dir + "/v.mdt";
  ASSERT_EQ(run(dir, {"compress", vol, mdt, "--model", "voxel-linear", "--norm", "inf", "-q"}).status, 0);
  const json f = parse_json(run(dir, {"tree", mdt, "--json"}));
  EXPECT_EQ(f["model"], "voxel-linear");
  EXPECT_EQ(f["norm"], "inf");
  const json same = parse_json(run(dir, {"tree", vol, "--model", "voxel-linear", "--norm", "inf", "--json"}));
  EXPECT_EQ(f["levels"].size(), same["levels"].size());
  EXPECT_EQ(parse_json(run(dir, {"tree", mdt, "--model", "mean", "--json"}))["model"], "mean");
  // A volume's default norm is compress's (L-infinity; it was L2).
  EXPECT_EQ(parse_json(run(dir, {"tree", vol, "--json"}))["norm"], "inf");
  // A volume's tree is the one compress builds by default (the centred lattice: its node count
  // is the file's), and --plain-tree gives the paper's; the file's lattice unless told.
  EXPECT_EQ(same["lattice"], "centred");
  EXPECT_EQ(f["lattice"], "centred");
  EXPECT_EQ(same["nodes"], f["nodes"]);
  const json paper = parse_json(run(dir, {"tree", vol, "--model", "voxel-linear", "--plain-tree", "--json"}));
  EXPECT_EQ(paper["lattice"], "plain");
  EXPECT_NE(paper["nodes"], same["nodes"]);
  const std::string pmdt = dir + "/p.mdt";
  ASSERT_EQ(run(dir, {"compress", vol, pmdt, "--model", "voxel-linear", "--plain-tree", "-q"}).status, 0);
  const json pf = parse_json(run(dir, {"tree", pmdt, "--json"}));
  EXPECT_EQ(pf["lattice"], "plain");
  EXPECT_EQ(pf["nodes"], paper["nodes"]);
  EXPECT_EQ(parse_json(run(dir, {"tree", pmdt, "--centred-tree", "--json"}))["nodes"], same["nodes"]);
  mdt_cli::write_text(dir + "/zero.tf", "0 0\n1e9 0\n");
  const json w = parse_json(run(dir, {"tree", vol, "--importance", dir + "/zero.tf", "--json"}));
  for (const auto& l : w["levels"]) {
    EXPECT_EQ(l["max_weighted_error"].get<double>(), 0.0);
    EXPECT_GE(l["max_error"].get<double>(), 0.0);
  }
  EXPECT_GT(w["levels"][0]["max_error"].get<double>(), 0.0);
  const auto text = run(dir, {"tree", vol, "--importance", dir + "/zero.tf"});
  EXPECT_NE(text.out.find("max_weighted"), std::string::npos) << text.out;
}

// decompress --error finer than the file's bound decodes at the file's bound and says so; the
// threshold kept is in --json. The file stores the threshold as requested (0.1, not
// eps / sigma = 0.10000000000000002), and info qualifies an importance-weighted bound.
TEST(CliCodec, FinerDecodeIsNotedAndThresholdIsStoredAsRequested) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "blobs", "24");
  const std::string mdt = dir + "/v.mdt";
  const json c = parse_json(run(dir, {"compress", vol, mdt, "--error", "0.1", "--json"}));
  EXPECT_EQ(c["error"].get<double>(), 0.1);
  EXPECT_EQ(parse_json(run(dir, {"info", mdt, "--json"}))["error"].get<double>(), 0.1);
  auto r = run(dir, {"decompress", mdt, dir + "/d.nhdr", "--error", "0.01", "--json"});
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find("note: --error 0.01 is finer than the file's bound 0.1; the output keeps the file's bound"),
            std::string::npos) << r.err;
  EXPECT_EQ(parse_json(r)["error"].get<double>(), 0.1);
  ASSERT_EQ(parse_json(r)["notes"].size(), 1u);  // as compress --json lists its notes
  EXPECT_EQ(parse_json(r)["notes"][0], "--error 0.01 is finer than the file's bound 0.1; the output keeps the file's bound");
  r = run(dir, {"decompress", mdt, dir + "/d.nhdr", "--error", "0.5", "--json"});
  EXPECT_EQ(r.err.find("note:"), std::string::npos) << r.err;
  EXPECT_EQ(parse_json(r)["error"].get<double>(), 0.5);
  EXPECT_TRUE(parse_json(r)["notes"].empty());
  // A depth limit above the samples breaks the bound where it cuts: said, with the measured
  // error indeed above the bound (depth 1: the root's eight children); at the samples' depth
  // (the root height) nothing is cut and nothing is said.
  const int root_height = parse_json(run(dir, {"info", mdt, "--json"}))["root_height"].get<int>();
  r = run(dir, {"decompress", mdt, dir + "/m.nhdr", "--error", "0.5", "--max-depth", "1", "--json"});
  ASSERT_EQ(r.status, 0) << r.err;
  ASSERT_EQ(parse_json(r)["notes"].size(), 1u) << r.out;
  EXPECT_NE(parse_json(r)["notes"][0].get<std::string>().find("holds only where the depth limit did not stop"),
            std::string::npos);
  EXPECT_GT(parse_json(run(dir, {"compare", vol, dir + "/m.nhdr", "--json"}))["max_abs_error_sigma"].get<double>(), 0.5);
  r = run(dir, {"decompress", mdt, dir + "/m.nhdr", "--max-depth", std::to_string(root_height), "--json"});
  EXPECT_TRUE(parse_json(r)["notes"].empty()) << r.out;
  mdt_cli::write_text(dir + "/i.tf", "0 0\n1e9 1\n");
  ASSERT_EQ(run(dir, {"compress", vol, dir + "/w.mdt", "--error", "0.1", "--importance", dir + "/i.tf", "-q"}).status, 0);
  r = run(dir, {"info", dir + "/w.mdt"});
  EXPECT_NE(r.out.find("weighted by importance: samples of importance w are within eps / w"), std::string::npos) << r.out;
  // An L2 file promises no bound per sample: info says what holds (it gave the L-inf wording).
  ASSERT_EQ(run(dir, {"compress", vol, dir + "/w2.mdt", "--error", "0.1", "--norm", "2", "--importance",
                      dir + "/i.tf", "-q"}).status, 0);
  r = run(dir, {"info", dir + "/w2.mdt"});
  EXPECT_NE(r.out.find("weighted by importance: a leaf of importance w has its L2 error within eps / w (no bound per sample)"),
            std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("samples of importance w are within"), std::string::npos) << r.out;
  // A function of 1 over the data's range weighs nothing: the file is the unweighted one, with
  // a note (weighting turned the unpruned pages off: up to 14.6x the bytes).
  mdt_cli::write_text(dir + "/one.tf", "0 1\n1 1\n");
  r = run(dir, {"compress", vol, dir + "/one.mdt", "--error", "0.1", "--model", "voxel-linear", "--importance",
                dir + "/one.tf", "--json"});
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find("note: --importance: every sample's importance is 1"), std::string::npos) << r.err;
  ASSERT_EQ(run(dir, {"compress", vol, dir + "/plain.mdt", "--error", "0.1", "--model", "voxel-linear", "-q"}).status, 0);
  EXPECT_EQ(mdt_cli::file_hash(dir + "/one.mdt"), mdt_cli::file_hash(dir + "/plain.mdt"));
  EXPECT_FALSE(parse_json(run(dir, {"info", dir + "/one.mdt", "--json"}))["importance_weighted"].get<bool>());
}

}  // namespace

// Outputs that cannot hold the volume's space frame say so (a NIfTI or MetaImage output of a
// DWI NRRD's frame with its gradient axis first); NIfTI refuses the layout outright, since its
// x, y, z come first, and a 4-D series sliced at one z keeps its time axis after x, y, 1.
TEST(CliCodec, OutputsThatCannotHoldTheFrameSaySo) {
  const auto dir = mdt_test::temp_dir();
  std::string data(4 * 6 * 5 * 3 * 2, '\0');
  for (std::size_t i = 0; i < data.size(); ++i) data[i] = static_cast<char>(i * 7);
  std::ofstream(dir + "/dwi.nrrd", std::ios::binary)
      << "NRRD0005\ntype: short\ndimension: 4\nspace: left-posterior-superior\nsizes: 4 6 5 3\n"
         "space directions: none (-1.5,0,0) (0,-1.5,0) (0,0,2.5)\nkinds: list domain domain domain\n"
         "endian: little\nencoding: raw\nspace origin: (100,120,-40)\n\n"
      << data;
  ASSERT_EQ(run(dir, {"compress", dir + "/dwi.nrrd", dir + "/dwi.mdt", "-q"}).status, 0);
  const auto nii = run(dir, {"decompress", dir + "/dwi.mdt", dir + "/dwi.nii"});
  EXPECT_EQ(nii.status, 2);
  EXPECT_NE(nii.err.find("NIfTI holds the spatial axes first, but axis 0 (kind list)"), std::string::npos) << nii.err;
  EXPECT_FALSE(std::filesystem::exists(dir + "/dwi.nii"));
  const auto mha = run(dir, {"decompress", dir + "/dwi.mdt", dir + "/dwi.mha", "--json"});
  EXPECT_EQ(mha.status, 0) << mha.err;
  const json m = parse_json(mha);
  ASSERT_EQ(m["notes"].size(), 1u) << m.dump();
  EXPECT_NE(m["notes"][0].get<std::string>().find("cannot hold the volume's space frame (space left-posterior-superior)"),
            std::string::npos) << m.dump();
  EXPECT_NE(mha.err.find("note: "), std::string::npos) << mha.err;
  const json back = parse_json(run(dir, {"decompress", dir + "/dwi.mdt", dir + "/back.nrrd", "--json"}));
  EXPECT_TRUE(back["notes"].empty()) << back.dump();

  // x, y, z, t with a frame, sliced at z = 1: a NIfTI of 6 x 5 x 1 x 3, its frame kept (no note).
  std::ofstream(dir + "/series.nrrd", std::ios::binary)
      << "NRRD0005\ntype: short\ndimension: 4\nspace: right-anterior-superior\nsizes: 6 5 3 4\n"
         "space directions: (2,0,0) (0,2,0) (0,0,3) none\nkinds: space space space time\n"
         "endian: little\nencoding: raw\n\n"
      << data;
  ASSERT_EQ(run(dir, {"compress", dir + "/series.nrrd", dir + "/series.mdt", "-q"}).status, 0);
  const json s = parse_json(run(dir, {"decompress", dir + "/series.mdt", dir + "/slice.nii", "--slice", "z=1", "--json"}));
  EXPECT_TRUE(s["notes"].empty()) << s.dump();
  const json i = parse_json(run(dir, {"info", dir + "/slice.nii", "--json"}));
  EXPECT_EQ(i["dims"], json::parse("[6, 5, 1, 4]")) << i.dump();
  EXPECT_FALSE(i["space"].is_null()) << i.dump();

  // The same series with neither kinds nor a frame (as synth blobs4d writes): axis 3 is time by
  // position, so its z slice is 6 x 5 x 1 x 4 too, with the same samples, and its NRRD says
  // which axis is time. A t slice keeps x, y, z and adds no kinds.
  std::ofstream(dir + "/bare.nrrd", std::ios::binary)
      << "NRRD0005\ntype: short\ndimension: 4\nsizes: 6 5 3 4\nendian: little\nencoding: raw\n\n" << data;
  ASSERT_EQ(run(dir, {"compress", dir + "/bare.nrrd", dir + "/bare.mdt", "-q"}).status, 0);
  ASSERT_EQ(run(dir, {"decompress", dir + "/bare.mdt", dir + "/bare_z.nii", "--slice", "z=1", "-q"}).status, 0);
  const json bz = parse_json(run(dir, {"info", dir + "/bare_z.nii", "--json"}));
  EXPECT_EQ(bz["dims"], json::parse("[6, 5, 1, 4]")) << bz.dump();
  // Units or labels without kinds describe no roles: the same (it wrote x x y x t as space).
  std::ofstream(dir + "/units.nrrd", std::ios::binary)
      << "NRRD0005\ntype: short\ndimension: 4\nsizes: 6 5 3 4\nendian: little\nencoding: raw\n"
         "units: \"mm\" \"mm\" \"mm\" \"s\"\n\n" << data;
  ASSERT_EQ(run(dir, {"compress", dir + "/units.nrrd", dir + "/units.mdt", "-q"}).status, 0);
  ASSERT_EQ(run(dir, {"decompress", dir + "/units.mdt", dir + "/units_z.nii", "--slice", "z=1", "-q"}).status, 0);
  EXPECT_EQ(parse_json(run(dir, {"info", dir + "/units_z.nii", "--json"}))["dims"], json::parse("[6, 5, 1, 4]"));
  ASSERT_EQ(run(dir, {"decompress", dir + "/bare.mdt", dir + "/bare_z.nrrd", "--slice", "z=1", "-q"}).status, 0);
  const std::string zh = mdt_cli::read_file(dir + "/bare_z.nrrd");
  EXPECT_NE(zh.find("kinds: space space time\n"), std::string::npos) << zh.substr(0, 300);
  // Sample (x, y, t) of the slice is sample (x, y, 1, t) of the series.
  const std::string zs = zh.substr(zh.size() - 6 * 5 * 4 * 2);
  for (std::size_t t = 0; t < 4; ++t)
    for (std::size_t xy = 0; xy < 30; ++xy)
      ASSERT_EQ(zs.substr((t * 30 + xy) * 2, 2), data.substr(((t * 3 + 1) * 30 + xy) * 2, 2)) << t << " " << xy;
  ASSERT_EQ(run(dir, {"decompress", dir + "/bare.mdt", dir + "/bare_t.nrrd", "--slice", "t=2", "-q"}).status, 0);
  const std::string th = mdt_cli::read_file(dir + "/bare_t.nrrd");
  EXPECT_EQ(th.find("kinds:"), std::string::npos) << th.substr(0, 300);
}

// --slice names axes by the file's kinds and frame: a Slicer sequence (list axis first) has
// no t (it cut a z plane, exit 0), its z is axis 3; a 2-D + time cine's t is axis 2 (refused:
// "the file has 3 axes").
TEST(CliCodec, SliceAxisNamesFollowTheFilesKinds) {
  const auto dir = mdt_test::temp_dir();
  std::string data(5 * 6 * 4 * 3 * 2, '\0');
  for (std::size_t i = 0; i < data.size(); i += 2) data[i] = static_cast<char>(i / 2);
  std::ofstream(dir + "/seq.nrrd", std::ios::binary)
      << "NRRD0005\ntype: ushort\ndimension: 4\nsizes: 5 6 4 3\nendian: little\nencoding: raw\n"
         "space: left-posterior-superior\nspace directions: none (1,0,0) (0,1.5,0) (0,0,2)\n"
         "kinds: list domain domain domain\n\n"
      << data;
  ASSERT_EQ(run(dir, {"compress", dir + "/seq.nrrd", dir + "/seq.mdt", "-q"}).status, 0);
  const auto t = run(dir, {"decompress", dir + "/seq.mdt", dir + "/t.nrrd", "--slice", "t=1"});
  EXPECT_EQ(t.status, 1) << t.err;
  EXPECT_NE(t.err.find("no time axis (axis kinds: list domain domain domain)"), std::string::npos) << t.err;
  EXPECT_FALSE(std::filesystem::exists(dir + "/t.nrrd"));
  // z is axis 3 here: z=2 keeps 5 x 6 x 4, samples (l, x, y, 2).
  ASSERT_EQ(run(dir, {"decompress", dir + "/seq.mdt", dir + "/z.nrrd", "--slice", "z=2", "-q"}).status, 0);
  const json z = parse_json(run(dir, {"info", dir + "/z.nrrd", "--json"}));
  EXPECT_EQ(z["dims"], json::parse("[5, 6, 4]")) << z.dump();
  const std::string zf = mdt_cli::read_file(dir + "/z.nrrd");
  EXPECT_EQ(zf.substr(zf.size() - 120 * 2), data.substr(2 * 120 * 2, 120 * 2));
  // The cine: t = 2 is its third axis.
  std::ofstream(dir + "/cine.nrrd", std::ios::binary)
      << "NRRD0005\ntype: ushort\ndimension: 3\nsizes: 10 6 6\nendian: little\nencoding: raw\n"
         "kinds: space space time\n\n"
      << data.substr(0, 360 * 2);
  ASSERT_EQ(run(dir, {"compress", dir + "/cine.nrrd", dir + "/cine.mdt", "-q"}).status, 0);
  ASSERT_EQ(run(dir, {"decompress", dir + "/cine.mdt", dir + "/f3.nrrd", "--slice", "t=3", "-q"}).status, 0);
  const std::string ff = mdt_cli::read_file(dir + "/f3.nrrd");
  EXPECT_EQ(ff.substr(ff.size() - 60 * 2), data.substr(3 * 60 * 2, 60 * 2));
}

// f64 data below float32's normal range: the node records' float32 models lose it, which a
// depth-limited view shows, so compress says so (in --json's notes too); data of 1e-30 does not
// need the note.
TEST(CliCodec, DoublesBelowTheFloatRangeGetANote) {
  const auto dir = mdt_test::temp_dir();
  for (const auto& [name, scale] : {std::pair<std::string, double>{"tiny", 1e-300}, {"small", 1e-30}}) {
    std::string data(4 * 4 * 4 * 8, '\0');
    for (std::size_t i = 0; i < 64; ++i) {
      const double x = scale * (1.0 + static_cast<double>(i % 7));
      std::memcpy(&data[i * 8], &x, 8);
    }
    std::ofstream(dir + "/" + name + ".nrrd", std::ios::binary)
        << "NRRD0004\ntype: double\ndimension: 3\nsizes: 4 4 4\nendian: little\nencoding: raw\n\n" << data;
    const auto r = run(dir, {"compress", dir + "/" + name + ".nrrd", dir + "/" + name + ".mdt", "--json"});
    ASSERT_EQ(r.status, 0) << r.err;
    const json j = parse_json(r);
    if (name == "tiny") {
      ASSERT_EQ(j["notes"].size(), 1u) << j.dump();
      EXPECT_NE(j["notes"][0].get<std::string>().find("below float32's normal range"), std::string::npos) << j.dump();
      EXPECT_NE(r.err.find("note: "), std::string::npos) << r.err;
    } else {
      EXPECT_TRUE(j["notes"].empty()) << j.dump();
    }
  }
}
