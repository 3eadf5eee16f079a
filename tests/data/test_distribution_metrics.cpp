// FID, diversity and multimodality on sets with known answers.
#include <gtest/gtest.h>

#include <cmath>

#include "data/distribution_metrics.h"

namespace pm {
namespace {

Tensor gaussian(int64_t n, int64_t d, double shift, double scale, uint64_t seed) {
  Generator g(seed);
  Tensor x = Tensor::randn(Shape{n, d}, g);
  for (int64_t i = 0; i < x.numel(); ++i) x.data()[i] = static_cast<float>(x.data()[i] * scale + shift);
  return x;
}

TEST(DistributionMetrics, EigenDecompositionReconstructs) {
  const int64_t d = 5;
  std::vector<double> a(d * d);
  Generator g(1);
  Tensor r = Tensor::randn(Shape{d, d}, g);
  for (int64_t i = 0; i < d; ++i)
    for (int64_t j = 0; j < d; ++j) a[i * d + j] = r.data()[i * d + j] + r.data()[j * d + i];
  std::vector<double> w, v;
  data::symmetric_eigen(a, d, w, v);
  for (int64_t i = 0; i < d; ++i)
    for (int64_t j = 0; j < d; ++j) {
      double s = 0;
      for (int64_t k = 0; k < d; ++k) s += v[i * d + k] * w[k] * v[j * d + k];
      EXPECT_NEAR(s, a[i * d + j], 1e-10);
    }
}

TEST(DistributionMetrics, FrechetDistanceKnownAnswers) {
  // Same distribution: ≈ 0 (sampling noise of the fitted moments, O(D²/N)).
  EXPECT_NEAR(data::frechet_distance(gaussian(4000, 4, 0, 1, 1), gaussian(4000, 4, 0, 1, 2)), 0.0, 0.02);
  // A shift of 2 in each of 4 dims: |Δμ|² = 16.
  EXPECT_NEAR(data::frechet_distance(gaussian(4000, 4, 0, 1, 1), gaussian(4000, 4, 2, 1, 2)), 16.0, 0.3);
  // Scales 1 and 3 in 4 dims: Tr(I + 9I − 2·3I) = 4·(1 + 9 − 6) = 16.
  EXPECT_NEAR(data::frechet_distance(gaussian(4000, 4, 0, 1, 1), gaussian(4000, 4, 0, 3, 2)), 16.0, 0.8);
  // Exactly symmetric in its arguments.
  Tensor a = gaussian(100, 3, 0, 1, 3), b = gaussian(120, 3, 1, 2, 4);
  EXPECT_NEAR(data::frechet_distance(a, b), data::frechet_distance(b, a), 1e-9);
  EXPECT_THROW(data::frechet_distance(a, gaussian(10, 4, 0, 1, 5)), Error);
}

TEST(DistributionMetrics, DiversityAndMultimodality) {
  // Two points 5 apart: every pair of distinct rows is at distance 5.
  Tensor two = Tensor::from_vector(Shape{2, 2}, {0, 0, 3, 4});
  Generator g(1);
  EXPECT_DOUBLE_EQ(data::diversity(two, 300, g), 5.0);
  // Standard normal in D dims: E|x − y| ≈ sqrt(2D) for large D.
  EXPECT_NEAR(data::diversity(gaussian(2000, 64, 0, 1, 2), 3000, g), std::sqrt(128.0), 0.3);
  // Groups with spread 0 and 5: multimodality is their mean, 2.5.
  Tensor groups = Tensor::from_vector(Shape{2, 2, 2}, {1, 1, 1, 1, 0, 0, 3, 4});
  EXPECT_DOUBLE_EQ(data::multimodality(groups, 10, g), 2.5);
}

}  // namespace
}  // namespace pm
