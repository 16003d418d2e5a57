// The reference renderer: coherent projection of each drawn box (box_projection.hpp) as
// 12 triangles carrying thickness, composited back to front with premultiplied "over"
// (glBlendFunc(GL_ONE, GL_ONE_MINUS_SRC_ALPHA)) into a float RGBA target. Constant boxes in
// per-fragment mode take a shorter path: the 4 triangles of their silhouette hexagon, with
// the chord computed per fragment from the three slabs' entry and exit parameters (exact
// likewise; BoxTemplate::slab_entry). A change between the two kinds flushes the batch, so
// call order is drawing order.
//
// Per vertex the renderer sends thickness t, extinction tau and straight colour c; the
// fragment shader computes alpha = 1 - exp(-tau t) and writes (c alpha, alpha). For a
// constant box this is exact per pixel under orthographic projection. For a k-linear box
// (8 corner values) tau and c at each vertex come from the scalar at the ray's entry and
// exit points: tau = (tau_f + tau_b) / 2, c = (tau_f c_f + tau_b c_b) / (tau_f + tau_b)
// (renderer-notes 2.3); that is an approximation of the trilinear ray integral.
//
// Order is the caller's job: draw() boxes back to front (mdt::traverse does, for the
// camera's view_dir_index()). Thread safety: one Renderer per thread.
#pragma once

#include <cstdint>
#include <memory>

#include "mdt/traversal.hpp"
#include "mdtrender/camera.hpp"
#include "mdtrender/gl_backend.hpp"
#include "mdtrender/image.hpp"
#include "mdtrender/transfer_function.hpp"

namespace mdtrender {

enum class OpacityMode : uint8_t {
  per_fragment = 0,  // exp in the fragment shader (default, exact for constant boxes)
  per_vertex = 1,    // Gouraud alpha: exp per vertex, linearly interpolated (visibly wrong
                     // on sloped regions, renderer-notes 2.8.1; kept for comparison)
};

struct FrameStats {
  uint64_t boxes = 0;            // draw() calls
  uint64_t boxes_transparent = 0;// skipped because tau * thickness ~ 0 everywhere
  uint64_t triangles = 0;
  uint64_t batches = 0;          // glDrawRangeElements calls
  // Fragments rasterised and blended in the frame (a GL_SAMPLES_PASSED query; no depth test,
  // so every covered pixel of every drawn triangle): the renderer's fill, which under
  // llvmpipe sets the cost of a frame more than the box count does. Exact below 2^32.
  uint64_t fragments = 0;
};

class Renderer {
 public:
  // On the OSMesa back end. Errors: unsupported (no GL context, shader failure).
  static mdt::Result<Renderer> create();
  static mdt::Result<Renderer> create(std::unique_ptr<GlBackend> backend);
  Renderer(Renderer&&) noexcept;
  Renderer& operator=(Renderer&&) noexcept;
  ~Renderer();

  void set_opacity_mode(OpacityMode m) noexcept;
  // Starts a frame of camera's size, cleared to transparent black. The transfer function
  // is copied. Errors: invalid_argument (size), unsupported (GL).
  mdt::Status begin_frame(const Camera& camera, const TransferFunction& tf);
  // Appends one box (index coordinates). Boxes with an empty extent are ignored.
  void draw(const mdt::DrawNode& node);
  // Flushes, waits for GL and returns the image (premultiplied RGBA, rows top-down).
  mdt::Result<FloatImage> end_frame();
  // The same into `out`, reusing its storage when the size is unchanged (no per-frame
  // allocation of the W x H x 4 float image). Errors as end_frame.
  mdt::Status end_frame(FloatImage& out);
  const FrameStats& stats() const noexcept;
  std::string describe() const;

  struct Impl;

 private:
  explicit Renderer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace mdtrender
