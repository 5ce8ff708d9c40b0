# The CLI layer: the only code that sees every module.
file(GLOB app_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM app_sources ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
add_library(kessel_app STATIC ${app_sources})
target_link_libraries(kessel_app PUBLIC kessel_options kessel_io kessel_lpn kessel_optim kessel_smc kessel_dist
  OpenMP::OpenMP_CXX)
# `kessel report` runs the Python package from the source tree unless it is installed.
target_compile_definitions(kessel_app PRIVATE KESSEL_PYTHON_DIR="${PROJECT_SOURCE_DIR}/python")
add_executable(kessel main.cpp)
target_link_libraries(kessel PRIVATE kessel_app)
