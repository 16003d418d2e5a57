// TEMPORARY stub so clients link while the format is being written. Replaced by encode.cpp/decode.cpp.
#include "mdt/codec.hpp"
#include "mdt/traversal.hpp"
namespace mdt {
struct Reader::Impl {};
Reader::Reader() = default;
Reader::~Reader() = default;
Reader::Reader(Reader&& o) noexcept : impl_(o.impl_) { o.impl_ = nullptr; }
Reader& Reader::operator=(Reader&& o) noexcept { std::swap(impl_, o.impl_); return *this; }
Result<EncodeResult> encode(const Volume&, const EncodeOptions&) { return Status(Error::unsupported, "not yet"); }
Result<EncodeReport> encode_to_file(const Volume&, const EncodeOptions&, const std::string&) { return Status(Error::unsupported, "not yet"); }
Result<Reader> Reader::open(const std::string&, const DecodeLimits&) { return Status(Error::unsupported, "not yet"); }
Result<Reader> Reader::open_memory(std::span<const uint8_t>, const DecodeLimits&) { return Status(Error::unsupported, "not yet"); }
const FileInfo& Reader::info() const noexcept { static FileInfo f; return f; }
Result<Volume> Reader::decode(const DecodeOptions&) { return Status(Error::unsupported, "not yet"); }
DecodeStats Reader::stats() const noexcept { return {}; }
void Reader::reset_stats() noexcept {}
std::vector<PageStats> Reader::page_stats() const { return {}; }
Status check_file(const std::string&, const DecodeLimits&) { return Status(Error::unsupported, "not yet"); }
Status check_memory(std::span<const uint8_t>, const DecodeLimits&) { return Status(Error::unsupported, "not yet"); }
Result<Region> Region::parse(std::string_view, int) { return Status(Error::unsupported, "not yet"); }
const char* sample_codec_name(SampleCodec) noexcept { return "?"; }
EncodeOptions EncodeOptions::lossless(Model m) { EncodeOptions o; o.model = m; return o; }
EncodeOptions EncodeOptions::max_error(double e, Model m) { EncodeOptions o; o.model = m; o.error = e; return o; }
EncodeOptions EncodeOptions::rms_error(double e, Model m) { EncodeOptions o; o.model = m; o.error = e; o.norm_q = 2; return o; }
Result<TraversalStats> traverse(Reader&, const TraversalOptions&, const std::function<void(const DrawNode&)>&) { return Status(Error::unsupported, "not yet"); }
}
