# C++ tests: one shared header of tests for the force, one driver per platform.
add_executable(TestReferenceSpherocylinderForce TestReferenceSpherocylinderForce.cpp)
target_include_directories(TestReferenceSpherocylinderForce PRIVATE "${CMAKE_SOURCE_DIR}/platforms/reference/include")
target_link_libraries(TestReferenceSpherocylinderForce OpenMMSpherocylinderReference OpenMMSpherocylinder OpenMM)
add_test(NAME TestReferenceSpherocylinderForce COMMAND TestReferenceSpherocylinderForce)

add_executable(TestSerializeSpherocylinderForce TestSerializeSpherocylinderForce.cpp)
target_link_libraries(TestSerializeSpherocylinderForce OpenMMSpherocylinder OpenMM)
add_test(NAME TestSerializeSpherocylinderForce COMMAND TestSerializeSpherocylinderForce)

# The common GPU platforms (platforms/common): OpenCL on any OpenCL device (PoCL in CI), CUDA where a GPU exists.
if(TARGET OpenMMSpherocylinderOpenCL)
    add_executable(TestOpenCLSpherocylinderForce TestOpenCLSpherocylinderForce.cpp)
    target_link_libraries(TestOpenCLSpherocylinderForce OpenMMSpherocylinderOpenCL OpenMMSpherocylinder OpenMM)
    target_compile_definitions(TestOpenCLSpherocylinderForce PRIVATE "OPENMM_PLUGIN_DIR=\"${OPENMM_DIR}/lib/plugins\"")
    add_test(NAME TestOpenCLSpherocylinderForce COMMAND TestOpenCLSpherocylinderForce)
endif()
