// The shape checks both compiled modules' bindings make before any C++ computation: one array argument as
// a float64 NumPy view of a given shape, or a ValueError naming the argument.
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <cstddef>
#include <initializer_list>
#include <sstream>
#include <string>

namespace atlas_common {

namespace nb = nanobind;

// "(30,)", "(k, 6)": a required shape (-1 is any length, written k).
inline std::string shape_text(std::initializer_list<long> shape) {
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

// An array's own shape, as shape_text writes it.
template <typename Array>
std::string shape_text_of(const Array& a) {
  std::ostringstream s;
  s << "(";
  for (std::size_t i = 0; i < a.ndim(); ++i) s << a.shape(i) << (a.ndim() == 1 ? "," : (i + 1 < a.ndim() ? ", " : ""));
  s << ")";
  return s.str();
}

// ``obj`` as Array (an nb::ndarray of const double) of ``shape``; a list or an int array is converted by
// NumPy once. Its values are not checked here.
template <typename Array>
Array shaped(nb::handle obj, const char* name, std::initializer_list<long> shape) {
  using namespace nb::literals;
  Array a;
  if (!nb::try_cast(obj, a, false)) {
    try {
      nb::object np = nb::module_::import_("numpy");
      a = nb::cast<Array>(np.attr("ascontiguousarray")(obj, "dtype"_a = "float64"));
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
    throw nb::value_error((std::string(name) + " must have shape " + shape_text(shape) + ", got " + shape_text_of(a)).c_str());
  }
  return a;
}

}  // namespace atlas_common
