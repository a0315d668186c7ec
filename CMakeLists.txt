cmake_minimum_required(VERSION 3.20)
project(mbcd VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

if(SKBUILD)
  find_package(Python 3.9 COMPONENTS Interpreter Development.Module REQUIRED)
  # Pinocchio, Eigen and urdfdom headers come from the pin / cmeel-* wheels.
  execute_process(COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
                  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE MBCD_CMEEL_PREFIX ERROR_QUIET)
  list(APPEND CMAKE_PREFIX_PATH "${MBCD_CMEEL_PREFIX}")
endif()
find_package(pinocchio REQUIRED)

if(SKBUILD)
  # Inside the wheel the core's static library, headers and CMake config go under
  # mbcd/cpp so that a C++ user can find_package(mbcd) from the installed package.
  set(MBCD_INSTALL_PREFIX_SUBDIR "mbcd/cpp/")
endif()
add_subdirectory(cpp)

if(SKBUILD)
  execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
  find_package(nanobind CONFIG REQUIRED)
  file(GLOB MBCD_BINDING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/mbcd/_ext/*.cpp)
  nanobind_add_module(_core NB_STATIC ${MBCD_BINDING_SOURCES})
  target_link_libraries(_core PRIVATE mbcd::core)
  target_compile_options(_core PRIVATE -O3)
  # Find libpinocchio in the installed 'pin' wheel at run time (not in pip's build env):
  # the module sits in site-packages/mbcd, the pin wheel's libraries in site-packages/cmeel.prefix/lib.
  set_target_properties(_core PROPERTIES
    INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib;${MBCD_CMEEL_PREFIX}/lib"
    INSTALL_RPATH_USE_LINK_PATH ON)
  install(TARGETS _core LIBRARY DESTINATION mbcd)
endif()
