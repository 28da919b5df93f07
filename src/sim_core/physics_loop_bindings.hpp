#pragma once

#include <nanobind/nanobind.h>

void bind_physics_loop(nanobind::module_& m);
