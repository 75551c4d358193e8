find_package(benchmark REQUIRED)
# --- benchmarks ---
