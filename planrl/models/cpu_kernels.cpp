// The realtime planner's CPU ops, built and loaded by planrl/models/cpu_kernels.py:
// - small_attention: self-attention over a plan's few future steps with every (scene, head) in
//   registers (8 steps of 4 heads of 32 dims, where PyTorch's fused kernel spends a fixed ~4.5 µs per
//   (scene, head) on set-up), the in-projection's bias added as it reads;
// - add_layer_norm and bias_relu_: a transformer layer's bias, residual, norm and ReLU in one pass over
//   the rows each, where PyTorch makes two to four.
// Their row kernels (cpu_kernels.h) also serve lean_chain (lean_chain.cpp), defined here with the rest.
#include <ATen/Functions.h>
#include <ATen/Parallel.h>
#include <ATen/core/Tensor.h>
#include <torch/library.h>

#include "cpu_kernels.h"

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
inline void head_fixed(const float* qkv, const float* bias, int64_t width, int64_t d, int64_t off, float scale,
                       float* out) {
  float kt[HD][T];
  for (int j = 0; j < T; ++j)
    for (int c = 0; c < HD; ++c) kt[c][j] = qkv[j * width + d + off + c] + bias[d + off + c];
  float s[T][T] = {};
  // every row at once: T independent accumulator chains
  for (int c = 0; c < HD; ++c)
    for (int i = 0; i < T; ++i) {
      const float q = (qkv[i * width + off + c] + bias[off + c]) * scale;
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
  // a row of O in registers at a time; the rows of P sum to 1, so P (V + 1 b_v) = P V + b_v
  for (int i = 0; i < T; ++i) {
    float o[HD];
    for (int c = 0; c < HD; ++c) o[c] = bias[2 * d + off + c];
    for (int j = 0; j < T; ++j) {
      const float p = s[i][j];
      const float* v = qkv + j * width + 2 * d + off;
      for (int c = 0; c < HD; ++c) o[c] += p * v[c];
    }
    for (int c = 0; c < HD; ++c) out[i * d + off + c] = o[c];
  }
}

// The same for any sizes, with scratch rows kt (hd x steps) and s (steps x steps).
void head_any(const float* qkv, const float* bias, int64_t steps, int64_t hd, int64_t width, int64_t d,
              int64_t off, float scale, float* out, float* kt, float* s) {
  for (int64_t j = 0; j < steps; ++j)
    for (int64_t c = 0; c < hd; ++c) kt[c * steps + j] = qkv[j * width + d + off + c] + bias[d + off + c];
  for (int64_t i = 0; i < steps; ++i) {
    float* si = s + i * steps;
    for (int64_t j = 0; j < steps; ++j) si[j] = 0.0f;
    for (int64_t c = 0; c < hd; ++c) {
      const float q = (qkv[i * width + off + c] + bias[off + c]) * scale;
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
    for (int64_t c = 0; c < hd; ++c) dst[c] = bias[2 * d + off + c];
    for (int64_t j = 0; j < steps; ++j) {
      const float p = si[j] * inv;
      const float* v = qkv + j * width + 2 * d + off;
      for (int64_t c = 0; c < hd; ++c) dst[c] += p * v[c];
    }
  }
}

void check_rows(const at::Tensor& t, const char* what) {
  TORCH_CHECK(t.dim() == 2 && t.scalar_type() == at::kFloat && t.device().is_cpu(),
              what, ": expected a 2-D float32 CPU tensor");
}

void check_vector(const at::Tensor& t, int64_t n, const char* what) {
  TORCH_CHECK(t.dim() == 1 && t.size(0) == n && t.scalar_type() == at::kFloat && t.device().is_cpu(),
              what, ": expected a float32 CPU vector of ", n);
}

}  // namespace

namespace planrl_kernels {

void attention_rows(const float* qkv, const float* bias, int64_t scenes, int64_t steps, int64_t heads,
                    int64_t hd, float* out) {
  const int64_t d = heads * hd, width = 3 * d;
  const float scale = 1.0f / std::sqrt(static_cast<float>(hd));
  at::parallel_for(0, scenes, 1, [&](int64_t first, int64_t last) {
    std::vector<float> kt(hd * steps), s(steps * steps);
    for (int64_t i = first; i < last; ++i)
      for (int64_t h = 0; h < heads; ++h) {
        const float* scene = qkv + i * steps * width;
        float* scene_out = out + i * steps * d;
        if (steps == 8 && hd == 32)
          head_fixed<8, 32>(scene, bias, width, d, h * hd, scale, scene_out);
        else
          head_any(scene, bias, steps, hd, width, d, h * hd, scale, scene_out, kt.data(), s.data());
      }
  });
}

void add_layer_norm_rows(const float* x, const float* residual, const float* shift, const float* weight,
                         const float* bias, float eps, int64_t rows, int64_t d, float* out) {
  const float inv_d = 1.0f / static_cast<float>(d);
  at::parallel_for(0, rows, 64, [&](int64_t first, int64_t last) {
    for (int64_t r = first; r < last; ++r) {
      const float *xr = x + r * d, *rr = residual + r * d;
      float* o = out + r * d;  // may be residual itself: each element is read before it is written
      float sum = 0.0f;
#pragma omp simd reduction(+ : sum)
      for (int64_t c = 0; c < d; ++c) {
        o[c] = xr[c] + rr[c] + shift[c];
        sum += o[c];
      }
      const float mean = sum * inv_d;
      float var = 0.0f;
#pragma omp simd reduction(+ : var)
      for (int64_t c = 0; c < d; ++c) var += (o[c] - mean) * (o[c] - mean);
      const float inv = 1.0f / std::sqrt(var * inv_d + eps);
#pragma omp simd
      for (int64_t c = 0; c < d; ++c) o[c] = (o[c] - mean) * inv * weight[c] + bias[c];
    }
  });
}

void bias_relu_rows(float* x, const float* bias, int64_t rows, int64_t d) {
  at::parallel_for(0, rows, 64, [&](int64_t first, int64_t last) {
    for (int64_t r = first; r < last; ++r) {
      float* xr = x + r * d;
#pragma omp simd
      for (int64_t c = 0; c < d; ++c) {
        const float v = xr[c] + bias[c];
        xr[c] = v < 0.0f ? 0.0f : v;  // NaN stays NaN, as in torch.relu
      }
    }
  });
}

}  // namespace planrl_kernels

namespace {

// qkv (scenes·steps, 3·heads·hd) without its bias (3·heads·hd), rows scene-major as
// nn.MultiheadAttention's in-projection writes them; returns the heads' outputs side by side
// (scenes·steps, heads·hd), as its out-projection reads them.
at::Tensor small_attention(const at::Tensor& qkv, const at::Tensor& bias, int64_t steps, int64_t heads) {
  check_rows(qkv, "small_attention(qkv)");
  const at::Tensor x = qkv.contiguous();
  const int64_t rows = x.size(0), width = x.size(1), d = width / 3;
  TORCH_CHECK(steps > 0 && heads > 0 && rows % steps == 0 && width % 3 == 0 && d % heads == 0,
              "small_attention: qkv must be (scenes x steps, 3 x heads x head_dim)");
  check_vector(bias, width, "small_attention(bias)");
  const at::Tensor b = bias.contiguous();
  at::Tensor out = at::empty({rows, d}, x.options());
  planrl_kernels::attention_rows(x.data_ptr<float>(), b.data_ptr<float>(), rows / steps, steps, heads,
                                 d / heads, out.data_ptr<float>());
  return out;
}

// LayerNorm(x + residual + shift) per row, with the norm's weight and bias: a post-norm layer's
// "linear bias, residual, norm" in one pass.
at::Tensor add_layer_norm(const at::Tensor& x, const at::Tensor& residual, const at::Tensor& shift,
                          const at::Tensor& weight, const at::Tensor& bias, double eps) {
  check_rows(x, "add_layer_norm(x)");
  check_rows(residual, "add_layer_norm(residual)");
  TORCH_CHECK(residual.sizes() == x.sizes(), "add_layer_norm: residual must have the shape of x");
  const int64_t rows = x.size(0), d = x.size(1);
  check_vector(shift, d, "add_layer_norm(shift)");
  check_vector(weight, d, "add_layer_norm(weight)");
  check_vector(bias, d, "add_layer_norm(bias)");
  const at::Tensor xs = x.contiguous(), rs = residual.contiguous(), sh = shift.contiguous();
  const at::Tensor w = weight.contiguous(), b = bias.contiguous();
  at::Tensor out = at::empty({rows, d}, x.options());
  planrl_kernels::add_layer_norm_rows(xs.data_ptr<float>(), rs.data_ptr<float>(), sh.data_ptr<float>(),
                                      w.data_ptr<float>(), b.data_ptr<float>(), static_cast<float>(eps), rows,
                                      d, out.data_ptr<float>());
  return out;
}

// x = max(x + bias, 0) in place, row by row: a linear layer's bias and ReLU in one pass.
at::Tensor& bias_relu_(at::Tensor& x, const at::Tensor& bias) {
  check_rows(x, "bias_relu_(x)");
  TORCH_CHECK(x.is_contiguous(), "bias_relu_: x must be contiguous");
  const int64_t rows = x.size(0), d = x.size(1);
  check_vector(bias, d, "bias_relu_(bias)");
  const at::Tensor b = bias.contiguous();
  planrl_kernels::bias_relu_rows(x.data_ptr<float>(), b.data_ptr<float>(), rows, d);
  return x;
}

}  // namespace

TORCH_LIBRARY(planrl, m) {
  m.def("small_attention(Tensor qkv, Tensor bias, int steps, int heads) -> Tensor");
  m.def("add_layer_norm(Tensor x, Tensor residual, Tensor shift, Tensor weight, Tensor bias, float eps) -> Tensor");
  m.def("bias_relu_(Tensor(a!) x, Tensor bias) -> Tensor(a!)");
  m.def(
      "lean_chain(Tensor noise, Tensor coef, Tensor[] gates, Tensor[] shifts, Tensor[] concat_weights, "
      "Tensor[] layers, int heads, float[] eps) -> Tensor");
}
TORCH_LIBRARY_IMPL(planrl, CPU, m) {
  m.impl("small_attention", &small_attention);
  m.impl("add_layer_norm", &add_layer_norm);
  m.impl("bias_relu_", &bias_relu_);
}
