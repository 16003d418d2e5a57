// A thin GL back end: a current GL context (compatibility profile, >= 2.1 with GLSL 1.20)
// drawing into a W x H float RGBA colour target. The renderer only needs these three calls,
// so an EGL-surfaceless back end (renderer-notes 1.6, pitfall 10) can replace OSMesa.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "mdt/error.hpp"

namespace mdtrender {

class GlBackend {
 public:
  virtual ~GlBackend() = default;
  // Makes a float RGBA target of width x height current on the calling thread, reallocating
  // it when the size changed. The GL state the renderer set up is kept across calls.
  // Errors: invalid_argument (size outside 1..max_size()), unsupported (context failure).
  virtual mdt::Status bind(int width, int height) = 0;
  // After glFinish: the target's premultiplied RGBA floats, bottom row first (GL order),
  // width * height * 4 values. Valid until the next bind(); owned by the back end.
  virtual const float* pixels() const = 0;
  // Largest width or height the back end accepts.
  virtual int max_size() const = 0;
  // "GL_RENDERER | GL_VERSION" of the current context, for logs.
  virtual std::string describe() const = 0;
};

// The frames the OSMesa back end draws: width and height 1..16384 (OSMESA_MAX_WIDTH/HEIGHT),
// and at most 2^27 pixels (2 GiB of float RGBA) with the extents rounded up to llvmpipe's
// 64-pixel tiles: past that, OSMesa's 32-bit offsets crash it (11585 x 11585, 16384 x 8193).
// ok() or invalid_argument naming the limit; bind() checks the same.
mdt::Status check_osmesa_frame_size(int width, int height);

// OSMesa (Mesa's off-screen Gallium front end, llvmpipe). Sets GALLIUM_DRIVER=llvmpipe in
// the environment before creating the context unless the caller already set it, so output
// is bit-reproducible (renderer-notes 1.5). The context is current on the creating thread;
// use one back end per thread. Errors: unsupported (no context could be created).
mdt::Result<std::unique_ptr<GlBackend>> create_osmesa_backend();

}  // namespace mdtrender
