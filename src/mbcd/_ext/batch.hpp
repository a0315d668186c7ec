// Helpers for batch calls over (N, n) row-major arrays, run entirely in C++.
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/eigen/dense.h>

#include <Eigen/Core>
#include <stdexcept>
#include <string>

namespace mbcd::py {

namespace nb = nanobind;

using RowsIn = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using ConstRowsMap = Eigen::Map<const RowMajor>;

inline ConstRowsMap rows(const RowsIn& a, std::size_t n, const char* name) {
  if (a.shape(1) != n) {
    throw nb::value_error((std::string(name) + " has " + std::to_string(a.shape(1)) +
                           " columns; expected one per joint (" + std::to_string(n) + ")")
                              .c_str());
  }
  return ConstRowsMap(a.data(), static_cast<Eigen::Index>(a.shape(0)), static_cast<Eigen::Index>(n));
}

inline void same_rows(const RowsIn& a, const RowsIn& b, const char* na, const char* nb_) {
  if (a.shape(0) != b.shape(0)) {
    throw nb::value_error((std::string(na) + " and " + nb_ + " have different numbers of rows (" +
                           std::to_string(a.shape(0)) + " vs " + std::to_string(b.shape(0)) + ")")
                              .c_str());
  }
}

/// A new numpy array of T owning a zero-initialised heap buffer of the given shape (C order).
template <class T = double>
inline nb::ndarray<nb::numpy, T> new_array(std::initializer_list<std::size_t> shape) {
  std::size_t total = 1;
  for (auto s : shape) total *= s;
  T* buf = new T[total == 0 ? 1 : total]();
  nb::capsule owner(buf, [](void* p) noexcept { delete[] static_cast<T*>(p); });
  return nb::ndarray<nb::numpy, T>(buf, shape.size(), shape.begin(), owner);
}

inline void check_size(Eigen::Index got, Eigen::Index want, const char* name) {
  if (got != want) {
    throw nb::value_error((std::string(name) + " has " + std::to_string(got) + " entries; expected " +
                           std::to_string(want) + " (one per joint)")
                              .c_str());
  }
}

}  // namespace mbcd::py
