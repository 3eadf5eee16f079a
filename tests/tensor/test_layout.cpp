// Layout ops (tensor/ops/layout.h): forward values against index arithmetic written out here,
// gradients through the one gradcheck helper, and the errors users see.
// Every layout op is linear in its input, so central differences are exact up to float rounding
// of x ± eps; the default tolerances hold with a wide margin.
#include <gtest/gtest.h>

#include <numeric>
#include <string>

#include "support/expect.h"
#include "support/gradcheck.h"
#include "tensor/autograd.h"
#include "tensor/ops/layout.h"
#include "tensor/parallel.h"

namespace pm {
namespace {

using testing::expect_error;

using testing::gradcheck;
using testing::rand_input;


std::vector<int64_t> strides_of(const Shape& s) {
  std::vector<int64_t> st(s.ndim());
  int64_t acc = 1;
  for (int d = s.ndim() - 1; d >= 0; --d) st[d] = acc, acc *= s[d];
  return st;
}

// The multi-index of row-major position `flat` in shape s.
std::vector<int64_t> unravel(int64_t flat, const Shape& s) {
  std::vector<int64_t> idx(s.ndim());
  for (int d = s.ndim() - 1; d >= 0; --d) idx[d] = flat % s[d], flat /= s[d];
  return idx;
}

// permute by its definition: out[i_0, ..., i_n] = x at in-index i with i[order[k]] = i_k.
std::vector<float> permute_naive(const Tensor& x, const std::vector<int>& order) {
  Shape out_shape;
  for (int o : order) out_shape.push_back(x.size(o));
  const auto in_st = strides_of(x.shape());
  std::vector<float> out(out_shape.numel());
  for (int64_t f = 0; f < out_shape.numel(); ++f) {
    const auto idx = unravel(f, out_shape);
    int64_t at = 0;
    for (size_t k = 0; k < order.size(); ++k) at += idx[k] * in_st[order[k]];
    out[f] = x.data()[at];
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// reshape family

TEST(Layout, ReshapeInfersMinusOne) {
  Tensor x = Tensor::arange(24);
  Tensor y = reshape(x, {2, -1, 4});
  EXPECT_EQ(y.shape(), (Shape{2, 3, 4}));
  EXPECT_TRUE(y.shares_storage(x));
  EXPECT_EQ(y.data()[23], 23.0f);
  EXPECT_EQ(reshape(x, {-1}).shape(), (Shape{24}));
  EXPECT_EQ(reshape(Tensor::zeros(Shape{0, 3}), {-1, 3}).shape(), (Shape{0, 3}));
}

TEST(Layout, ReshapeErrors) {
  Tensor x = Tensor::arange(24);
  expect_error([&] { reshape(x, {-1, -1}); }, {"at most one -1", "positions 0 and 1"});
  expect_error([&] { reshape(x, {5, -1}); }, {"multiple of 5", "24"});
  expect_error([&] { reshape(x, {5, 5}); }, {"[24]", "[5, 5]"});
  expect_error([&] { reshape(x, {-2, 12}); }, {"got -2"});
}

TEST(Layout, UnsqueezeSqueezeFlattenShapes) {
  Tensor x = Tensor::arange(30).reshape(Shape{2, 3, 5});
  EXPECT_EQ(unsqueeze(x, 0).shape(), (Shape{1, 2, 3, 5}));
  EXPECT_EQ(unsqueeze(x, 3).shape(), (Shape{2, 3, 5, 1}));
  EXPECT_EQ(unsqueeze(x, -1).shape(), (Shape{2, 3, 5, 1}));
  EXPECT_EQ(unsqueeze(x, -4).shape(), (Shape{1, 2, 3, 5}));
  EXPECT_EQ(squeeze(unsqueeze(x, 1), 1).shape(), x.shape());
  EXPECT_EQ(flatten(x).shape(), (Shape{30}));
  EXPECT_EQ(flatten(x, 1).shape(), (Shape{2, 15}));
  EXPECT_EQ(flatten(x, 0, 1).shape(), (Shape{6, 5}));
  EXPECT_EQ(flatten(x, 1, 1).shape(), x.shape());
  EXPECT_EQ(flatten(Tensor::scalar(4.0f)).shape(), (Shape{1}));
  EXPECT_EQ(flatten(x, 1).data()[17], 17.0f);
  expect_error([&] { squeeze(x, 1); }, {"size 1", "got 3"});
  expect_error([&] { unsqueeze(x, 4); }, {"[-4, 3]", "got 4"});
  expect_error([&] { flatten(x, 2, 1); }, {"start_dim <= end_dim"});
}

TEST(Layout, ReshapeFamilyGradcheck) {
  Tensor x = rand_input(Shape{3, 17}, 1);
  EXPECT_TRUE(gradcheck(
      [](const std::vector<Tensor>& in) {
        Tensor t = unsqueeze(reshape(in[0], {17, -1}), 1);  // (17, 1, 3)
        return flatten(squeeze(t, 1), 0);                    // (51)
      },
      {x}));
}

// ---------------------------------------------------------------------------------------------
// permute / transpose

TEST(Layout, PermuteMatchesIndexArithmetic) {
  struct Case {
    Shape shape;
    std::vector<int> order;
  };
  const std::vector<Case> cases = {
      {{2, 3, 17, 5}, {0, 2, 1, 3}},     // (B,T,H,E) -> (B,H,T,E): contiguous rows
      {{3, 17, 33}, {0, 2, 1}},          // a batch of transposes
      {{33, 17}, {1, 0}},                // a plain transpose, tails on both tile axes
      {{3, 17, 33}, {2, 0, 1}},          // the inner dim moves to the front
      {{2, 1, 3, 1, 5}, {4, 3, 0, 2, 1}},  // size-1 dims
      {{2, 3, 4, 5, 3}, {3, 1, 4, 0, 2}},  // a 5-d shuffle
      {{129, 3}, {1, 0}},
      {{1, 129}, {1, 0}},                // only a size-1 dim moves: a straight copy
      {{4, 5, 6}, {0, 1, 2}},            // identity
      {{2, 3, 4, 5}, {1, 0, 3, 2}},      // two independent swaps
  };
  Generator gen(3);
  for (const Case& c : cases) {
    Tensor x = Tensor::randn(c.shape, gen);
    Tensor y = permute(x, c.order);
    Shape expect_shape;
    for (int o : c.order) expect_shape.push_back(c.shape[o]);
    EXPECT_EQ(y.shape(), expect_shape) << c.shape;
    EXPECT_EQ(y.to_vector(), permute_naive(x, c.order)) << c.shape;
  }
}

TEST(Layout, PermuteEdgeShapes) {
  EXPECT_EQ(permute(Tensor::scalar(3.0f), {}).item(), 3.0f);
  Tensor e = permute(Tensor::zeros(Shape{0, 3, 2}), {2, 0, 1});
  EXPECT_EQ(e.shape(), (Shape{2, 0, 3}));
  EXPECT_EQ(permute(Tensor::arange(6).reshape(Shape{2, 3}), {-1, -2}).to_vector(),
            (std::vector<float>{0, 3, 1, 4, 2, 5}));
}

TEST(Layout, PermuteLargeRunsParallelAndMatches) {
  // Large enough for several parallel chunks on both paths.
  Generator gen(4);
  Tensor x = Tensor::randn(Shape{4, 130, 8, 33}, gen);
  EXPECT_EQ(permute(x, {0, 2, 1, 3}).to_vector(), permute_naive(x, {0, 2, 1, 3}));
  EXPECT_EQ(permute(x, {0, 3, 1, 2}).to_vector(), permute_naive(x, {0, 3, 1, 2}));
}

TEST(Layout, PermuteAndTransposeGradcheck) {
  for (const std::vector<int>& order : std::vector<std::vector<int>>{{0, 2, 1, 3}, {3, 0, 2, 1}, {1, 0, 2, 3}}) {
    Tensor x = rand_input(Shape{3, 5, 17, 2}, 5);
    EXPECT_TRUE(gradcheck([&](const std::vector<Tensor>& in) { return permute(in[0], order); }, {x}));
  }
  Tensor y = rand_input(Shape{17, 33}, 6);
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return transpose(in[0], 0, -1); }, {y}));
}

TEST(Layout, TransposeValues) {
  Tensor x = Tensor::arange(6).reshape(Shape{2, 3});
  Tensor t = transpose(x, 0, 1);
  EXPECT_EQ(t.shape(), (Shape{3, 2}));
  EXPECT_EQ(t.to_vector(), (std::vector<float>{0, 3, 1, 4, 2, 5}));
  EXPECT_EQ(transpose(x, 1, 1).to_vector(), x.to_vector());
}

TEST(Layout, PermuteErrors) {
  Tensor x = Tensor::zeros(Shape{2, 3, 4});
  expect_error([&] { permute(x, {0, 1}); }, {"order of 3 dims", "[2, 3, 4]", "got 2"});
  expect_error([&] { permute(x, {0, 1, 1}); }, {"dim 1 twice"});
  expect_error([&] { permute(x, {0, 1, 3}); }, {"dim 3 is out of range"});
}

// ---------------------------------------------------------------------------------------------
// concat / split / narrow

TEST(Layout, ConcatValues) {
  Tensor a = Tensor::arange(6).reshape(Shape{2, 3});
  Tensor b = Tensor::from_vector(Shape{2, 1}, {10, 11});
  EXPECT_EQ(concat({a, b}, 1).to_vector(), (std::vector<float>{0, 1, 2, 10, 3, 4, 5, 11}));
  EXPECT_EQ(concat({a, b}, -1).shape(), (Shape{2, 4}));
  EXPECT_EQ(concat({a, a}, 0).to_vector(), (std::vector<float>{0, 1, 2, 3, 4, 5, 0, 1, 2, 3, 4, 5}));
  Tensor empty = Tensor::zeros(Shape{2, 0});
  EXPECT_EQ(concat({empty, b, empty}, 1).to_vector(), b.to_vector());
}

TEST(Layout, ConcatGradcheckWithReuseAndFrozen) {
  Tensor x = rand_input(Shape{3, 17}, 7);
  Tensor y = rand_input(Shape{3, 2}, 8);
  Tensor frozen = rand_input(Shape{3, 5}, 9, /*trainable=*/false);
  // x appears twice: its gradient is the sum of both slabs.
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return concat({in[0], in[1], in[0], in[2]}, 1); },
                        {x, y, frozen}));
  Tensor z = rand_input(Shape{2, 3, 17}, 10);
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return concat({in[0], in[0]}, 0); }, {z}));
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return concat({in[0], in[0]}, 1); }, {z}));
}

