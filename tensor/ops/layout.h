// Layout ops (layout.cpp): reshape, permute, concat, slicing, padding, index_select, gather.
// reshape and narrow on dim 0 are views (tensor.h); every other op here copies.
#pragma once

#include <utility>
#include <vector>

#include "tensor/tensor.h"

namespace pm {

// Reshape with one optional -1 dim inferred.
Tensor reshape(const Tensor& x, const std::vector<int64_t>& dims);
Tensor unsqueeze(const Tensor& x, int dim);
Tensor squeeze(const Tensor& x, int dim);  // dim must have size 1
Tensor flatten(const Tensor& x, int start_dim = 0, int end_dim = -1);

Tensor permute(const Tensor& x, const std::vector<int>& order);
Tensor transpose(const Tensor& x, int dim0, int dim1);
Tensor concat(const std::vector<Tensor>& xs, int dim);
std::vector<Tensor> split(const Tensor& x, const std::vector<int64_t>& sizes, int dim);
Tensor narrow(const Tensor& x, int dim, int64_t start, int64_t length);
// PyTorch's x[..., start:end:step, ...] along one dim (step > 0; end clamped to the size).
Tensor slice(const Tensor& x, int dim, int64_t start, int64_t end, int64_t step = 1);
// F.pad: pads[0], pads[1] are (before, after) for the last dim, pads[2], pads[3] for the one
// before it, and so on. Negative pads are not allowed.
Tensor pad(const Tensor& x, const std::vector<int64_t>& pads, float value = 0.0f);

// Rows of x along `dim` at the given indices (1-D). Backward scatters (adds) into those rows.
Tensor index_select(const Tensor& x, int dim, const IndexTensor& index);
// weight[index]: (N, D) table, index of any shape -> index.shape + (D). The embedding lookup.
Tensor embedding(const Tensor& weight, const IndexTensor& index);
// torch.gather: out[i][j][k] = x[index[i][j][k]][j][k] for dim 0, etc.; index has x's ndim.
Tensor gather(const Tensor& x, int dim, const IndexTensor& index);

}  // namespace pm
