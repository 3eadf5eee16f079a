// Test helper: how far a tensor is from a reference, as the parity tests measure it.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "tensor/tensor.h"

namespace pm::testing {

// max |got - want| / max |want| (a shape mismatch fails the test and returns infinity).
inline double normwise_error(const Tensor& got, const Tensor& want) {
  EXPECT_EQ(got.shape(), want.shape());
  if (got.shape() != want.shape()) return INFINITY;
  double err = 0.0, ref = 1e-30;
  for (int64_t i = 0; i < got.numel(); ++i) {
    err = std::max(err, std::abs(static_cast<double>(got.data()[i]) - want.data()[i]));
    ref = std::max(ref, std::abs(static_cast<double>(want.data()[i])));
  }
  return err / ref;
}

}  // namespace pm::testing
