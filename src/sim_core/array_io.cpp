#include "array_io.hpp"

#include <cmath>
#include <sstream>
#include <vector>

namespace atlas_sim::py {

using namespace nb::literals;

namespace {

std::string shape_text(std::initializer_list<long> shape) {
  std::ostringstream s;
  s << "(";
  std::size_t i = 0;
  for (long d : shape) {
    if (d < 0) s << "k"; else s << d;
    if (shape.size() == 1) s << ",";
    else if (++i < shape.size()) s << ", ";
  }
  s << ")";
  return s.str();
}

std::string shape_text(const InArray& a) {
  std::ostringstream s;
  s << "(";
  for (std::size_t i = 0; i < a.ndim(); ++i) s << a.shape(i) << (a.ndim() == 1 ? "," : (i + 1 < a.ndim() ? ", " : ""));
  s << ")";
  return s.str();
}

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
  InArray a;
  if (!nb::try_cast(obj, a, false)) {
    // Not an array of floats (a list, an int array): NumPy converts it once, or it is not an array.
    try {
      nb::object np = nb::module_::import_("numpy");
      a = nb::cast<InArray>(np.attr("ascontiguousarray")(obj, "dtype"_a = "float64"));
    } catch (const std::exception&) {
      throw nb::value_error((std::string(name) + " must be an array of floats of shape " + shape_text(shape)).c_str());
    }
  }
  bool ok = a.ndim() == shape.size();
  std::size_t axis = 0;
  for (long d : shape) {
    if (!ok) break;
    ok = d < 0 || a.shape(axis) == static_cast<std::size_t>(d);
    ++axis;
  }
  if (!ok) {
    throw nb::value_error((std::string(name) + " must have shape " + shape_text(shape) + ", got " + shape_text(a)).c_str());
  }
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
