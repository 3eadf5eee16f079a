// Losses (loss.cpp), fused forward and backward.
#pragma once

#include "tensor/tensor.h"

namespace pm {

// mean((pred - target)^2) over all elements, shape [].
Tensor mse_loss(const Tensor& pred, const Tensor& target);
// sum(mask * (pred - target)^2) / sum(mask broadcast to pred's shape), shape []; mask broadcasts
// to pred and gets no gradient. A mask that is all zero gives 0.
Tensor masked_mse_loss(const Tensor& pred, const Tensor& target, const Tensor& mask);

}  // namespace pm
