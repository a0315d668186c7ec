# Using the mbcd C++ core from a plain C++ project, without Python:
#   cmake -S examples/cpp -B build/example \
#     -DCMAKE_PREFIX_PATH="$(python -m mbcd.cmake_prefix);$(python -m cmeel cmake)"
#   cmake --build build/example && build/example/torque_residual ur10e.urdf run.csv
cmake_minimum_required(VERSION 3.20)
project(mbcd_example LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
find_package(mbcd REQUIRED)
add_executable(torque_residual torque_residual.cpp)
target_link_libraries(torque_residual PRIVATE mbcd::core)
# Find libpinocchio of the pin wheel at run time.
set_target_properties(torque_residual PROPERTIES BUILD_RPATH_USE_LINK_PATH ON)
