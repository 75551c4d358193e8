# A tiny downstream project: proves an installed primap works through find_package.
cmake_minimum_required(VERSION 3.21)
project(primap_consumer LANGUAGES CXX)
find_package(primap 0.1 CONFIG REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE primap::primap)
