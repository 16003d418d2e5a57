// Coherent projection renderer (renderer-notes 2.2, 2.3, 2.7) on a GlBackend.
#define GL_GLEXT_PROTOTYPES 1
#include <GL/gl.h>
#include <GL/glext.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "mdtrender/box_projection.hpp"
#include "mdtrender/renderer.hpp"

namespace mdtrender {
namespace {

constexpr int kFloatsPerVertex = 7;   // x y (pixels), t (world), tau, r g b (straight)
// Constant boxes: x y, slab entries (3), slab exits (3), tau, r g b; 6 silhouette vertices.
constexpr int kFloatsPerSilhouetteVertex = 12;
constexpr std::size_t kBatchBoxes = 32768;
// alpha below this contributes < 1e-4 of a 8-bit level: treat the box as empty space.
constexpr double kTransparentOpticalDepth = 1e-7;

// alpha = 1 - exp(-x) for optical depth x = tau t, shared by every program; the series avoids
// cancellation for thin layers. compile() puts the version line and this before every body.
const char* kGlslVersion = "#version 120\n";
const char* kGlslAlpha = R"(
float layer_alpha(float x) {
  x = max(x, 0.0);
  return x < 1.0e-3 ? x * (1.0 - 0.5 * x) : 1.0 - exp(-x);
}
)";

const char* kVertexShader = R"(
attribute vec2 a_pos;
attribute float a_t;
attribute float a_tau;
attribute vec3 a_rgb;
uniform vec2 u_scale;
varying float v_t;
varying float v_tau;
varying vec3 v_rgb;
void main() {
  gl_Position = vec4(a_pos * u_scale - 1.0, 0.0, 1.0);
  v_t = a_t;
  v_tau = a_tau;
  v_rgb = a_rgb;
}
)";

// alpha per fragment.
const char* kFragmentShader = R"(
varying float v_t;
varying float v_tau;
varying vec3 v_rgb;
void main() {
  float a = layer_alpha(v_tau * v_t);
  gl_FragColor = vec4(v_rgb * a, a);
}
)";

// Constant boxes (the mean model, and k-linear boxes whose corners agree): the silhouette
// hexagon only, 4 triangles; the chord is min(exit) - max(entry) of the three slabs per
// fragment, exact like the 7-region template (the slab parameters are affine on screen).
const char* kVertexShaderSilhouette = R"(
attribute vec2 a_pos;
attribute vec3 a_entry;
attribute vec3 a_exit;
attribute float a_tau;
attribute vec3 a_rgb;
uniform vec2 u_scale;
varying vec3 v_entry;
varying vec3 v_exit;
varying float v_tau;
varying vec3 v_rgb;
void main() {
  gl_Position = vec4(a_pos * u_scale - 1.0, 0.0, 1.0);
  v_entry = a_entry;
  v_exit = a_exit;
  v_tau = a_tau;
  v_rgb = a_rgb;
}
)";

const char* kFragmentShaderSilhouette = R"(
varying vec3 v_entry;
varying vec3 v_exit;
varying float v_tau;
varying vec3 v_rgb;
void main() {
  float t = min(min(v_exit.x, v_exit.y), v_exit.z) - max(max(v_entry.x, v_entry.y), v_entry.z);
  float a = layer_alpha(v_tau * t);
  gl_FragColor = vec4(v_rgb * a, a);
}
)";

// alpha per vertex, interpolated: the Gouraud comparison mode.
const char* kVertexShaderGouraud = R"(
attribute vec2 a_pos;
attribute float a_t;
attribute float a_tau;
attribute vec3 a_rgb;
uniform vec2 u_scale;
varying vec4 v_rgba;
void main() {
  gl_Position = vec4(a_pos * u_scale - 1.0, 0.0, 1.0);
  float a = layer_alpha(a_tau * a_t);
  v_rgba = vec4(a_rgb * a, a);
}
)";

const char* kFragmentShaderGouraud = R"(
varying vec4 v_rgba;
void main() { gl_FragColor = v_rgba; }
)";

