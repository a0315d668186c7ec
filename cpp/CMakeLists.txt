# mbcd C++ core: per-sample dynamics, observers and detectors on Pinocchio.
# Usable on its own: add_subdirectory(cpp) or find_package(mbcd) after install,
# then link mbcd::core.
cmake_minimum_required(VERSION 3.20)

if(NOT TARGET pinocchio::pinocchio)
  find_package(pinocchio REQUIRED)
endif()

# One translation unit per Pinocchio algorithm: the headers are slow to compile
# (crba ~30 s, regressor ~27 s), and separate units build in parallel and rebuild alone.
set(MBCD_CORE_SOURCES
  src/model.cpp
  src/urdf.cpp
  src/mjcf.cpp
  src/crba.cpp
  src/gravity.cpp
  src/rnea.cpp
  src/coriolis_transpose.cpp
  src/regressor.cpp
  src/kinematics.cpp
  src/mass_nle.cpp
)
foreach(extra IN LISTS MBCD_CORE_EXTRA_SOURCES)
  list(APPEND MBCD_CORE_SOURCES ${extra})
endforeach()
file(GLOB MBCD_OBSERVER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/observers/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/src/detection/*.cpp)

if(NOT DEFINED MBCD_INSTALL_PREFIX_SUBDIR)
  set(MBCD_INSTALL_PREFIX_SUBDIR "")
endif()

add_library(mbcd_core STATIC ${MBCD_CORE_SOURCES} ${MBCD_OBSERVER_SOURCES})
add_library(mbcd::core ALIAS mbcd_core)
set_target_properties(mbcd_core PROPERTIES POSITION_INDEPENDENT_CODE ON EXPORT_NAME core)
target_compile_features(mbcd_core PUBLIC cxx_std_17)
# -O3 but never -march=native: the prebuilt libpinocchio then crashes at run time.
target_compile_options(mbcd_core PRIVATE $<$<CONFIG:Release>:-O3> -Wall -Wextra -Wno-unused-parameter)
target_include_directories(mbcd_core
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${MBCD_INSTALL_PREFIX_SUBDIR}include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(mbcd_core PUBLIC pinocchio::pinocchio)

include(CMakePackageConfigHelpers)
install(TARGETS mbcd_core EXPORT mbcdTargets
        ARCHIVE DESTINATION ${MBCD_INSTALL_PREFIX_SUBDIR}lib
        INCLUDES DESTINATION ${MBCD_INSTALL_PREFIX_SUBDIR}include)
install(DIRECTORY include/mbcd DESTINATION ${MBCD_INSTALL_PREFIX_SUBDIR}include)
install(EXPORT mbcdTargets NAMESPACE mbcd:: DESTINATION ${MBCD_INSTALL_PREFIX_SUBDIR}lib/cmake/mbcd)
configure_package_config_file(${CMAKE_CURRENT_SOURCE_DIR}/cmake/mbcdConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/mbcdConfig.cmake INSTALL_DESTINATION ${MBCD_INSTALL_PREFIX_SUBDIR}lib/cmake/mbcd)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/mbcdConfig.cmake DESTINATION ${MBCD_INSTALL_PREFIX_SUBDIR}lib/cmake/mbcd)

option(MBCD_BUILD_TESTS "Build the C++ unit tests and benchmarks" ON)
if(MBCD_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
