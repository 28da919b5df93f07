#include "array_io.hpp"

#include "../common/array_shape.hpp"

#include <cmath>
#include <vector>

namespace atlas_sim::py {

using namespace nb::literals;

namespace {

// Row-major walk over a strided array (strides in elements).
void copy_axis(const InArray& a, std::size_t axis, const double* src, double*& dst) {
  const std::size_t n = a.shape(axis);
  const std::ptrdiff_t stride = static_cast<std::ptrdiff_t>(a.stride(axis));
  if (axis + 1 == a.ndim()) {
    for (std::size_t i = 0; i < n; ++i) *dst++ = src[static_cast<std::ptrdiff_t>(i) * stride];
    return;
  }
  for (std::size_t i = 0; i < n; ++i) copy_axis(a, axis + 1, src + static_cast<std::ptrdiff_t>(i) * stride, dst);
}

}  // namespace

void copy_to(const InArray& a, double* dst) {
  if (a.ndim() == 0) {
    *dst = *a.data();
    return;
  }
  if (a.size() == 0) return;
  copy_axis(a, 0, a.data(), dst);
}

InArray checked(nb::handle obj, const char* name, std::initializer_list<long> shape, bool finite) {
  const InArray a = atlas_common::shaped<InArray>(obj, name, shape);
  if (finite) {
    std::vector<double> values(a.size());
    copy_to(a, values.data());
    for (double x : values) {
      if (!std::isfinite(x)) throw nb::value_error((std::string(name) + " contains NaN or inf").c_str());
    }
  }
  return a;
}

OutArray new_array(const double* src, std::initializer_list<std::size_t> shape) {
  std::size_t n = 1;
  for (std::size_t d : shape) n *= d;
  double* data = new double[n];
  for (std::size_t i = 0; i < n; ++i) data[i] = src[i];
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  return OutArray(data, shape.size(), shape.begin(), owner);
}

double finite_number(nb::handle obj, const char* name) {
  double x;
  if (nb::isinstance<nb::bool_>(obj) || !nb::try_cast(obj, x)) {
    throw nb::value_error((std::string(name) + " must be a number").c_str());
  }
  if (!std::isfinite(x)) throw nb::value_error((std::string(name) + " must be finite").c_str());
  return x;
}

}  // namespace atlas_sim::py
