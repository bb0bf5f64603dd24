# The OpenCL platform library: the common kernel, registered on OpenMM's OpenCL platform.
set_source_files_properties(${SC_KERNELS_CPP} ${SC_KERNELS_H} PROPERTIES GENERATED TRUE)
add_library(OpenMMSpherocylinderOpenCL SHARED src/OpenCLSpherocylinderKernelFactory.cpp ${SC_COMMON_SOURCES})
add_dependencies(OpenMMSpherocylinderOpenCL SpherocylinderCommonKernels)
target_include_directories(OpenMMSpherocylinderOpenCL PRIVATE src ${SC_COMMON_INCLUDES})
target_link_libraries(OpenMMSpherocylinderOpenCL OpenMMSpherocylinder OpenMMOpenCL OpenMM OpenCL::OpenCL)
install(TARGETS OpenMMSpherocylinderOpenCL LIBRARY DESTINATION lib)
target_compile_options(OpenMMSpherocylinderOpenCL PRIVATE -Wno-deprecated-declarations)
