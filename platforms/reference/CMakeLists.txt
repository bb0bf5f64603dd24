# The Reference platform library: the double-precision oracle kernel.
file(GLOB REFERENCE_SOURCES src/*.cpp)
add_library(OpenMMSpherocylinderReference SHARED ${REFERENCE_SOURCES})
target_include_directories(OpenMMSpherocylinderReference PRIVATE include src)
target_link_libraries(OpenMMSpherocylinderReference OpenMMSpherocylinder OpenMM)
install(TARGETS OpenMMSpherocylinderReference LIBRARY DESTINATION lib)
