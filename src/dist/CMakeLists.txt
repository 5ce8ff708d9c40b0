# Ranks: MPI when found (KESSEL_MPI, top-level CMakeLists.txt), else one rank. The build's choice
# lives here alone: one of the two transports is compiled.
set(dist_sources distributed.cpp serve.cpp launcher.cpp)
if(KESSEL_WITH_MPI)
  add_library(kessel_dist STATIC ${dist_sources} transport_mpi.cpp)
  target_link_libraries(kessel_dist PUBLIC kessel_options kessel_smc nlohmann_json::nlohmann_json
    OpenMP::OpenMP_CXX PRIVATE MPI::MPI_CXX)
else()
  add_library(kessel_dist STATIC ${dist_sources} transport_serial.cpp)
  target_link_libraries(kessel_dist PUBLIC kessel_options kessel_smc nlohmann_json::nlohmann_json
    OpenMP::OpenMP_CXX)
endif()
