// Ops that draw random numbers (random_ops.cpp).
#pragma once

#include "tensor/random.h"
#include "tensor/tensor.h"

namespace pm {

// Inverted dropout: zeroes each element with probability p and scales the rest by 1/(1-p).
// Identity when !training or p == 0. The mask is drawn from gen and saved for the backward.
Tensor dropout(const Tensor& x, float p, bool training, Generator& gen);

}  // namespace pm
