cmake_minimum_required(VERSION 3.25)
project(robotteam VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

# CPU target. The default is the portable x86-64-v3 baseline (AVX2, FMA: every x86 server since
# about 2015), so a binary built here runs on any such machine. ROBOTTEAM_NATIVE tunes for the
# build machine itself (AVX-512 here) and must not be used for images that ship elsewhere.
option(ROBOTTEAM_NATIVE "Compile for the build machine's own CPU (-march=native)" OFF)
# The sanitizer build: AddressSanitizer + UndefinedBehaviorSanitizer on everything we compile.
option(ROBOTTEAM_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
# Only the parts that need neither gRPC nor OpenCV (core/, storage/ and their tests): the quick
# build the sanitizer step of CI uses.
option(ROBOTTEAM_UNIT_ONLY "Build only core/, storage/ and their unit tests" OFF)
# The libFuzzer targets of tests/fuzz/ (clang only), run for a bounded time as CTest tests. With
# UNIT_ONLY they also bring the protobuf messages (not gRPC) and the wire <-> core conversion,
# which the request-validation targets need, so CI's sanitizer build can run them.
option(ROBOTTEAM_FUZZ "Build the libFuzzer targets in tests/fuzz/ (clang)" OFF)
# ThreadSanitizer on everything we compile; it cannot be combined with ROBOTTEAM_SANITIZE.
option(ROBOTTEAM_TSAN "Build with ThreadSanitizer" OFF)
if(ROBOTTEAM_FUZZ AND NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "ROBOTTEAM_FUZZ needs clang: configure with -DCMAKE_CXX_COMPILER=clang++")
endif()
if(ROBOTTEAM_TSAN AND ROBOTTEAM_SANITIZE)
  message(FATAL_ERROR "ROBOTTEAM_TSAN and ROBOTTEAM_SANITIZE cannot be combined")
endif()

if(ROBOTTEAM_NATIVE)
  add_compile_options(-march=native)
else()
  add_compile_options(-march=x86-64-v3)
endif()
if(ROBOTTEAM_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(ROBOTTEAM_TSAN)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

# Eigen's default fast math computes a float vector's sqrt from an rsqrt approximation, while the
# scalar elements before an aligned boundary use std::sqrt: an optimizer update would then depend
# on where the heap put its buffer. Exact sqrt everywhere (and in every translation unit alike).
add_compile_definitions(EIGEN_FAST_MATH=0)

# Our own code is warning-free; generated protobuf code is not held to that.
function(robotteam_warnings target)
  # Designated initializers that leave fields at their defaults are intended, not a mistake.
  target_compile_options(${target} PRIVATE -Wall -Wextra -Werror -Wno-missing-field-initializers)
  # gcc 12 at -O3 (the Release build) warns falsely on "literal" + std::string (-Wrestrict,
  # gcc bug 105329, fixed in gcc 13): the warning is off for gcc rather than the code contorted.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    target_compile_options(${target} PRIVATE -Wno-restrict)
  endif()
endfunction()

find_package(Threads REQUIRED)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(GTest REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
# OpenCV in every build: core/vision and its tests also run in the sanitizer (UNIT_ONLY) build.
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc imgcodecs aruco calib3d highgui videoio)
if(NOT ROBOTTEAM_UNIT_ONLY OR ROBOTTEAM_FUZZ)
  find_package(Protobuf REQUIRED)
endif()
if(NOT ROBOTTEAM_UNIT_ONLY)
  find_package(gRPC CONFIG REQUIRED)
  find_package(spdlog REQUIRED)
  find_package(CLI11 CONFIG REQUIRED)
  find_package(benchmark REQUIRED)
endif()

enable_testing()
include(GoogleTest)

add_subdirectory(core)
add_subdirectory(storage)
if(NOT ROBOTTEAM_UNIT_ONLY)
  add_subdirectory(proto)
  add_subdirectory(services)
  add_subdirectory(clients)
elseif(ROBOTTEAM_FUZZ)
  # Only the fuzz targets' share of the services: the messages and the conversion at the edge.
  add_subdirectory(proto)
  add_subdirectory(services/common)
endif()
add_subdirectory(tests)
