// A whole DDIM plan of TransformerConcatLinear.lean in one op: at batch 1 a plan on the traced graph
// spends more time dispatching its ~350 calls than computing, and here each step is a few matrix
// products into buffers allocated once plus the row kernels of cpu_kernels.cpp. Called by
// planrl/models/realtime.py (_PlanGraph.chain) with the per-plan gates of lean_conditions.
#include <ATen/Functions.h>
#include <ATen/core/Tensor.h>
#include <torch/library.h>

#include "cpu_kernels.h"

#include <algorithm>
#include <cstdint>
#include <vector>

namespace {

void check_float_cpu(const at::Tensor& t, const char* what) {
  TORCH_CHECK(t.scalar_type() == at::kFloat && t.device().is_cpu(), "lean_chain: every ", what,
              " must be float32 on the CPU");
}

// out = y * gate + shift over rows of y (scenes x steps, width); gate per scene, shift per scene or per row
void gated(const float* y, const float* gate, const float* shift, bool shift_per_row, int64_t rows,
           int64_t steps, int64_t width, float* out) {
  for (int64_t r = 0; r < rows; ++r) {
    const float* g = gate + (r / steps) * width;
    const float* s = shift + (shift_per_row ? r : r / steps) * width;
    const float* yr = y + r * width;
    float* o = out + r * width;
#pragma omp simd
    for (int64_t c = 0; c < width; ++c) o[c] = yr[c] * g[c] + s[c];
  }
}

// noise (K+1, B, T, P): x_K, then each step's z. coef (K, 3): a, b, std of x = a x + b eps + std z.
// gates, shifts: the 4 gated layers' (K, B, 1, out) and (K, B, 1 or T, out) from lean_conditions.
// concat_weights: their transposed weights (in, out). layers: per encoder layer, 12 tensors: in_proj
// weight^T and bias, out_proj weight^T and bias, norm1 weight and bias, linear1 weight^T and bias,
// linear2 weight^T and bias, norm2 weight and bias. eps: the two norms' eps per layer.
at::Tensor lean_chain(const at::Tensor& noise, const at::Tensor& coef, at::TensorList gates,
                      at::TensorList shifts, at::TensorList concat_weights, at::TensorList layers,
                      int64_t heads, at::ArrayRef<double> eps) {
  TORCH_CHECK(noise.dim() == 4 && noise.scalar_type() == at::kFloat && noise.device().is_cpu(),
              "lean_chain: noise must be a (K + 1, B, T, P) float32 CPU tensor");
  TORCH_CHECK(gates.size() == 4 && shifts.size() == 4 && concat_weights.size() == 4,
              "lean_chain: 4 gated layers expected");
  TORCH_CHECK(layers.size() % 12 == 0 && eps.size() * 6 == layers.size(),
              "lean_chain: 12 tensors and 2 eps per encoder layer expected");
  const int64_t steps_k = noise.size(0) - 1, scenes = noise.size(1), t = noise.size(2), p = noise.size(3);
  const int64_t rows = scenes * t;
  TORCH_CHECK(steps_k >= 0 && coef.dim() == 2 && coef.size(0) == steps_k && coef.size(1) == 3,
              "lean_chain: coef must be (K, 3)");
  check_float_cpu(coef, "coef");
  // every shape the loops below read by pointer, so that a wrong call errors instead of reading past a buffer
  std::vector<at::Tensor> g, s, wt;
  int64_t width_in = p;
  for (int64_t i = 0; i < 4; ++i) {
    wt.push_back(concat_weights[i].contiguous());
    check_float_cpu(wt[i], "concat weight");
    TORCH_CHECK(wt[i].dim() == 2 && wt[i].size(0) == width_in,
                "lean_chain: gated layer ", i, "'s transposed weight must be (", width_in, ", out)");
    const int64_t width = wt[i].size(1);
    width_in = width;
    g.push_back(gates[i].contiguous());
    s.push_back(shifts[i].contiguous());
    check_float_cpu(g[i], "gate");
    check_float_cpu(s[i], "shift");
    TORCH_CHECK(g[i].sizes() == at::IntArrayRef({steps_k, scenes, 1, width}),
                "lean_chain: gate ", i, " must be (K, B, 1, ", width, ")");
    // the first layer's shift carries the positional encoding: one row per step (lean_conditions)
    const int64_t shift_rows = i == 0 ? t : 1;
    TORCH_CHECK(s[i].sizes() == at::IntArrayRef({steps_k, scenes, shift_rows, width}),
                "lean_chain: shift ", i, " must be (K, B, ", shift_rows, ", ", width, ") as lean_conditions gives");
  }
  TORCH_CHECK(width_in == p, "lean_chain: the last gated layer must give the ", p, " point coordinates");
  const int64_t d = wt[0].size(1), n_layers = static_cast<int64_t>(layers.size() / 12);
  TORCH_CHECK(heads > 0 && d % heads == 0, "lean_chain: d_model must be a multiple of heads");
  TORCH_CHECK(wt[1].size(0) == d, "lean_chain: the encoder's width must be the first layer's output");
  std::vector<at::Tensor> w;
  int64_t ffn = 0;
  for (int64_t l = 0; l < n_layers; ++l) {
    const int64_t f = layers[12 * l + 6].dim() == 2 ? layers[12 * l + 6].size(1) : -1;
    ffn = std::max(ffn, f);
    const std::vector<std::vector<int64_t>> shapes = {{d, 3 * d}, {3 * d}, {d, d}, {d}, {d}, {d},
                                                      {d, f},     {f},     {f, d}, {d}, {d}, {d}};
    for (int64_t j = 0; j < 12; ++j) {
      const at::Tensor& tensor = layers[12 * l + j];
      check_float_cpu(tensor, "layer tensor");
      TORCH_CHECK(f > 0 && tensor.sizes() == at::IntArrayRef(shapes[j]), "lean_chain: encoder layer ", l,
                  " tensor ", j, " has shape ", tensor.sizes(), ", expected ", at::IntArrayRef(shapes[j]));
      w.push_back(tensor.contiguous());
    }
  }
  const at::Tensor z = noise.contiguous(), c = coef.contiguous();
  const auto opts = z.options();
  at::Tensor x = z[0].reshape({rows, p}).clone(), h = at::empty({rows, d}, opts);
  at::Tensor qkv = at::empty({rows, 3 * d}, opts), att = at::empty({rows, d}, opts);
  at::Tensor proj = at::empty({rows, d}, opts), wide = at::empty({rows, ffn}, opts);
  std::vector<at::Tensor> prod, out;  // the three gated output layers' products and outputs
  for (int64_t i = 1; i < 4; ++i) {
    prod.push_back(at::empty({rows, wt[i].size(1)}, opts));
    out.push_back(at::empty({rows, wt[i].size(1)}, opts));
  }
  const float* pc = c.data_ptr<float>();
  const float* pz = z.data_ptr<float>();
  // step k's slice of gated layer i: its gate, its shift and whether the shift has a row per step
  auto apply = [&](int64_t i, int64_t k, const at::Tensor& product, at::Tensor& result) {
    const int64_t width = wt[i].size(1);
    const bool per_row = i == 0;
    gated(product.data_ptr<float>(), g[i].data_ptr<float>() + k * scenes * width,
          s[i].data_ptr<float>() + k * (per_row ? rows : scenes) * width, per_row, rows, t, width,
          result.data_ptr<float>());
  };
  for (int64_t k = 0; k < steps_k; ++k) {
    at::mm_out(proj, x, wt[0]);
    apply(0, k, proj, h);
    for (size_t l = 0; l < w.size() / 12; ++l) {
      const at::Tensor* lw = w.data() + 12 * l;
      at::mm_out(qkv, h, lw[0]);
      planrl_kernels::attention_rows(qkv.data_ptr<float>(), lw[1].data_ptr<float>(), scenes, t, heads, d / heads,
                                     att.data_ptr<float>());
      at::mm_out(proj, att, lw[2]);
      planrl_kernels::add_layer_norm_rows(proj.data_ptr<float>(), h.data_ptr<float>(), lw[3].data_ptr<float>(),
                                          lw[4].data_ptr<float>(), lw[5].data_ptr<float>(),
                                          static_cast<float>(eps[2 * l]), rows, d, h.data_ptr<float>());
      at::mm_out(wide, h, lw[6]);
      planrl_kernels::bias_relu_rows(wide.data_ptr<float>(), lw[7].data_ptr<float>(), rows, ffn);
      at::mm_out(proj, wide, lw[8]);
      planrl_kernels::add_layer_norm_rows(proj.data_ptr<float>(), h.data_ptr<float>(), lw[9].data_ptr<float>(),
                                          lw[10].data_ptr<float>(), lw[11].data_ptr<float>(),
                                          static_cast<float>(eps[2 * l + 1]), rows, d, h.data_ptr<float>());
    }
    const at::Tensor* y = &h;
    for (int64_t i = 1; i < 4; ++i) {
      at::mm_out(prod[i - 1], *y, wt[i]);
      apply(i, k, prod[i - 1], out[i - 1]);
      y = &out[i - 1];
    }
    // x = a x + b eps + std z_{k+1}
    const float a = pc[3 * k], b = pc[3 * k + 1], sd = pc[3 * k + 2];
    float* px = x.data_ptr<float>();
    const float *pe = y->data_ptr<float>(), *zk = pz + (k + 1) * rows * p;
    const int64_t n = rows * p;
#pragma omp simd
    for (int64_t i = 0; i < n; ++i) px[i] = a * px[i] + b * pe[i] + sd * zk[i];
  }
  return x.view({scenes, t, p});
}

}  // namespace

TORCH_LIBRARY_IMPL(planrl, CPU, m) { m.impl("lean_chain", &lean_chain); }