TEST(Layout, ConcatExactReuseGradient) {
  Tensor x = Tensor::ones(Shape{3}).set_requires_grad(true);
  concat({x, x, x}, 0).backward(Tensor::arange(9));
  EXPECT_EQ(x.grad().to_vector(), (std::vector<float>{0 + 3 + 6, 1 + 4 + 7, 2 + 5 + 8}));
}

TEST(Layout, ConcatManyInputs) {
  // More inputs than one tape node takes: grouped, with the same values and gradients.
  std::vector<Tensor> xs;
  for (int i = 0; i < 37; ++i) xs.push_back(rand_input(Shape{2, 1 + i % 3}, 100 + i, i % 5 != 0));
  Tensor out = concat(xs, 1);
  int64_t col = 0;
  for (const Tensor& x : xs) {
    for (int64_t r = 0; r < 2; ++r)
      for (int64_t c = 0; c < x.size(1); ++c)
        ASSERT_EQ(out.data()[r * out.size(1) + col + c], x.data()[r * x.size(1) + c]);
    col += x.size(1);
  }
  EXPECT_EQ(col, out.size(1));
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return concat(in, 1); }, xs));
}

TEST(Layout, ConcatErrors) {
  expect_error([] { concat({}, 0); }, {"at least one"});
  Tensor a = Tensor::zeros(Shape{2, 3}), b = Tensor::zeros(Shape{3, 3});
  expect_error([&] { concat({a, b}, 1); }, {"[2, 3]", "got shape [3, 3]", "every dim but 1"});
  expect_error([&] { concat({a, Tensor::zeros(Shape{2, 3, 1})}, 0); }, {"got shape [2, 3, 1]"});
  expect_error([&] { concat({a, a}, 2); }, {"dim 2 is out of range"});
}

