# The common GPU platform: one kernel source (src/kernels/*.cc, OpenMM's
# ComputeContext dialect) and one kernel class, built into an OpenCL and a
# CUDA platform library. Each is optional and skipped with a message when its
# toolkit or its OpenMM platform library is missing.

set(SC_COMMON_DIR "${CMAKE_CURRENT_SOURCE_DIR}")
set(SC_KERNEL_CLASS CommonSpherocylinderKernelSources)
set(SC_KERNELS_H "${CMAKE_CURRENT_BINARY_DIR}/src/${SC_KERNEL_CLASS}.h")
set(SC_KERNELS_CPP "${CMAKE_CURRENT_BINARY_DIR}/src/${SC_KERNEL_CLASS}.cpp")
file(GLOB SC_KERNEL_FILES "${CMAKE_CURRENT_SOURCE_DIR}/src/kernels/*.cc")
add_custom_command(OUTPUT "${SC_KERNELS_H}" "${SC_KERNELS_CPP}"
    COMMAND ${CMAKE_COMMAND} -D "KERNEL_DIR=${CMAKE_CURRENT_SOURCE_DIR}/src/kernels" -D "OUTPUT_H=${SC_KERNELS_H}"
            -D "OUTPUT_CPP=${SC_KERNELS_CPP}" -D "CLASS_NAME=${SC_KERNEL_CLASS}" -P "${CMAKE_CURRENT_SOURCE_DIR}/EncodeKernelSources.cmake"
    DEPENDS ${SC_KERNEL_FILES} "${CMAKE_CURRENT_SOURCE_DIR}/EncodeKernelSources.cmake"
    COMMENT "Encoding the spherocylinder kernel sources")
add_custom_target(SpherocylinderCommonKernels DEPENDS "${SC_KERNELS_H}" "${SC_KERNELS_CPP}")
set(SC_COMMON_SOURCES "${CMAKE_CURRENT_SOURCE_DIR}/src/CommonSpherocylinderKernels.cpp"
    "${CMAKE_CURRENT_SOURCE_DIR}/src/CommonCompiledFIREKernel.cpp" "${SC_KERNELS_CPP}")
set(SC_COMMON_INCLUDES "${CMAKE_CURRENT_SOURCE_DIR}/src" "${CMAKE_CURRENT_BINARY_DIR}/src")
set(SC_KERNEL_SOURCE_FILES ${SC_KERNEL_FILES} PARENT_SCOPE)

if(OPENMM_SC_BUILD_OPENCL)
    find_package(OpenCL QUIET)
    if(NOT OpenCL_FOUND)
        message(STATUS "openmm-sc: OpenCL headers or library not found; the OpenCL platform library is not built")
    elseif(NOT EXISTS "${OPENMM_DIR}/include/openmm/opencl/OpenCLContext.h" OR NOT EXISTS "${OPENMM_DIR}/lib/plugins/libOpenMMOpenCL.so")
        message(STATUS "openmm-sc: OpenMM's OpenCL platform not found in ${OPENMM_DIR}; the OpenCL platform library is not built")
    else()
        add_subdirectory("${CMAKE_SOURCE_DIR}/platforms/opencl" "${CMAKE_BINARY_DIR}/platforms/opencl")
    endif()
endif()

if(OPENMM_SC_BUILD_CUDA)
    find_package(CUDAToolkit QUIET)
    if(NOT CUDAToolkit_FOUND)
        message(STATUS "openmm-sc: the CUDA toolkit was not found; the CUDA platform library is not built")
    elseif(NOT EXISTS "${OPENMM_DIR}/include/openmm/cuda/CudaContext.h" OR NOT EXISTS "${OPENMM_DIR}/lib/plugins/libOpenMMCUDA.so")
        message(STATUS "openmm-sc: OpenMM's CUDA platform (pip install openmm-cuda-13==8.6.1) not found; the CUDA platform library is not built")
    else()
        add_subdirectory("${CMAKE_SOURCE_DIR}/platforms/cuda" "${CMAKE_BINARY_DIR}/platforms/cuda")
    endif()
endif()
set(SC_CUDA_BUILT ${CUDAToolkit_FOUND} PARENT_SCOPE)
