# The C and C++ face of tlpm: builds libtlpm_c through cargo, the C and C++ tests and examples,
# and installs the headers, both libraries, a CMake package (tlpm::tlpm) and tlpm.pc.
#
#   cmake -S c -B build/c && cmake --build build/c
#   cmake --install build/c --prefix P
cmake_minimum_required(VERSION 3.16)
project(tlpm VERSION 0.1.0 LANGUAGES C CXX)

set(TLPM_CARGO_PROFILE "release" CACHE STRING "cargo profile of libtlpm_c: release, or dev (the test build's)")
set(TLPM_CARGO_TARGET_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../target" CACHE PATH "cargo's target directory")
option(TLPM_BUILD_TESTS "Build the C and C++ test programs and examples" ON)
# What cargo builds besides libtlpm_c. The test suite passes the targets of `cargo test
# --workspace`, so that cargo unifies the dependencies' features as that build did and
# compiles nothing again (`-p tlpm-c` alone selects other features of shared dependencies).
set(TLPM_CARGO_SELECT "-p;tlpm-c" CACHE STRING "cargo's package and target selection (a ;-list)")

if(TLPM_CARGO_PROFILE STREQUAL "dev")
  set(_tlpm_profile_dir debug)
else()
  set(_tlpm_profile_dir ${TLPM_CARGO_PROFILE})
endif()
set(TLPM_LIB_DIR "${TLPM_CARGO_TARGET_DIR}/${_tlpm_profile_dir}")
set(TLPM_SHARED_LIB "${TLPM_LIB_DIR}/libtlpm_c.so")
set(TLPM_STATIC_LIB "${TLPM_LIB_DIR}/libtlpm_c.a")

find_program(CARGO cargo REQUIRED)
find_package(Threads REQUIRED)
# Cargo decides what is out of date; this target always asks it.
add_custom_target(tlpm_cargo ALL
  COMMAND ${CARGO} build ${TLPM_CARGO_SELECT} --profile ${TLPM_CARGO_PROFILE} --target-dir ${TLPM_CARGO_TARGET_DIR}
  WORKING_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}/.."
  BYPRODUCTS ${TLPM_SHARED_LIB} ${TLPM_STATIC_LIB}
  COMMENT "cargo build ${TLPM_CARGO_SELECT} (${TLPM_CARGO_PROFILE})"
  COMMAND_EXPAND_LISTS
  USES_TERMINAL)

# What a static link of the Rust library needs besides libc.
set(TLPM_STATIC_DEPS Threads::Threads ${CMAKE_DL_LIBS} m rt)

add_library(tlpm INTERFACE)
target_include_directories(tlpm INTERFACE "${CMAKE_CURRENT_SOURCE_DIR}/include")
target_link_libraries(tlpm INTERFACE ${TLPM_SHARED_LIB})
add_dependencies(tlpm tlpm_cargo)
add_library(tlpm::tlpm ALIAS tlpm)

add_library(tlpm_static INTERFACE)
target_include_directories(tlpm_static INTERFACE "${CMAKE_CURRENT_SOURCE_DIR}/include")
target_link_libraries(tlpm_static INTERFACE ${TLPM_STATIC_LIB} ${TLPM_STATIC_DEPS})
add_dependencies(tlpm_static tlpm_cargo)
add_library(tlpm::tlpm_static ALIAS tlpm_static)

if(TLPM_BUILD_TESTS)
  set(_strict -Wall -Wextra -Werror -pedantic)
  # tlpm_program(NAME SOURCE LIBRARY [COMPILE OPTIONS...]): a test or example program, C11 or
  # C++17 by its source, with warnings as errors.
  function(tlpm_program name source library)
    add_executable(${name} ${source})
    set_target_properties(${name} PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF
      CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
    target_compile_options(${name} PRIVATE ${_strict} ${ARGN})
    target_link_libraries(${name} PRIVATE ${library} Threads::Threads)
  endfunction()
  # The header alone, as C11; the C tests; the static library; the C++ header with and
  # without exceptions; the C++ controller; the C benchmark.
  tlpm_program(tlpm_header_c tests/header_c.c tlpm::tlpm)
  foreach(t vectors errors alloc gone)
    tlpm_program(tlpm_test_${t} tests/${t}.c tlpm::tlpm)
  endforeach()
  tlpm_program(tlpm_test_vectors_static tests/vectors.c tlpm::tlpm_static)
  tlpm_program(tlpm_test_cpp tests/cpp.cpp tlpm::tlpm -fno-exceptions)
  tlpm_program(tlpm_test_cpp_exceptions tests/cpp.cpp tlpm::tlpm)
  tlpm_program(tlpm_controller examples/controller.cpp tlpm::tlpm)
  tlpm_program(tlpm_c_bench tests/bench.c tlpm::tlpm -O2)
endif()

# ---- Install: headers, both libraries, the CMake package and pkg-config ----
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
install(FILES include/tlpm.h include/tlpm.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES ${TLPM_SHARED_LIB} ${TLPM_STATIC_LIB} DESTINATION ${CMAKE_INSTALL_LIBDIR})
configure_package_config_file(cmake/tlpmConfig.cmake.in "${CMAKE_CURRENT_BINARY_DIR}/tlpmConfig.cmake"
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tlpm
  PATH_VARS CMAKE_INSTALL_INCLUDEDIR CMAKE_INSTALL_LIBDIR)
write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/tlpmConfigVersion.cmake"
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/tlpmConfig.cmake" "${CMAKE_CURRENT_BINARY_DIR}/tlpmConfigVersion.cmake"
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tlpm)
configure_file(cmake/tlpm.pc.in "${CMAKE_CURRENT_BINARY_DIR}/tlpm.pc" @ONLY)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/tlpm.pc" DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
