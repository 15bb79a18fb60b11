# Build this FMU's binary from its sources on any platform:
#   cmake -S sources -B build && cmake --build build --config Release
# then copy the library to binaries/<platform>/ of the FMU (e.g. binaries/win64/).
cmake_minimum_required(VERSION 3.10)
project(@MODEL_IDENTIFIER@ C)
add_library(@MODEL_IDENTIFIER@ SHARED fmu.c)
target_include_directories(@MODEL_IDENTIFIER@ PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
set_target_properties(@MODEL_IDENTIFIER@ PROPERTIES PREFIX "" C_VISIBILITY_PRESET hidden)
if(NOT MSVC)
  target_link_libraries(@MODEL_IDENTIFIER@ PRIVATE m)
endif()
