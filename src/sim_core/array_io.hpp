// NumPy arrays in and out of the simulation module's bindings: every argument is checked here, before any
// C++ computation (a wrong shape, a wrong type or a NaN/inf is a ValueError naming it).
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <cstddef>
#include <initializer_list>
#include <string>

namespace atlas_sim::py {

namespace nb = nanobind;

// Any float64 array on the CPU, any strides (the simulation's readings are views with steps).
using InArray = nb::ndarray<const double, nb::device::cpu>;
using OutArray = nb::ndarray<nb::numpy, double>;

// ``obj`` as a float64 array of ``shape`` (-1: any length on that axis; a list or an int array is converted
// by NumPy), finite unless ``finite`` is false. ValueError naming ``name`` otherwise.
InArray checked(nb::handle obj, const char* name, std::initializer_list<long> shape, bool finite = true);

// The elements of a checked array, row-major, into dst (a.size() doubles).
void copy_to(const InArray& a, double* dst);

// ``obj`` checked and copied into dst (the product of ``shape`` doubles).
inline void read_into(nb::handle obj, const char* name, std::initializer_list<long> shape, double* dst,
                      bool finite = true) {
  copy_to(checked(obj, name, shape, finite), dst);
}

// A new NumPy array (owning its memory) holding a copy of src.
OutArray new_array(const double* src, std::initializer_list<std::size_t> shape);

// A finite float from a Python number; ValueError naming it.
double finite_number(nb::handle obj, const char* name);

}  // namespace atlas_sim::py