TEST(Layout, SplitValuesAndGradcheck) {
  Tensor x = Tensor::arange(12).reshape(Shape{2, 6});
  auto parts = split(x, {1, 0, 3, 2}, 1);
  ASSERT_EQ(parts.size(), 4u);
  EXPECT_EQ(parts[0].to_vector(), (std::vector<float>{0, 6}));
  EXPECT_EQ(parts[1].shape(), (Shape{2, 0}));
  EXPECT_EQ(parts[2].to_vector(), (std::vector<float>{1, 2, 3, 7, 8, 9}));
  EXPECT_EQ(parts[3].to_vector(), (std::vector<float>{4, 5, 10, 11}));
  Tensor y = rand_input(Shape{3, 33}, 11);
  // Pieces reordered, one dropped: its columns get zero gradient.
  EXPECT_TRUE(gradcheck(
      [](const std::vector<Tensor>& in) {
        auto p = split(in[0], {17, 3, 13}, -1);
        return concat({p[2], p[0]}, 1);
      },
      {y}));
  expect_error([&] { split(x, {2, 3}, 1); }, {"summing to dim 1 of size 6", "got a sum of 5"});
}

TEST(Layout, NarrowGradcheck) {
  Tensor x = rand_input(Shape{3, 17, 5}, 12);
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return narrow(in[0], 1, 3, 9); }, {x}));
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return narrow(in[0], 0, 1, 2); }, {x}));
  EXPECT_EQ(narrow(Tensor::arange(10), 0, 7, 3).to_vector(), (std::vector<float>{7, 8, 9}));
}

