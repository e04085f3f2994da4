// Self-attention over a planner's few future steps, every (scene, head) in registers: the planner's
// sequences are 8 steps of 4 heads of 32 dims, where PyTorch's fused kernel spends a fixed ~4.5 µs
// per (scene, head) on set-up. Built and loaded by planrl/models/attention_kernel.py.
#include <ATen/Functions.h>
#include <ATen/Parallel.h>
#include <ATen/core/Tensor.h>
#include <torch/library.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

namespace {

// e^x for x <= 0 in plain arithmetic, so that the compiler vectorises a loop of it without
// -ffast-math: x = n ln2 + r, |r| <= ln2 / 2, e^r by its degree-6 Taylor polynomial (relative
// error < 2e-7 there), 2^n from the exponent bits. Below -87 it returns ~1e-38, not 0, which a
// softmax row (whose largest term is 1) cannot tell apart.
inline float exp_nonpositive(float x) {
  x = x < -87.0f ? -87.0f : x;
  const float n = (x * 1.44269504f + 12582912.0f) - 12582912.0f;  // round to nearest
  const float r = (x - n * 0.693145752f) - n * 1.42860677e-6f;
  float p = 1.0f / 720.0f;
  p = p * r + 1.0f / 120.0f;
  p = p * r + 1.0f / 24.0f;
  p = p * r + 1.0f / 6.0f;
  p = p * r + 0.5f;
  p = p * r + 1.0f;
  p = p * r + 1.0f;
  const int32_t bits = (static_cast<int32_t>(n) + 127) << 23;
  float scale;
  std::memcpy(&scale, &bits, sizeof scale);
  return p * scale;
}

// One (scene, head) with sizes known at compile time: S = Q Kᵀ, a row softmax, O = P V, read in
// place from the scene's qkv rows [q | k | v] and written to its rows of out.
template <int T, int HD>
inline void head_fixed(const float* qkv, int64_t width, int64_t d, int64_t off, float scale, float* out) {
  float kt[HD][T];
  for (int j = 0; j < T; ++j)
    for (int c = 0; c < HD; ++c) kt[c][j] = qkv[j * width + d + off + c];
  float s[T][T] = {};
  // every row at once: T independent accumulator chains
  for (int c = 0; c < HD; ++c)
    for (int i = 0; i < T; ++i) {
      const float q = qkv[i * width + off + c] * scale;
      for (int j = 0; j < T; ++j) s[i][j] += q * kt[c][j];
    }
  for (int i = 0; i < T; ++i) {
    float m = s[i][0];
    for (int j = 1; j < T; ++j) m = s[i][j] > m ? s[i][j] : m;
    float sum = 0.0f;
    for (int j = 0; j < T; ++j) {
      s[i][j] = exp_nonpositive(s[i][j] - m);
      sum += s[i][j];
    }
    const float inv = 1.0f / sum;
    for (int j = 0; j < T; ++j) s[i][j] *= inv;
  }
  float o[T][HD] = {};
  for (int j = 0; j < T; ++j) {
    const float* v = qkv + j * width + 2 * d + off;
    for (int i = 0; i < T; ++i)
      for (int c = 0; c < HD; ++c) o[i][c] += s[i][j] * v[c];
  }
  for (int i = 0; i < T; ++i)
    for (int c = 0; c < HD; ++c) out[i * d + off + c] = o[i][c];
}

// The same for any sizes, with scratch rows kt (hd x steps) and s (steps x steps).
void head_any(const float* qkv, int64_t steps, int64_t hd, int64_t width, int64_t d, int64_t off,
              float scale, float* out, float* kt, float* s) {
  for (int64_t j = 0; j < steps; ++j)
    for (int64_t c = 0; c < hd; ++c) kt[c * steps + j] = qkv[j * width + d + off + c];
  for (int64_t i = 0; i < steps; ++i) {
    float* si = s + i * steps;
    for (int64_t j = 0; j < steps; ++j) si[j] = 0.0f;
    for (int64_t c = 0; c < hd; ++c) {
      const float q = qkv[i * width + off + c] * scale;
      for (int64_t j = 0; j < steps; ++j) si[j] += q * kt[c * steps + j];
    }
    float m = si[0];
    for (int64_t j = 1; j < steps; ++j) m = si[j] > m ? si[j] : m;
    float sum = 0.0f;
    for (int64_t j = 0; j < steps; ++j) {
      si[j] = exp_nonpositive(si[j] - m);
      sum += si[j];
    }
    const float inv = 1.0f / sum;
    float* dst = out + i * d + off;
    for (int64_t c = 0; c < hd; ++c) dst[c] = 0.0f;
    for (int64_t j = 0; j < steps; ++j) {
      const float p = si[j] * inv;
      const float* v = qkv + j * width + 2 * d + off;
      for (int64_t c = 0; c < hd; ++c) dst[c] += p * v[c];
    }
  }
}

// qkv (scenes·steps, 3·heads·hd), rows scene-major as nn.MultiheadAttention's in-projection writes
// them; returns the heads' outputs side by side (scenes·steps, heads·hd), as its out-projection reads.
at::Tensor small_attention(const at::Tensor& qkv, int64_t steps, int64_t heads) {
  TORCH_CHECK(qkv.dim() == 2 && qkv.scalar_type() == at::kFloat && qkv.device().is_cpu(),
              "small_attention: qkv must be a 2-D float32 CPU tensor");
  const at::Tensor x = qkv.contiguous();
  const int64_t rows = x.size(0), width = x.size(1), d = width / 3;
  TORCH_CHECK(steps > 0 && heads > 0 && rows % steps == 0 && width % 3 == 0 && d % heads == 0,
              "small_attention: qkv must be (scenes x steps, 3 x heads x head_dim)");
  const int64_t hd = d / heads;
  const float scale = 1.0f / std::sqrt(static_cast<float>(hd));
  at::Tensor out = at::empty({rows, d}, x.options());
  const float* in = x.data_ptr<float>();
  float* dst = out.data_ptr<float>();
  at::parallel_for(0, rows / steps, 1, [&](int64_t first, int64_t last) {
    std::vector<float> kt(hd * steps), s(steps * steps);
    for (int64_t b = first; b < last; ++b)
      for (int64_t h = 0; h < heads; ++h) {
        const float* scene = in + b * steps * width;
        float* scene_out = dst + b * steps * d;
        if (steps == 8 && hd == 32)
          head_fixed<8, 32>(scene, width, d, h * hd, scale, scene_out);
        else
          head_any(scene, steps, hd, width, d, h * hd, scale, scene_out, kt.data(), s.data());
      }
  });
  return out;
}

}  // namespace

TORCH_LIBRARY(planrl, m) { m.def("small_attention(Tensor qkv, int steps, int heads) -> Tensor"); }
TORCH_LIBRARY_IMPL(planrl, CPU, m) { m.impl("small_attention", &small_attention); }
