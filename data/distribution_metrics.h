// Metrics over sets of embedding vectors (the evaluator's feature space, spec §8): the Fréchet
// distance (FID), diversity and multimodality. Computed in double.
#pragma once

#include <cstdint>
#include <vector>

#include "tensor/random.h"
#include "tensor/tensor.h"

namespace pm::data {

// Mean (D) and covariance (D, D) of the rows of x (N, D), covariance with N − 1 (numpy's np.cov).
void mean_cov(const Tensor& x, std::vector<double>& mean, std::vector<double>& cov);

// Fréchet distance between Gaussians fitted to a (N, D) and b (M, D):
// |μa − μb|² + Tr(Σa + Σb − 2 (Σa Σb)^½), with the trace of the square root taken from the
// eigenvalues of the symmetric Σa^½ Σb Σa^½ (negative round-off clipped to 0).
double frechet_distance(const Tensor& a, const Tensor& b);

// Mean Euclidean distance between `pairs` random pairs of rows (the original draws 300).
double diversity(const Tensor& x, int64_t pairs, Generator& rng);

// Mean distance between `pairs` random pairs within each group (rows of one prompt), averaged
// over groups; x (G, R, D) holds R samples for each of G prompts (the original: R = 30, pairs 10).
double multimodality(const Tensor& x, int64_t pairs, Generator& rng);

// Eigenvalues and eigenvectors of a symmetric (D, D) matrix (cyclic Jacobi). `vectors` gets the
// eigenvectors as columns. Exposed for tests.
void symmetric_eigen(std::vector<double> a, int64_t d, std::vector<double>& values, std::vector<double>& vectors);

}  // namespace pm::data