// ---------------------------------------------------------------------------------------------
// slice

TEST(Layout, SliceValues) {
  Tensor x = Tensor::arange(10);
  EXPECT_EQ(slice(x, 0, 1, 8, 3).to_vector(), (std::vector<float>{1, 4, 7}));
  EXPECT_EQ(slice(x, 0, 0, 100, 4).to_vector(), (std::vector<float>{0, 4, 8}));  // end clamped
  EXPECT_EQ(slice(x, 0, -3, 10).to_vector(), (std::vector<float>{7, 8, 9}));     // negative start
  EXPECT_EQ(slice(x, 0, 2, -5, 2).to_vector(), (std::vector<float>{2, 4}));      // negative end
  EXPECT_EQ(slice(x, 0, 6, 3).numel(), 0);
  Tensor m = Tensor::arange(12).reshape(Shape{3, 4});
  EXPECT_EQ(slice(m, 1, 1, 4, 2).to_vector(), (std::vector<float>{1, 3, 5, 7, 9, 11}));
  EXPECT_EQ(slice(m, 0, 0, 3, 2).to_vector(), (std::vector<float>{0, 1, 2, 3, 8, 9, 10, 11}));
  expect_error([&] { slice(x, 0, 0, 5, 0); }, {"positive step", "got 0"});
}

TEST(Layout, SliceGradcheck) {
  Tensor x = rand_input(Shape{3, 33, 2}, 13);
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return slice(in[0], 1, 1, 30, 4); }, {x}));
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return slice(in[0], -1, 0, 2, 1); }, {x}));
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return slice(in[0], 0, 0, 3, 2); }, {x}));
}

// ---------------------------------------------------------------------------------------------
// pad

