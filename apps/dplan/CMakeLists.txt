# The dplan CLI: main.cpp plus one cmd_<verb>.cpp per subcommand, each registering itself.
file(GLOB DPLAN_COMMAND_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmd_*.cpp)
# Subcommands of optional modules (DPLAN_SKIP_MODULES) go with their module.
foreach(pair "world:dplan_world" "train:dplan_train" "render:dplan_viz" "report:dplan_viz"
             "demo:dplan_viz" "demo:dplan_world" "demo:dplan_diffusion_planner" "plan:dplan_diffusion_planner" "bench_train:dplan_train" "aggregate:dplan_aggregate" "diagnose:dplan_aggregate")
  string(REPLACE ":" ";" pair "${pair}")
  list(GET pair 0 verb)
  list(GET pair 1 lib)
  if(NOT TARGET ${lib})
    list(REMOVE_ITEM DPLAN_COMMAND_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/cmd_${verb}.cpp)
  endif()
endforeach()
add_executable(dplan main.cpp commands.cpp version.cpp ${DPLAN_COMMAND_SOURCES})
target_link_libraries(dplan PRIVATE dplan_io dplan_runner dplan_planners dplan_metrics dplan_sim dplan_scenario dplan_core
                      torch CLI11::CLI11 nlohmann_json::nlohmann_json spdlog::spdlog dplan_warnings
                      dplan_sanitizers)
# Modules that add subcommands link themselves in here (see src/*/CMakeLists.txt).
foreach(lib dplan_features dplan_model dplan_diffusion dplan_diffusion_planner dplan_world dplan_train dplan_guidance dplan_viz dplan_aggregate)
  if(TARGET ${lib})
    target_link_libraries(dplan PRIVATE ${lib})
  endif()
endforeach()
if(TARGET dplan_guidance)
  target_compile_definitions(dplan PRIVATE DPLAN_HAVE_GUIDANCE=1)  # bench plan --guide
endif()
target_include_directories(dplan PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
set_target_properties(dplan PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