// Compiles a shader from the version line, layer_alpha and `src`.
mdt::Result<GLuint> compile(GLenum type, const char* src) {
  GLuint s = glCreateShader(type);
  const char* parts[3] = {kGlslVersion, kGlslAlpha, src};
  glShaderSource(s, 3, parts, nullptr);
  glCompileShader(s);
  GLint ok = 0;
  glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    char log[1024] = {};
    glGetShaderInfoLog(s, sizeof log, nullptr, log);
    glDeleteShader(s);
    return {mdt::Error::unsupported, std::string("shader compile failed: ") + log};
  }
  return s;
}

mdt::Result<GLuint> link(const char* vs_src, const char* fs_src, bool silhouette = false) {
  auto vs = compile(GL_VERTEX_SHADER, vs_src);
  if (!vs) return vs.status();
  auto fs = compile(GL_FRAGMENT_SHADER, fs_src);
  if (!fs) return fs.status();
  GLuint p = glCreateProgram();
  glAttachShader(p, *vs);
  glAttachShader(p, *fs);
  glBindAttribLocation(p, 0, "a_pos");
  if (silhouette) {
    glBindAttribLocation(p, 1, "a_entry");
    glBindAttribLocation(p, 2, "a_exit");
    glBindAttribLocation(p, 3, "a_tau");
    glBindAttribLocation(p, 4, "a_rgb");
  } else {
    glBindAttribLocation(p, 1, "a_t");
    glBindAttribLocation(p, 2, "a_tau");
    glBindAttribLocation(p, 3, "a_rgb");
  }
  glLinkProgram(p);
  glDeleteShader(*vs);
  glDeleteShader(*fs);
  GLint ok = 0;
  glGetProgramiv(p, GL_LINK_STATUS, &ok);
  if (!ok) {
    char log[1024] = {};
    glGetProgramInfoLog(p, sizeof log, nullptr, log);
    return {mdt::Error::unsupported, std::string("shader link failed: ") + log};
  }
  return p;
}

// Trilinear interpolation of the 8 corner values at box-normalised u (corner bit m = axis m hi).
double trilinear(const std::array<double, 8>& c, const Vec3& u) noexcept {
  const double x = u[0], y = u[1], z = u[2];
  const double c00 = c[0] + (c[1] - c[0]) * x;
  const double c10 = c[2] + (c[3] - c[2]) * x;
  const double c01 = c[4] + (c[5] - c[4]) * x;
  const double c11 = c[6] + (c[7] - c[6]) * x;
  const double c0 = c00 + (c10 - c00) * y;
  const double c1 = c01 + (c11 - c01) * y;
  return c0 + (c1 - c0) * z;
}

}  // namespace

struct Renderer::Impl {
  std::unique_ptr<GlBackend> backend;
  // 0 per-fragment template, 1 per-vertex (Gouraud) template, 2 per-fragment silhouette.
  GLuint program[3] = {0, 0, 0};
  GLint u_scale[3] = {-1, -1, -1};
  GLuint fragment_query = 0;
  OpacityMode mode = OpacityMode::per_fragment;
  Camera camera;
  TransferFunction tf;
  bool in_frame = false;
  std::vector<float> verts;
  std::vector<GLuint> indices, silhouette_indices;
  std::size_t batch_boxes = 0;
  // What the pending batch holds: template boxes (10 vertices, 12 triangles) or constant
  // boxes (6 silhouette vertices, 4 triangles). Boxes are drawn in call order, so a change of
  // kind flushes the batch.
  bool batch_silhouette = false;
  FrameStats stats;
  // Coherence (notes 2.2): boxes of equal extents share one template.
  bool have_template = false;
  Vec3 template_extent{};
  BoxTemplate tmpl;

