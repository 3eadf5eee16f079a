// See distribution_metrics.h.
#include "data/distribution_metrics.h"

#include <algorithm>
#include <cmath>

#include "tensor/check.h"

namespace pm::data {

namespace {
uint64_t below(Generator& rng, uint64_t n) { return rng.next_u64() % n; }  // n is small: the bias is < 2^-50

double row_distance(const Tensor& x, int64_t i, int64_t j) {
  const int64_t D = x.size(-1);
  double s = 0;
  for (int64_t k = 0; k < D; ++k) {
    const double d = static_cast<double>(x.data()[i * D + k]) - x.data()[j * D + k];
    s += d * d;
  }
  return std::sqrt(s);
}

// C = A·B for (d, d) row-major matrices.
std::vector<double> matmul(const std::vector<double>& a, const std::vector<double>& b, int64_t d) {
  std::vector<double> c(d * d, 0.0);
  for (int64_t i = 0; i < d; ++i)
    for (int64_t k = 0; k < d; ++k) {
      const double v = a[i * d + k];
      for (int64_t j = 0; j < d; ++j) c[i * d + j] += v * b[k * d + j];
    }
  return c;
}
}  // namespace

void mean_cov(const Tensor& x, std::vector<double>& mean, std::vector<double>& cov) {
  PM_CHECK(x.ndim() == 2 && x.size(0) >= 2, "mean_cov: expected (N >= 2, D) vectors, got ", x.shape());
  const int64_t N = x.size(0), D = x.size(1);
  mean.assign(D, 0.0);
  for (int64_t n = 0; n < N; ++n)
    for (int64_t k = 0; k < D; ++k) mean[k] += x.data()[n * D + k];
  for (double& m : mean) m /= static_cast<double>(N);
  cov.assign(D * D, 0.0);
  std::vector<double> c(D);
  for (int64_t n = 0; n < N; ++n) {
    for (int64_t k = 0; k < D; ++k) c[k] = x.data()[n * D + k] - mean[k];
    for (int64_t i = 0; i < D; ++i)
      for (int64_t j = 0; j < D; ++j) cov[i * D + j] += c[i] * c[j];
  }
  for (double& v : cov) v /= static_cast<double>(N - 1);
}

void symmetric_eigen(std::vector<double> a, int64_t d, std::vector<double>& values, std::vector<double>& vectors) {
  vectors.assign(d * d, 0.0);
  for (int64_t i = 0; i < d; ++i) vectors[i * d + i] = 1.0;
  for (int sweep = 0; sweep < 100; ++sweep) {
    double off = 0;
    for (int64_t p = 0; p < d; ++p)
      for (int64_t q = p + 1; q < d; ++q) off += a[p * d + q] * a[p * d + q];
    if (off < 1e-30) break;
    for (int64_t p = 0; p < d; ++p)
      for (int64_t q = p + 1; q < d; ++q) {
        const double apq = a[p * d + q];
        if (std::abs(apq) < 1e-300) continue;
        // The rotation that zeroes a[p][q] (Golub & Van Loan, the symmetric Schur decomposition).
        const double tau = (a[q * d + q] - a[p * d + p]) / (2 * apq);
        const double t = (tau >= 0 ? 1.0 : -1.0) / (std::abs(tau) + std::sqrt(1 + tau * tau));
        const double c = 1 / std::sqrt(1 + t * t), s = t * c;
        for (int64_t k = 0; k < d; ++k) {  // A ← A·J
          const double akp = a[k * d + p], akq = a[k * d + q];
          a[k * d + p] = c * akp - s * akq;
          a[k * d + q] = s * akp + c * akq;
        }
        for (int64_t k = 0; k < d; ++k) {  // A ← Jᵀ·A
          const double apk = a[p * d + k], aqk = a[q * d + k];
          a[p * d + k] = c * apk - s * aqk;
          a[q * d + k] = s * apk + c * aqk;
        }
        for (int64_t k = 0; k < d; ++k) {  // V ← V·J
          const double vkp = vectors[k * d + p], vkq = vectors[k * d + q];
          vectors[k * d + p] = c * vkp - s * vkq;
          vectors[k * d + q] = s * vkp + c * vkq;
        }
      }
  }
  values.resize(d);
  for (int64_t i = 0; i < d; ++i) values[i] = a[i * d + i];
}

double frechet_distance(const Tensor& a, const Tensor& b) {
  PM_CHECK(a.ndim() == 2 && b.ndim() == 2 && a.size(1) == b.size(1), "frechet_distance: expected (N, D) and (M, D) "
           "with one D, got ", a.shape(), " and ", b.shape());
  const int64_t d = a.size(1);
  std::vector<double> ma, ca, mb, cb;
  mean_cov(a, ma, ca);
  mean_cov(b, mb, cb);
  double dist = 0;
  for (int64_t k = 0; k < d; ++k) dist += (ma[k] - mb[k]) * (ma[k] - mb[k]);
  double trace = 0;
  for (int64_t k = 0; k < d; ++k) trace += ca[k * d + k] + cb[k * d + k];
  // Σa^½ from Σa's eigen-decomposition, then the eigenvalues of Σa^½ Σb Σa^½.
  std::vector<double> w, v;
  symmetric_eigen(ca, d, w, v);
  std::vector<double> root(d * d, 0.0);
  for (int64_t i = 0; i < d; ++i)
    for (int64_t j = 0; j < d; ++j)
      for (int64_t k = 0; k < d; ++k) root[i * d + j] += v[i * d + k] * std::sqrt(std::max(w[k], 0.0)) * v[j * d + k];
  std::vector<double> m = matmul(matmul(root, cb, d), root, d), mw, mv;
  for (int64_t i = 0; i < d; ++i)  // symmetrise away round-off
    for (int64_t j = i + 1; j < d; ++j) m[i * d + j] = m[j * d + i] = 0.5 * (m[i * d + j] + m[j * d + i]);
  symmetric_eigen(m, d, mw, mv);
  double tr_sqrt = 0;
  for (double e : mw) tr_sqrt += std::sqrt(std::max(e, 0.0));
  return dist + trace - 2 * tr_sqrt;
}

double diversity(const Tensor& x, int64_t pairs, Generator& rng) {
  PM_CHECK(x.ndim() == 2 && x.size(0) >= 2 && pairs > 0, "diversity: expected (N >= 2, D) vectors and pairs > 0, got ",
           x.shape(), " and ", pairs);
  const uint64_t n = static_cast<uint64_t>(x.size(0));
  double s = 0;
  for (int64_t p = 0; p < pairs; ++p) {
    const int64_t i = static_cast<int64_t>(below(rng, n));
    int64_t j = static_cast<int64_t>(below(rng, n - 1));
    j += j >= i;  // distinct from i
    s += row_distance(x, i, j);
  }
  return s / static_cast<double>(pairs);
}

double multimodality(const Tensor& x, int64_t pairs, Generator& rng) {
  PM_CHECK(x.ndim() == 3 && x.size(1) >= 2 && pairs > 0, "multimodality: expected (G, R >= 2, D) and pairs > 0, got ",
           x.shape(), " and ", pairs);
  const int64_t G = x.size(0), R = x.size(1), D = x.size(2);
  double total = 0;
  for (int64_t g = 0; g < G; ++g) {
    const Tensor group = Tensor::from_vector(Shape{R, D}, std::vector<float>(x.data() + g * R * D, x.data() + (g + 1) * R * D));
    total += diversity(group, pairs, rng);
  }
  return total / static_cast<double>(G);
}

}  // namespace pm::data
