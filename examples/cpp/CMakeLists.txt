# Using the mbcd C++ core from a plain C++ project, without Python:
#   cmake -S examples/cpp -B build/example \
#     -DCMAKE_PREFIX_PATH="$(python -m mbcd.cmake_prefix);$(python -m cmeel cmake)"
#   cmake --build build/example && build/example/torque_residual ur10e.urdf run.csv
#   build/example/collision_monitor ur10e.urdf thresholds.txt run.csv [--params params.txt] [--gain 30] [--rate 1000]
cmake_minimum_required(VERSION 3.20)
project(mbcd_example LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
find_package(mbcd REQUIRED)
# Find libpinocchio of the pin wheel at run time.
foreach(example torque_residual collision_monitor)
  add_executable(${example} ${example}.cpp)
  target_link_libraries(${example} PRIVATE mbcd::core)
  set_target_properties(${example} PROPERTIES BUILD_RPATH_USE_LINK_PATH ON)
endforeach()
