// Reductions (reduce.cpp). Each output element is reduced in a fixed order, so results do not
// depend on the thread count.
#pragma once

#include <vector>

#include "tensor/tensor.h"

namespace pm {

// Sum over `dims` (negative dims count from the end; empty means all dims).
Tensor sum(const Tensor& x, const std::vector<int>& dims, bool keepdim = false);
Tensor sum(const Tensor& x);  // all dims, shape []
Tensor mean(const Tensor& x, const std::vector<int>& dims, bool keepdim = false);
Tensor mean(const Tensor& x);
// Max over one dim. The gradient goes to the first maximal element (as PyTorch's max(dim)).
Tensor max(const Tensor& x, int dim, bool keepdim = false);
// The index of that first maximum, as an index tensor of the reduced shape.
IndexTensor argmax(const Tensor& x, int dim, bool keepdim = false);

// Sums `g` down to `shape`, undoing a broadcast (leading dims dropped, size-1 dims summed).
// Recorded on the tape like any op. Used by the backward of every broadcasting op.
Tensor sum_to(const Tensor& g, const Shape& shape);
// Broadcasts x to `shape` (materialised); its backward is sum_to.
Tensor broadcast_to(const Tensor& x, const Shape& shape);

}  // namespace pm
