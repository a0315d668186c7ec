// MJCF loading through Pinocchio's MJCF parser (own translation unit).
#include <pinocchio/parsers/mjcf.hpp>

#include <fstream>
#include <stdexcept>

#include "detail/impl.hpp"

namespace mbcd {
Model Model::from_mjcf_file(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::invalid_argument(path + ": cannot open MJCF file");
  pinocchio::Model pin;
  try {
    pinocchio::mjcf::buildModel(path, pin);
  } catch (const std::exception& e) {
    throw std::invalid_argument(path + ": cannot parse MJCF: " + e.what());
  }
  return Model(detail::make_impl(std::move(pin), path));
}

}  // namespace mbcd
