cmake_minimum_required(VERSION 3.18)
project(OpenMMSpherocylinder LANGUAGES CXX)

# openmm-sc: an OpenMM plugin for soft frictionless spherocylinders.
# Built against the headers and libraries of the openmm PyPI wheel (site-packages/OpenMM.libs).

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
    set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)
if(NOT OPENMM_DIR)
    execute_process(
        COMMAND "${Python3_EXECUTABLE}" -c "import os, openmm; print(os.path.join(os.path.dirname(os.path.dirname(openmm.__file__)), 'OpenMM.libs'))"
        OUTPUT_VARIABLE OPENMM_DIR OUTPUT_STRIP_TRAILING_WHITESPACE)
endif()
set(OPENMM_DIR "${OPENMM_DIR}" CACHE PATH "Directory holding OpenMM's include/ and lib/ (the wheel's OpenMM.libs)")
if(NOT EXISTS "${OPENMM_DIR}/include/OpenMM.h")
    message(FATAL_ERROR "OpenMM headers not found in OPENMM_DIR='${OPENMM_DIR}'. Install openmm==8.6.1 first.")
endif()
message(STATUS "OpenMM: ${OPENMM_DIR}")

include_directories("${OPENMM_DIR}/include" "${CMAKE_SOURCE_DIR}/openmmapi/include" "${CMAKE_SOURCE_DIR}/serialization/include")
link_directories("${OPENMM_DIR}/lib" "${OPENMM_DIR}/lib/plugins")
add_compile_definitions(OPENMM_SC_BUILDING_SHARED_LIBRARY)
# Installed next to the Python package: site-packages/openmm_sc/lib, beside site-packages/OpenMM.libs.
set(CMAKE_INSTALL_RPATH "$ORIGIN;$ORIGIN/../../OpenMM.libs/lib;$ORIGIN/../../OpenMM.libs/lib/plugins;${OPENMM_DIR}/lib;${OPENMM_DIR}/lib/plugins")
set(CMAKE_BUILD_RPATH "${CMAKE_BINARY_DIR};${OPENMM_DIR}/lib;${OPENMM_DIR}/lib/plugins")

# The API library: the force, its implementation, the shared contact geometry and the XML proxy.
file(GLOB API_SOURCES openmmapi/src/*.cpp serialization/src/*.cpp)
add_library(OpenMMSpherocylinder SHARED ${API_SOURCES})
target_link_libraries(OpenMMSpherocylinder OpenMM)
install(TARGETS OpenMMSpherocylinder LIBRARY DESTINATION lib)

add_subdirectory(platforms/reference)
# The CPU platform: the same kernel on OpenMM's CPU thread pool (libOpenMMCPU from the wheel's plugins).
add_subdirectory(platforms/cpu)

option(OPENMM_SC_BUILD_OPENCL "Build the OpenCL platform library" ON)
option(OPENMM_SC_BUILD_CUDA "Build the CUDA platform library (needs nvcc and openmm-cuda-13)" ON)
if(EXISTS "${CMAKE_SOURCE_DIR}/platforms/common/CMakeLists.txt")
    add_subdirectory(platforms/common)
endif()

add_subdirectory(python)

option(OPENMM_SC_BUILD_TESTS "Build the C++ tests" ON)
if(OPENMM_SC_BUILD_TESTS)
    enable_testing()
    add_subdirectory(tests/cpp)
endif()
