# The CUDA platform library: the common kernel, registered on OpenMM's CUDA platform
set_source_files_properties(${SC_KERNELS_CPP} ${SC_KERNELS_H} PROPERTIES GENERATED TRUE)
# (from the openmm-cuda-13 wheel). It links against the driver API only through
# libOpenMMCUDA; no CUDA device is needed to build it.
add_library(OpenMMSpherocylinderCUDA SHARED src/CudaSpherocylinderKernelFactory.cpp ${SC_COMMON_SOURCES})
add_dependencies(OpenMMSpherocylinderCUDA SpherocylinderCommonKernels)
target_include_directories(OpenMMSpherocylinderCUDA PRIVATE src ${SC_COMMON_INCLUDES} ${CUDAToolkit_INCLUDE_DIRS})
target_link_libraries(OpenMMSpherocylinderCUDA OpenMMSpherocylinder OpenMMCUDA OpenMM)
target_link_options(OpenMMSpherocylinderCUDA PRIVATE "-Wl,--allow-shlib-undefined")
install(TARGETS OpenMMSpherocylinderCUDA LIBRARY DESTINATION lib)
target_compile_options(OpenMMSpherocylinderCUDA PRIVATE -Wno-deprecated-declarations)
