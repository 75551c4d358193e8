find_package(benchmark REQUIRED)
# --- benchmarks ---
add_executable(bench_mapping bench_mapping.cpp)
target_link_libraries(bench_mapping PRIVATE primap::primap primap_warnings benchmark::benchmark)