TEST(Layout, PadValuesAtBorders) {
  Tensor x = Tensor::from_vector(Shape{2, 2}, {1, 2, 3, 4});
  Tensor y = pad(x, {1, 2}, -1.0f);  // last dim only
  EXPECT_EQ(y.shape(), (Shape{2, 5}));
  EXPECT_EQ(y.to_vector(), (std::vector<float>{-1, 1, 2, -1, -1, -1, 3, 4, -1, -1}));
  Tensor z = pad(x, {0, 1, 1, 0});  // last dim (0, 1), first dim (1, 0)
  EXPECT_EQ(z.shape(), (Shape{3, 3}));
  EXPECT_EQ(z.to_vector(), (std::vector<float>{0, 0, 0, 1, 2, 0, 3, 4, 0}));
  Tensor w = pad(Tensor::ones(Shape{1, 1, 1}), {1, 1, 1, 1, 1, 1}, 0.5f);
  EXPECT_EQ(w.shape(), (Shape{3, 3, 3}));
  std::vector<float> expect(27, 0.5f);
  expect[13] = 1.0f;  // the centre
  EXPECT_EQ(w.to_vector(), expect);
  EXPECT_EQ(pad(x, {}).to_vector(), x.to_vector());
  EXPECT_EQ(pad(Tensor::zeros(Shape{2, 0}), {1, 1}, 7.0f).to_vector(), (std::vector<float>{7, 7, 7, 7}));
}

TEST(Layout, PadGradcheck) {
  Tensor x = rand_input(Shape{3, 17, 5}, 14);
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return pad(in[0], {2, 1, 0, 3, 1, 1}, 0.25f); }, {x}));
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return pad(in[0], {0, 0, 16, 0}); }, {x}));
}

TEST(Layout, PadErrors) {
  Tensor x = Tensor::zeros(Shape{2, 3});
  expect_error([&] { pad(x, {1}); }, {"even number", "got 1"});
  expect_error([&] { pad(x, {1, 1, 1, 1, 1, 1}); }, {"at most 2 per dim", "got 6"});
  expect_error([&] { pad(x, {1, -1}); }, {"non-negative", "got -1"});
}

// ---------------------------------------------------------------------------------------------
// index_select / embedding / gather

TEST(Layout, IndexSelectMatchesDefinition) {
  Generator gen(15);
  Tensor x = Tensor::randn(Shape{3, 17, 5}, gen);
  for (int dim = 0; dim < 3; ++dim) {
    const IndexTensor idx(Shape{4}, {2, 0, 2, x.size(dim) - 1});
    Tensor y = index_select(x, dim, idx);
    Shape s = x.shape();
    s[dim] = 4;
    ASSERT_EQ(y.shape(), s);
    const auto xst = strides_of(x.shape());
    for (int64_t f = 0; f < y.numel(); ++f) {
      auto i = unravel(f, s);
      i[dim] = idx.values[i[dim]];
      ASSERT_EQ(y.data()[f], x.data()[i[0] * xst[0] + i[1] * xst[1] + i[2] * xst[2]]) << dim << " " << f;
    }
  }
}

TEST(Layout, IndexSelectGradcheckRepeated) {
  Tensor x = rand_input(Shape{3, 17, 5}, 16);
  const IndexTensor idx(Shape{6}, {1, 1, 0, 16, 1, 2});
  EXPECT_TRUE(gradcheck([&](const std::vector<Tensor>& in) { return index_select(in[0], 1, idx); }, {x}));
  const IndexTensor idx0(Shape{5}, {2, 2, 2, 0, 2});
  EXPECT_TRUE(gradcheck([&](const std::vector<Tensor>& in) { return index_select(in[0], 0, idx0); }, {x}));
  EXPECT_TRUE(gradcheck([&](const std::vector<Tensor>& in) { return index_select(in[0], -1, idx0); }, {x}));
}

TEST(Layout, IndexSelectAccumulatesRepeats) {
  Tensor x = Tensor::zeros(Shape{3, 2}).set_requires_grad(true);
  index_select(x, 0, IndexTensor(Shape{4}, {1, 1, 1, 2})).backward(Tensor::arange(8).reshape(Shape{4, 2}));
  EXPECT_EQ(x.grad().to_vector(), (std::vector<float>{0, 0, 0 + 2 + 4, 1 + 3 + 5, 6, 7}));
}

