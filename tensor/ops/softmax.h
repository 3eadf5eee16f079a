// Softmax (softmax.cpp), fused; the forward keeps the probabilities for its backward.
#pragma once

#include "tensor/tensor.h"

namespace pm {

Tensor softmax(const Tensor& x, int dim = -1);
Tensor log_softmax(const Tensor& x, int dim = -1);

}  // namespace pm