  void flush() {
    if (batch_boxes == 0) return;
    const float* base = verts.data();
    if (batch_silhouette) {
      const GLsizei stride = kFloatsPerSilhouetteVertex * sizeof(float);
      glUseProgram(program[2]);
      glEnableVertexAttribArray(4);
      glVertexAttribPointer(0, 2, GL_FLOAT, GL_FALSE, stride, base);
      glVertexAttribPointer(1, 3, GL_FLOAT, GL_FALSE, stride, base + 2);
      glVertexAttribPointer(2, 3, GL_FLOAT, GL_FALSE, stride, base + 5);
      glVertexAttribPointer(3, 1, GL_FLOAT, GL_FALSE, stride, base + 8);
      glVertexAttribPointer(4, 3, GL_FLOAT, GL_FALSE, stride, base + 9);
      glDrawRangeElements(GL_TRIANGLES, 0, static_cast<GLuint>(batch_boxes * 6 - 1),
                          static_cast<GLsizei>(batch_boxes * kSilhouetteTriangles.size()), GL_UNSIGNED_INT,
                          silhouette_indices.data());
      stats.triangles += batch_boxes * kSilhouetteTriangles.size() / 3;
    } else {
      const GLsizei stride = kFloatsPerVertex * sizeof(float);
      glUseProgram(program[mode == OpacityMode::per_vertex ? 1 : 0]);
      glDisableVertexAttribArray(4);
      glVertexAttribPointer(0, 2, GL_FLOAT, GL_FALSE, stride, base);
      glVertexAttribPointer(1, 1, GL_FLOAT, GL_FALSE, stride, base + 2);
      glVertexAttribPointer(2, 1, GL_FLOAT, GL_FALSE, stride, base + 3);
      glVertexAttribPointer(3, 3, GL_FLOAT, GL_FALSE, stride, base + 4);
      glDrawRangeElements(GL_TRIANGLES, 0, static_cast<GLuint>(batch_boxes * 10 - 1),
                          static_cast<GLsizei>(batch_boxes * kBoxTriangles.size()), GL_UNSIGNED_INT,
                          indices.data());
      stats.triangles += batch_boxes * kBoxTriangles.size() / 3;
    }
    stats.batches++;
    batch_boxes = 0;
    verts.clear();
  }

  // Starts a batch of the given kind, flushing a pending batch of the other kind first.
  void use_kind(bool silhouette) {
    if (batch_silhouette != silhouette) {
      flush();
      batch_silhouette = silhouette;
    }
  }
};

Renderer::Renderer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Renderer::Renderer(Renderer&&) noexcept = default;
Renderer& Renderer::operator=(Renderer&&) noexcept = default;
Renderer::~Renderer() = default;

mdt::Result<Renderer> Renderer::create() {
  auto b = create_osmesa_backend();
  if (!b) return b.status();
  return create(std::move(b.value()));
}

mdt::Result<Renderer> Renderer::create(std::unique_ptr<GlBackend> backend) {
  if (!backend) return {mdt::Error::invalid_argument, "null GL back end"};
  auto impl = std::make_unique<Impl>();
  impl->backend = std::move(backend);
  auto p0 = link(kVertexShader, kFragmentShader);
  if (!p0) return p0.status();
  auto p1 = link(kVertexShaderGouraud, kFragmentShaderGouraud);
  if (!p1) return p1.status();
  auto p2 = link(kVertexShaderSilhouette, kFragmentShaderSilhouette, /*silhouette=*/true);
  if (!p2) return p2.status();
  impl->program[0] = *p0;
  impl->program[1] = *p1;
  impl->program[2] = *p2;
  for (int i = 0; i < 3; ++i) impl->u_scale[i] = glGetUniformLocation(impl->program[i], "u_scale");
  glGenQueries(1, &impl->fragment_query);
  // One fixed index pattern per box, offset by 10 vertices per box.
  impl->indices.resize(kBatchBoxes * kBoxTriangles.size());
  for (std::size_t b = 0; b < kBatchBoxes; ++b) {
    for (std::size_t i = 0; i < kBoxTriangles.size(); ++i) {
      impl->indices[b * kBoxTriangles.size() + i] = static_cast<GLuint>(b * 10 + kBoxTriangles[i]);
    }
  }
  impl->silhouette_indices.resize(kBatchBoxes * kSilhouetteTriangles.size());
  for (std::size_t b = 0; b < kBatchBoxes; ++b) {
    for (std::size_t i = 0; i < kSilhouetteTriangles.size(); ++i) {
      impl->silhouette_indices[b * kSilhouetteTriangles.size() + i] =
          static_cast<GLuint>(b * 6 + kSilhouetteTriangles[i]);
    }
  }
  impl->verts.reserve(kBatchBoxes * std::max(10 * kFloatsPerVertex, 6 * kFloatsPerSilhouetteVertex));
  return Renderer(std::move(impl));
}