TEST(Layout, IndexSelectErrors) {
  Tensor x = Tensor::zeros(Shape{3, 4});
  expect_error([&] { index_select(x, 1, IndexTensor(Shape{2}, {0, 4})); },
               {"index 4 out of range for dim 1 of size 4"});
  expect_error([&] { index_select(x, 0, IndexTensor(Shape{1}, {-1})); }, {"index -1 out of range"});
  expect_error([&] { index_select(x, 0, IndexTensor(Shape{1, 1}, {0})); }, {"1-d index", "[1, 1]"});
}

TEST(Layout, EmbeddingLookupAndGradcheck) {
  Tensor table = rand_input(Shape{10, 33}, 17);
  const IndexTensor idx(Shape{2, 3}, {4, 0, 4, 9, 4, 1});
  Tensor y = embedding(table, idx);
  ASSERT_EQ(y.shape(), (Shape{2, 3, 33}));
  for (int64_t i = 0; i < 6; ++i)
    for (int64_t c = 0; c < 33; ++c) ASSERT_EQ(y.data()[i * 33 + c], table.data()[idx.values[i] * 33 + c]);
  EXPECT_TRUE(gradcheck([&](const std::vector<Tensor>& in) { return embedding(in[0], idx); }, {table}));
}

TEST(Layout, EmbeddingBackwardIsDeterministicAcrossThreads) {
  // A wide table takes the column-parallel path; many repeats of few rows stress accumulation order.
  Tensor table = rand_input(Shape{7, 1029}, 18);
  std::vector<int64_t> v(600);
  for (size_t i = 0; i < v.size(); ++i) v[i] = static_cast<int64_t>((i * 5) % 7);
  const IndexTensor idx(Shape{20, 30}, v);
  Generator gen(19);
  Tensor seed = Tensor::randn(Shape{20, 30, 1029}, gen);
  std::vector<std::vector<float>> grads;
  const int restore = num_threads();
  for (int threads : {1, 2, 3}) {
    set_num_threads(threads);
    table.zero_grad();
    embedding(table, idx).backward(seed);
    grads.push_back(table.grad().to_vector());
  }
  set_num_threads(restore);
  EXPECT_EQ(grads[0], grads[1]);
  EXPECT_EQ(grads[0], grads[2]);
  // And the sums are the ones the definition gives (serial, in index order).
  std::vector<float> expect(7 * 1029, 0.0f);
  for (int64_t i = 0; i < 600; ++i)
    for (int64_t c = 0; c < 1029; ++c) expect[v[i] * 1029 + c] += seed.data()[i * 1029 + c];
  EXPECT_EQ(grads[0], expect);
}

TEST(Layout, EmbeddingErrors) {
  Tensor table = Tensor::zeros(Shape{10, 4});
  expect_error([&] { embedding(table, IndexTensor(Shape{3}, {0, 12, 1})); },
               {"embedding: index 12 out of range for a table of 10 rows"});
  expect_error([&] { embedding(Tensor::zeros(Shape{10}), IndexTensor(Shape{1}, {0})); },
               {"(N, D) table", "got shape [10]"});
}

// gather by its definition: out[i] = x[i with i[dim] = index[i]].
std::vector<float> gather_naive(const Tensor& x, int dim, const IndexTensor& index) {
  const auto xst = strides_of(x.shape());
  std::vector<float> out(index.numel());
  for (int64_t f = 0; f < index.numel(); ++f) {
    auto i = unravel(f, index.shape);
    i[dim] = index.values[f];
    int64_t at = 0;
    for (int d = 0; d < x.ndim(); ++d) at += i[d] * xst[d];
    out[f] = x.data()[at];
  }
  return out;
}

