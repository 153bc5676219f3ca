# Builds against an *installed* dplan (cmake --install ... --prefix PREFIX):
#   cmake -S examples/plan_from_cpp -B build/example -DCMAKE_PREFIX_PATH=PREFIX
#   cmake --build build/example && build/example/plan_from_cpp
cmake_minimum_required(VERSION 3.21)
project(plan_from_cpp LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(dplan 0.1 REQUIRED CONFIG)
add_executable(plan_from_cpp main.cpp)
target_link_libraries(plan_from_cpp PRIVATE dplan::deploy)
target_compile_definitions(plan_from_cpp PRIVATE
  DPLAN_MODEL_FILE="${dplan_MODEL_DIR}/dplan-world.dpt")
