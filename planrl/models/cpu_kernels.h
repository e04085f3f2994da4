// The row kernels of cpu_kernels.cpp on raw float32 rows, for the ops there and in lean_chain.cpp.
#pragma once

#include <cstdint>

namespace planrl_kernels {

// Self-attention of scenes x steps rows of qkv (3 x heads x hd wide, [q | k | v], before its bias)
// into out (scenes x steps, heads x hd).
void attention_rows(const float* qkv, const float* bias, int64_t scenes, int64_t steps, int64_t heads,
                    int64_t hd, float* out);

// out = LayerNorm(x + residual + shift) with weight and bias, per row of d; out may be residual.
void add_layer_norm_rows(const float* x, const float* residual, const float* shift, const float* weight,
                         const float* bias, float eps, int64_t rows, int64_t d, float* out);

// x = max(x + bias, 0), per row of d.
void bias_relu_rows(float* x, const float* bias, int64_t rows, int64_t d);

}  // namespace planrl_kernels
