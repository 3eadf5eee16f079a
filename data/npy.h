// NumPy .npy files (format versions 1.0, 2.0, 3.0): read and write little-endian float32,
// float64, int32, int64 and bool arrays in C order. Anything else (big-endian, Fortran order,
// object arrays, other dtypes, a truncated body) is refused with a message naming the file.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "tensor/shape.h"
#include "tensor/tensor.h"

namespace pm::data {

enum class NpyType { f32, f64, i32, i64, b1 };

struct NpyArray {
  NpyType type = NpyType::f32;
  Shape shape;
  std::vector<uint8_t> bytes;  // raw little-endian values, C order
};

// Parses a whole .npy image held in memory; `name` labels errors. (Also the fuzz target's entry.)
NpyArray parse_npy(const uint8_t* data, size_t size, const std::string& name);
NpyArray read_npy(const std::string& path);
// Float arrays of any float/int dtype, converted to float32.
Tensor read_npy_tensor(const std::string& path);
void write_npy(const std::string& path, const Tensor& t);  // float32, version 1.0
void write_npy(const std::string& path, const std::vector<int64_t>& values, const Shape& shape);

// Bytes per value of a dtype, and its NumPy descr ('<f4', '<f8', '<i4', '<i8', '|b1').
size_t npy_itemsize(NpyType type);
const char* npy_descr(NpyType type);
// Any supported array as float32 (ints and bools converted; bool is 0/1). `name` labels errors.
Tensor npy_to_tensor(const NpyArray& a, const std::string& name);
// The array's values as int64 (refuses float arrays: their conversion would be silent truncation).
std::vector<int64_t> npy_to_int64(const NpyArray& a, const std::string& name);
// The file image of an array: version 1.0, or 2.0 when the header does not fit 1.0's 16-bit length.
// The header is padded so the data starts on a 64-byte boundary, as NumPy writes it.
std::vector<uint8_t> encode_npy(const NpyArray& a);
void write_npy(const std::string& path, const NpyArray& a);

}  // namespace pm::data
