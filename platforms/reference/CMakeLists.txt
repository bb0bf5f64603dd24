# The Reference platform library: the double-precision oracle kernel.
file(GLOB REFERENCE_SOURCES src/*.cpp)
add_library(OpenMMSpherocylinderReference SHARED ${REFERENCE_SOURCES})
target_include_directories(OpenMMSpherocylinderReference PRIVATE include src)
target_link_libraries(OpenMMSpherocylinderReference OpenMMSpherocylinder OpenMM)
install(TARGETS OpenMMSpherocylinderReference LIBRARY DESTINATION lib)
# FIREIntegrator's arithmetic operation by operation: no contraction into FMA, whatever the target.
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    set_source_files_properties(src/ReferenceCompiledFIREKernel.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
endif()
