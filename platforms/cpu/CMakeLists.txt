# The CPU platform library: the shared neighbour list and a multithreaded pair evaluation on the CPU platform's thread pool.
file(GLOB CPU_SOURCES src/*.cpp)
add_library(OpenMMSpherocylinderCPU SHARED ${CPU_SOURCES})
target_include_directories(OpenMMSpherocylinderCPU PRIVATE src "${CMAKE_SOURCE_DIR}/platforms/reference/src"
    "${OPENMM_DIR}/include/openmm/cpu" "${OPENMM_DIR}/include/openmm/reference")
target_link_libraries(OpenMMSpherocylinderCPU OpenMMSpherocylinderReference OpenMMSpherocylinder OpenMMCPU OpenMM)
install(TARGETS OpenMMSpherocylinderCPU LIBRARY DESTINATION lib)
# sqrt without errno and comparisons that may not trap, so that the pair loop vectorises; the arithmetic
# (IEEE operations in the same order, no contraction into FMA on the baseline target) is unchanged.
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    set_source_files_properties(src/CpuSpherocylinderKernels.cpp PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math")
endif()
