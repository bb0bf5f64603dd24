# C++ tests: one shared header of tests for the force, one driver per platform.
add_executable(TestReferenceSpherocylinderForce TestReferenceSpherocylinderForce.cpp)
target_include_directories(TestReferenceSpherocylinderForce PRIVATE "${CMAKE_SOURCE_DIR}/platforms/reference/include")
target_link_libraries(TestReferenceSpherocylinderForce OpenMMSpherocylinderReference OpenMMSpherocylinder OpenMM)
target_compile_definitions(TestReferenceSpherocylinderForce PRIVATE "OPENMM_PLUGIN_DIR=\"${OPENMM_DIR}/lib/plugins\"")
add_test(NAME TestReferenceSpherocylinderForce COMMAND TestReferenceSpherocylinderForce)

add_executable(TestCpuSpherocylinderForce TestCpuSpherocylinderForce.cpp)
target_link_libraries(TestCpuSpherocylinderForce OpenMMSpherocylinderCPU OpenMMSpherocylinderReference OpenMMSpherocylinder OpenMM)
target_compile_definitions(TestCpuSpherocylinderForce PRIVATE "OPENMM_PLUGIN_DIR=\"${OPENMM_DIR}/lib/plugins\"")
add_test(NAME TestCpuSpherocylinderForce COMMAND TestCpuSpherocylinderForce)
set_tests_properties(TestCpuSpherocylinderForce PROPERTIES SKIP_RETURN_CODE 77)

add_executable(TestSerializeSpherocylinderForce TestSerializeSpherocylinderForce.cpp)
target_link_libraries(TestSerializeSpherocylinderForce OpenMMSpherocylinder OpenMM)
add_test(NAME TestSerializeSpherocylinderForce COMMAND TestSerializeSpherocylinderForce)

# The common GPU platforms (platforms/common): OpenCL on any OpenCL device (PoCL in CI), CUDA where a GPU exists.
if(TARGET OpenMMSpherocylinderOpenCL)
    add_executable(TestOpenCLSpherocylinderForce TestOpenCLSpherocylinderForce.cpp)
    target_link_libraries(TestOpenCLSpherocylinderForce OpenMMSpherocylinderOpenCL OpenMMSpherocylinder OpenMM)
    target_compile_definitions(TestOpenCLSpherocylinderForce PRIVATE "OPENMM_PLUGIN_DIR=\"${OPENMM_DIR}/lib/plugins\"")
    add_test(NAME TestOpenCLSpherocylinderForce COMMAND TestOpenCLSpherocylinderForce)
    # Without an OpenCL platform or device the driver exits with 77: CTest reports it skipped, not passed.
    set_tests_properties(TestOpenCLSpherocylinderForce PROPERTIES SKIP_RETURN_CODE 77)
endif()
if(TARGET OpenMMSpherocylinderCUDA)
    add_executable(TestCudaSpherocylinderForce TestCudaSpherocylinderForce.cpp)
    add_dependencies(TestCudaSpherocylinderForce OpenMMSpherocylinderCUDA)
    target_link_libraries(TestCudaSpherocylinderForce OpenMMSpherocylinder OpenMM)
    target_compile_definitions(TestCudaSpherocylinderForce PRIVATE "OPENMM_PLUGIN_DIR=\"${OPENMM_DIR}/lib/plugins\""
        "SPHEROCYLINDER_CUDA_PLUGIN=\"$<TARGET_FILE:OpenMMSpherocylinderCUDA>\"")
    add_test(NAME TestCudaSpherocylinderForce COMMAND TestCudaSpherocylinderForce)
    # Without a CUDA platform or device the driver exits with 77, which CTest reports as skipped, not passed.
    set_tests_properties(TestCudaSpherocylinderForce PROPERTIES SKIP_RETURN_CODE 77)
endif()
# Without a GPU: the common kernel source, with the defines OpenMM passes, compiles with nvcc for sm_90 (77 = skipped).
add_test(NAME CudaKernelCompileCheck COMMAND "${Python3_EXECUTABLE}" "${CMAKE_SOURCE_DIR}/tests/cuda_kernel_check.py")
set_tests_properties(CudaKernelCompileCheck PROPERTIES SKIP_RETURN_CODE 77)

add_executable(TestSerializeCompiledFIREIntegrator TestSerializeCompiledFIREIntegrator.cpp)
target_link_libraries(TestSerializeCompiledFIREIntegrator OpenMMSpherocylinder OpenMM)
add_test(NAME TestSerializeCompiledFIREIntegrator COMMAND TestSerializeCompiledFIREIntegrator)

# The Verlet list kept across moves (full builds and the refresh of moved rods) against a search of all pairs.
add_executable(TestContactFinderList TestContactFinderList.cpp)
target_link_libraries(TestContactFinderList OpenMMSpherocylinder OpenMM)
add_test(NAME TestContactFinderList COMMAND TestContactFinderList)