void Renderer::set_opacity_mode(OpacityMode m) noexcept { impl_->mode = m; }
const FrameStats& Renderer::stats() const noexcept { return impl_->stats; }
std::string Renderer::describe() const { return impl_->backend->describe(); }

mdt::Status Renderer::begin_frame(const Camera& camera, const TransferFunction& tf) {
  Impl& s = *impl_;
  if (auto st = s.backend->bind(camera.width(), camera.height()); !st) return st;
  s.camera = camera;
  s.tf = tf;
  s.stats = {};
  s.batch_boxes = 0;
  s.verts.clear();
  s.have_template = false;
  glViewport(0, 0, camera.width(), camera.height());
  glDisable(GL_DEPTH_TEST);
  glDisable(GL_CULL_FACE);
  glDisable(GL_DITHER);
  glDisable(GL_SCISSOR_TEST);
  glEnable(GL_BLEND);
  glBlendFunc(GL_ONE, GL_ONE_MINUS_SRC_ALPHA);
  glClearColor(0, 0, 0, 0);
  glClear(GL_COLOR_BUFFER_BIT);
  for (int p = 0; p < 3; ++p) {
    glUseProgram(s.program[p]);
    glUniform2f(s.u_scale[p], 2.0f / static_cast<float>(camera.width()),
                2.0f / static_cast<float>(camera.height()));
  }
  s.batch_silhouette = false;
  glBindBuffer(GL_ARRAY_BUFFER, 0);
  for (GLuint a = 0; a < 4; ++a) glEnableVertexAttribArray(a);
  glBeginQuery(GL_SAMPLES_PASSED, s.fragment_query);
  s.in_frame = true;
  return mdt::Status::ok();
}

