// URDF loading (Pinocchio's parser lives in its own translation unit: ~9 s to compile).
#include <pinocchio/parsers/urdf.hpp>

#include <fstream>
#include <stdexcept>

#include "detail/impl.hpp"

namespace mbcd {
Model Model::from_urdf_file(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::invalid_argument(path + ": cannot open URDF file");
  pinocchio::Model pin;
  try {
    pinocchio::urdf::buildModel(path, pin);
  } catch (const std::exception& e) {
    throw std::invalid_argument(path + ": cannot parse URDF: " + e.what());
  }
  return Model(detail::make_impl(std::move(pin), path));
}

Model Model::from_urdf_string(const std::string& xml, const std::string& source) {
  pinocchio::Model pin;
  try {
    pinocchio::urdf::buildModelFromXML(xml, pin);
  } catch (const std::exception& e) {
    throw std::invalid_argument(source + ": cannot parse URDF: " + e.what());
  }
  return Model(detail::make_impl(std::move(pin), source));
}

}  // namespace mbcd
