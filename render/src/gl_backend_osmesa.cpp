// OSMesa back end (renderer-notes Part 1). Only GL headers are used; every gl* symbol comes
// from libOSMesa (never link libGL as well: pitfall 1).
#define GL_GLEXT_PROTOTYPES 1
#include <GL/osmesa.h>
#include <GL/gl.h>
#include <GL/glext.h>

#include <sys/resource.h>

#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "mdtrender/gl_backend.hpp"

namespace mdtrender {
namespace {
constexpr int kMaxFrameSide = 16384;                     // OSMESA_MAX_WIDTH/HEIGHT (notes 1.2)
constexpr uint64_t kMaxFramePixels = uint64_t{1} << 27;  // 2 GiB of 4 floats a pixel
}  // namespace

mdt::Status check_osmesa_frame_size(int width, int height) {
  const std::string size = std::to_string(width) + "x" + std::to_string(height);
  if (width < 1 || height < 1 || width > kMaxFrameSide || height > kMaxFrameSide)
    return {mdt::Error::invalid_argument, "image size " + size + " outside 1.." + std::to_string(kMaxFrameSide)};
  // OSMesa addresses the float RGBA target, its extents rounded up to llvmpipe's 64-pixel
  // tiles, with 32-bit offsets: past 2^27 such pixels (2 GiB) it crashes (SIGSEGV in glFinish:
  // 11585x11585, 16384x8193; 11584x11584 and 16384x8192 draw).
  const auto tiles = [](int e) { return (static_cast<uint64_t>(e) + 63) / 64 * 64; };
  if (tiles(width) * tiles(height) > kMaxFramePixels)
    return {mdt::Error::invalid_argument,
            "image size " + size + " needs " +
                std::to_string(uint64_t{16} * static_cast<uint64_t>(width) * static_cast<uint64_t>(height) >> 20) +
                " MiB of float RGBA; OSMesa renders at most 2 GiB (" + std::to_string(kMaxFramePixels) +
                " pixels in whole 64-pixel tiles, e.g. 11584x11584 or 16384x8192)"};
  return mdt::Status::ok();
}

namespace {

class OsMesaBackend final : public GlBackend {
 public:
  ~OsMesaBackend() override {
    if (ctx_) OSMesaDestroyContext(ctx_);
  }

  mdt::Status init() {
    // Pin the driver before the first context: softpipe gives different bits (notes 1.5).
    setenv("GALLIUM_DRIVER", "llvmpipe", /*overwrite=*/0);
    // Under an address-space limit (ulimit -v, 250 MB to 1 GB here) llvmpipe's rasterizer
    // threads crash inside Mesa (SIGSEGV) when their allocations are refused; rasterizing
    // in the calling thread does not, and gives the same bits (notes 1.5: the thread count
    // never changes the image). Only when the limit is set and the user has not chosen.
    if (struct rlimit rl{}; getrlimit(RLIMIT_AS, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY)
      setenv("LP_NUM_THREADS", "0", /*overwrite=*/0);
    const int attribs[] = {OSMESA_FORMAT, OSMESA_RGBA,
                           OSMESA_DEPTH_BITS, 0,
                           OSMESA_STENCIL_BITS, 0,
                           OSMESA_ACCUM_BITS, 0,
                           OSMESA_PROFILE, OSMESA_COMPAT_PROFILE,
                           OSMESA_CONTEXT_MAJOR_VERSION, 2,
                           OSMESA_CONTEXT_MINOR_VERSION, 1,
                           0};
    ctx_ = OSMesaCreateContextAttribs(attribs, nullptr);
    if (!ctx_) return {mdt::Error::unsupported, "OSMesaCreateContextAttribs failed (compat 2.1, RGBA)"};
    return bind(1, 1);
  }

  mdt::Status bind(int width, int height) override {
    if (mdt::Status st = check_osmesa_frame_size(width, height); !st) return st;
    // Same target already current: nothing to do (OSMesaMakeCurrent revalidates the
    // framebuffer, a per-frame cost worth skipping).
    if (width == width_ && height == height_ && OSMesaGetCurrentContext() == ctx_) return mdt::Status::ok();
    const std::size_t n = static_cast<std::size_t>(width) * static_cast<std::size_t>(height) * 4;
    if (buffer_.size() != n || width != width_) buffer_.assign(n, 0.0f);
    // Mesa allocates as much again for a big frame and crashes when that allocation is refused
    // (an address-space limit): make sure it can be had first, and fail cleanly otherwise.
    if (n * sizeof(float) >= (std::size_t{256} << 20)) {
      void* probe = std::malloc(n * sizeof(float));
      if (!probe) {
        buffer_.clear();
        buffer_.shrink_to_fit();
        width_ = height_ = 0;
        return {mdt::Error::limit_exceeded, "out of memory for a " + std::to_string(width) + "x" +
                                                std::to_string(height) + " frame (the renderer needs twice its " +
                                                std::to_string(n * sizeof(float) >> 20) + " MiB)"};
      }
      std::free(probe);
    }
    if (!OSMesaMakeCurrent(ctx_, buffer_.data(), GL_FLOAT, width, height)) {
      return {mdt::Error::unsupported, "OSMesaMakeCurrent failed for a GL_FLOAT target"};
    }
    width_ = width;
    height_ = height;
    return mdt::Status::ok();
  }

  const float* pixels() const override { return buffer_.data(); }
  int max_size() const override { return kMaxFrameSide; }

  std::string describe() const override {
    const auto* r = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
    const auto* v = reinterpret_cast<const char*>(glGetString(GL_VERSION));
    return std::string(r ? r : "?") + " | " + (v ? v : "?");
  }

 private:
  OSMesaContext ctx_ = nullptr;
  std::vector<float> buffer_;
  int width_ = 0, height_ = 0;
};

}  // namespace

mdt::Result<std::unique_ptr<GlBackend>> create_osmesa_backend() {
  auto b = std::make_unique<OsMesaBackend>();
  if (auto st = b->init(); !st) return st;
  return std::unique_ptr<GlBackend>(std::move(b));
}

}  // namespace mdtrender