IndexTensor random_index(const Shape& s, int64_t range, uint64_t seed) {
  Generator gen(seed);
  std::vector<int64_t> v(s.numel());
  for (auto& e : v) e = static_cast<int64_t>(gen.next_u64() % static_cast<uint64_t>(range));
  return IndexTensor(s, v);
}

TEST(Layout, GatherMatchesDefinition) {
  Generator gen(20);
  Tensor x = Tensor::randn(Shape{3, 17, 5}, gen);
  // Index dims smaller than x's (allowed off `dim`), and larger along `dim`.
  const std::vector<std::pair<int, Shape>> cases = {
      {0, {7, 17, 5}}, {1, {3, 33, 5}}, {2, {3, 17, 9}}, {1, {2, 4, 3}}, {-1, {1, 1, 1}}};
  for (const auto& [dim, s] : cases) {
    const int d = dim < 0 ? dim + 3 : dim;
    const IndexTensor idx = random_index(s, x.size(d), 21 + d);
    Tensor y = gather(x, dim, idx);
    EXPECT_EQ(y.shape(), s);
    EXPECT_EQ(y.to_vector(), gather_naive(x, d, idx)) << dim << " " << s;
  }
  // torch.gather's documented example.
  Tensor t = Tensor::from_vector(Shape{2, 2}, {1, 2, 3, 4});
  EXPECT_EQ(gather(t, 1, IndexTensor(Shape{2, 2}, {0, 0, 1, 0})).to_vector(), (std::vector<float>{1, 1, 4, 3}));
}

TEST(Layout, GatherGradcheckRepeated) {
  Tensor x = rand_input(Shape{3, 17, 5}, 22);
  for (int dim = 0; dim < 3; ++dim) {
    Shape s = x.shape();
    s[dim] = 2 * x.size(dim);  // twice as many draws as rows: repeats are certain
    const IndexTensor idx = random_index(s, x.size(dim), 23 + dim);
    EXPECT_TRUE(gradcheck([&](const std::vector<Tensor>& in) { return gather(in[0], dim, idx); }, {x})) << dim;
  }
  // An index narrower than x off `dim`: untouched elements get zero gradient.
  const IndexTensor small = random_index(Shape{2, 33, 3}, 17, 26);
  EXPECT_TRUE(gradcheck([&](const std::vector<Tensor>& in) { return gather(in[0], 1, small); }, {x}));
}

TEST(Layout, GatherAccumulatesRepeats) {
  Tensor x = Tensor::zeros(Shape{2, 3}).set_requires_grad(true);
  gather(x, 1, IndexTensor(Shape{2, 4}, {2, 2, 0, 2, 1, 1, 1, 1})).backward(Tensor::arange(8).reshape(Shape{2, 4}));
  EXPECT_EQ(x.grad().to_vector(), (std::vector<float>{2, 0, 0 + 1 + 3, 0, 4 + 5 + 6 + 7, 0}));
}

TEST(Layout, GatherErrors) {
  Tensor x = Tensor::zeros(Shape{3, 4});
  expect_error([&] { gather(x, 1, IndexTensor(Shape{3}, {0, 0, 0})); }, {"index with 2 dims", "got shape [3]"});
  expect_error([&] { gather(x, 1, IndexTensor(Shape{4, 1}, {0, 0, 0, 0})); }, {"index.size(0) <= 3", "[4, 1]"});
  expect_error([&] { gather(x, 1, IndexTensor(Shape{1, 2}, {0, 4})); }, {"index 4 out of range for dim 1 of size 4"});
}

TEST(Layout, NoGradRecordsNothing) {
  Tensor x = rand_input(Shape{3, 4}, 27);
  NoGradGuard guard;
  EXPECT_FALSE(permute(x, {1, 0}).requires_grad());
  EXPECT_FALSE(concat({x, x}, 0).requires_grad());
  EXPECT_FALSE(pad(x, {1, 1}).requires_grad());
  EXPECT_FALSE(gather(x, 0, IndexTensor(Shape{1, 1}, {2})).requires_grad());
}

}  // namespace
}  // namespace pm
