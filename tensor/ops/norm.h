// Layer normalisation over the last dim (norm.cpp), fused forward and backward.
#pragma once

#include "tensor/tensor.h"

namespace pm {

// (x - mean) * rstd * weight + bias over the last dim D; weight, bias (D) may be undefined.
// The forward keeps mean and rstd (one per row) for its backward.
Tensor layer_norm(const Tensor& x, const Tensor& weight, const Tensor& bias, float eps = 1e-5f);

}  // namespace pm
