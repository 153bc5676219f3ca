add_executable(dplan main.cpp version.cpp cmd_info.cpp cmd_import.cpp cmd_simulate.cpp)
target_link_libraries(dplan PRIVATE dplan_io dplan_planners dplan_metrics dplan_sim dplan_scenario dplan_core torch CLI11::CLI11
                      nlohmann_json::nlohmann_json spdlog::spdlog dplan_warnings dplan_sanitizers)
target_include_directories(dplan PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
set_target_properties(dplan PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
