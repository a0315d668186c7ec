// Models shared by the C++ unit tests.
#pragma once

#include "mbcd/model.hpp"

namespace mbcd_test {

// Rotor inertia and friction on every joint, so every term of eq. 1 is exercised.
inline void add_rotor_and_friction(mbcd::Model& model) {
  mbcd::Vector pi = model.standard_parameters();
  for (int i = 0; i < model.nv(); ++i) {
    pi[14 * i + mbcd::kRotorInertia] = 0.05 + 0.01 * i;
    pi[14 * i + mbcd::kViscous] = 2.0 + i;
    pi[14 * i + mbcd::kCoulomb] = 1.0 + 0.5 * i;
    pi[14 * i + mbcd::kOffset] = 0.1 * i;
  }
  model.set_standard_parameters(pi);
  model.set_friction_sign_velocity(0.01);
}

}  // namespace mbcd_test