void Renderer::draw(const mdt::DrawNode& node) {
  Impl& s = *impl_;
  if (!s.in_frame) return;
  s.stats.boxes++;
  const Vec3& sp = s.camera.spacing();
  Vec3 L;
  for (int m = 0; m < 3; ++m) {
    L[m] = (node.hi[m] - node.lo[m]) * sp[m];
    if (!(L[m] > 0)) return;
  }
  if (!s.have_template || L != s.template_extent) {
    s.tmpl = make_box_template(s.camera, L);
    s.template_extent = L;
    s.have_template = true;
  }
  const BoxTemplate& t = s.tmpl;
  const Vec3 near{t.near_side[0] ? node.hi[0] : node.lo[0], t.near_side[1] ? node.hi[1] : node.lo[1],
                  t.near_side[2] ? node.hi[2] : node.lo[2]};
  const auto n = s.camera.project_index(near);

  bool constant = node.constant;
  if (!constant) {
    constant = std::all_of(node.corner.begin() + 1, node.corner.end(),
                           [&](double v) { return v == node.corner[0]; });
  }
  std::array<TfSample, 10> vs;
  if (constant) {
    const TfSample c = s.tf(node.corner[0]);
    if (c.tau * t.plateau < kTransparentOpticalDepth) {
      s.stats.boxes_transparent++;
      return;
    }
    if (s.mode == OpacityMode::per_fragment) {  // the silhouette path: 6 vertices, 4 triangles
      s.use_kind(true);
      const std::size_t at = s.verts.size();
      s.verts.resize(at + 6 * kFloatsPerSilhouetteVertex);
      float* o = s.verts.data() + at;
      for (std::size_t v = 0; v < 6; ++v, o += kFloatsPerSilhouetteVertex) {
        o[0] = static_cast<float>(n[0] + t.offset[v + 4][0]);
        o[1] = static_cast<float>(n[1] + t.offset[v + 4][1]);
        for (int m = 0; m < 3; ++m) {
          o[2 + m] = static_cast<float>(t.slab_entry[v][m]);
          o[5 + m] = static_cast<float>(t.slab_exit[v][m]);
        }
        o[8] = c.tau;
        o[9] = c.r;
        o[10] = c.g;
        o[11] = c.b;
      }
      if (++s.batch_boxes == kBatchBoxes) s.flush();
      return;
    }
    vs.fill(c);
  } else {
    // Entry and exit points in box-normalised coordinates (renderer-notes 2.3).
    const Vec3& d = s.camera.view_dir_world();
    double max_tau = 0;
    for (int v = 0; v < 10; ++v) {
      Vec3 uf, ub;
      for (int m = 0; m < 3; ++m) {
        uf[m] = std::clamp(t.near_side[m] + t.entry[v][m] / L[m], 0.0, 1.0);
        ub[m] = std::clamp(uf[m] + t.thickness[v] * d[m] / L[m], 0.0, 1.0);
      }
      const TfSample f = s.tf(trilinear(node.corner, uf));
      const TfSample b = t.thickness[v] > 0 ? s.tf(trilinear(node.corner, ub)) : f;
      const double tsum = static_cast<double>(f.tau) + b.tau;
      TfSample out;
      out.tau = static_cast<float>(0.5 * tsum);
      if (tsum > 0) {
        out.r = static_cast<float>((f.tau * static_cast<double>(f.r) + b.tau * static_cast<double>(b.r)) / tsum);
        out.g = static_cast<float>((f.tau * static_cast<double>(f.g) + b.tau * static_cast<double>(b.g)) / tsum);
        out.b = static_cast<float>((f.tau * static_cast<double>(f.b) + b.tau * static_cast<double>(b.b)) / tsum);
      } else {
        out.r = 0.5f * (f.r + b.r);
        out.g = 0.5f * (f.g + b.g);
        out.b = 0.5f * (f.b + b.b);
      }
      vs[v] = out;
      max_tau = std::max(max_tau, static_cast<double>(out.tau));
    }
    if (max_tau * t.plateau < kTransparentOpticalDepth) {
      s.stats.boxes_transparent++;
      return;
    }
  }
  s.use_kind(false);
  const std::size_t at = s.verts.size();
  s.verts.resize(at + 10 * kFloatsPerVertex);
  float* o = s.verts.data() + at;
  for (int v = 0; v < 10; ++v, o += kFloatsPerVertex) {
    o[0] = static_cast<float>(n[0] + t.offset[v][0]);
    o[1] = static_cast<float>(n[1] + t.offset[v][1]);
    o[2] = static_cast<float>(t.thickness[v]);
    o[3] = vs[v].tau;
    o[4] = vs[v].r;
    o[5] = vs[v].g;
    o[6] = vs[v].b;
  }
  if (++s.batch_boxes == kBatchBoxes) s.flush();
}

mdt::Result<FloatImage> Renderer::end_frame() {
  FloatImage img;
  if (auto st = end_frame(img); !st) return st;
  return img;
}

mdt::Status Renderer::end_frame(FloatImage& img) {
  Impl& s = *impl_;
  if (!s.in_frame) return {mdt::Error::invalid_argument, "end_frame without begin_frame"};
  s.flush();
  glEndQuery(GL_SAMPLES_PASSED);
  glFinish();
  s.in_frame = false;
  // GL 1.5's 32-bit result (the 64-bit query is not exported by libOSMesa): exact below
  // 4 Gi fragments, e.g. a 4096 x 4096 frame 256 boxes deep.
  GLuint fragments = 0;
  glGetQueryObjectuiv(s.fragment_query, GL_QUERY_RESULT, &fragments);
  s.stats.fragments = fragments;
  if (GLenum e = glGetError(); e != GL_NO_ERROR) {
    return {mdt::Error::unsupported, "GL error 0x" + [&] {
              char b[16];
              std::snprintf(b, sizeof b, "%04x", e);
              return std::string(b);
            }()};
  }
  img.width = s.camera.width();
  img.height = s.camera.height();
  const std::size_t row = static_cast<std::size_t>(img.width) * 4;
  img.rgba.resize(row * static_cast<std::size_t>(img.height));
  const float* src = s.backend->pixels();
  for (int y = 0; y < img.height; ++y) {  // GL rows are bottom-up (notes pitfall 3)
    std::memcpy(img.rgba.data() + static_cast<std::size_t>(img.height - 1 - y) * row,
                src + static_cast<std::size_t>(y) * row, row * sizeof(float));
  }
  return mdt::Status::ok();
}

}  // namespace mdtrender
