# The CPU platform library: the Reference kernel's arithmetic on the CPU platform's thread pool.
add_library(OpenMMSpherocylinderCPU SHARED src/CpuSpherocylinderKernelFactory.cpp)
target_include_directories(OpenMMSpherocylinderCPU PRIVATE src "${CMAKE_SOURCE_DIR}/platforms/reference/src"
    "${OPENMM_DIR}/include/openmm/cpu" "${OPENMM_DIR}/include/openmm/reference")
target_link_libraries(OpenMMSpherocylinderCPU OpenMMSpherocylinderReference OpenMMSpherocylinder OpenMMCPU OpenMM)
install(TARGETS OpenMMSpherocylinderCPU LIBRARY DESTINATION lib)
