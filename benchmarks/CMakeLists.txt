# palletdock_bench: every benchmarks/*.cpp in one Google Benchmark executable.
file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
get_property(modules GLOBAL PROPERTY PALLETDOCK_MODULES)
add_executable(palletdock_bench ${bench_sources})
target_link_libraries(palletdock_bench PRIVATE ${modules} benchmark::benchmark benchmark::benchmark_main)
target_compile_definitions(palletdock_bench PRIVATE PALLETDOCK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(palletdock_bench PRIVATE palletdock_ompl_reference)  # OMPL, found in tests/model/CMakeLists.txt
