// Observer and detector bindings (filled in by the observer work).
#include <nanobind/nanobind.h>

namespace nb = nanobind;

void bind_observers(nb::module_& m) { (void)m; }
