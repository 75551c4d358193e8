find_package(benchmark REQUIRED)
# --- benchmarks ---
add_executable(bench_mapping bench_mapping.cpp)
target_link_libraries(bench_mapping PRIVATE primap::primap primap_warnings benchmark::benchmark)
# The bounded mapping beside VelocityMapping::map, a naive dynamic solve and (when Debian's
# liborocos-kdl-dev is installed) KDL's weighted damped least squares and pinv_nso solvers.
add_executable(bench_bounded_mapping bench_bounded_mapping.cpp)
target_link_libraries(bench_bounded_mapping PRIVATE primap::primap primap_warnings benchmark::benchmark)
find_package(orocos_kdl QUIET)
if(orocos_kdl_FOUND)
  target_compile_definitions(bench_bounded_mapping PRIVATE PRIMAP_BENCH_WITH_KDL=1)
  target_include_directories(bench_bounded_mapping SYSTEM PRIVATE ${orocos_kdl_INCLUDE_DIRS})
  target_link_libraries(bench_bounded_mapping PRIVATE ${orocos_kdl_LIBRARIES})
endif()
# TaskStack<7,3,3> per cycle (docs/task-stack.md) beside a naive dynamic solve and, with KDL,
# ChainIkSolverVel_pinv_nso / _wdls on a Panda-like chain.
add_executable(bench_task_stack bench_task_stack.cpp)
target_link_libraries(bench_task_stack PRIVATE primap::primap primap_warnings benchmark::benchmark)
if(orocos_kdl_FOUND)
  target_compile_definitions(bench_task_stack PRIVATE PRIMAP_BENCH_WITH_KDL=1)
  target_include_directories(bench_task_stack SYSTEM PRIVATE ${orocos_kdl_INCLUDE_DIRS})
  target_link_libraries(bench_task_stack PRIVATE ${orocos_kdl_LIBRARIES})
endif()
# One cycle of primap-arm-example (docs/arm-example.md): TaskStack<7,3,3> with the joint box
# beside KDL's pinv_nso and wdls on the same Panda state.
add_executable(bench_arm_example bench_arm_example.cpp)
target_include_directories(bench_arm_example PRIVATE ${PROJECT_SOURCE_DIR}/tools/programs)
target_link_libraries(bench_arm_example PRIVATE primap::primap primap_warnings benchmark::benchmark)
if(orocos_kdl_FOUND)
  target_compile_definitions(bench_arm_example PRIVATE PRIMAP_HAVE_KDL)
  target_include_directories(bench_arm_example SYSTEM PRIVATE ${orocos_kdl_INCLUDE_DIRS})
  target_link_libraries(bench_arm_example PRIVATE ${orocos_kdl_LIBRARIES})
endif()
