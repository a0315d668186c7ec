// Detector bindings (filled in by the detection work).
#include <nanobind/nanobind.h>

namespace nb = nanobind;

void bind_detection(nb::module_& m) { (void)m; }
