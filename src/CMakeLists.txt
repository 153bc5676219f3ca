# One library per module; dependencies point one way (see ../shared/STYLE.md):
# core <- geometry <- scenario <- io <- apps; core <- npz (.npy/.npz, for model and features too).

dplan_library(dplan_core
  SOURCES core/progress.cpp core/runtime_info.cpp core/atomic_file.cpp
  PUBLIC_DEPS fmt::fmt spdlog::spdlog Threads::Threads ${CMAKE_DL_LIBS})

dplan_library(dplan_geometry
  SOURCES geometry/polyline.cpp geometry/polygon.cpp geometry/box.cpp geometry/prepared_polygon.cpp
  PUBLIC_DEPS dplan_core
  PRIVATE_DEPS Boost::headers)

# Generated protobuf code for the store payload (dplan.store.v1.Scenario); no project warnings.
set(DPLAN_PROTO_OUT ${PROJECT_BINARY_DIR}/generated/dplan)
add_custom_command(
  OUTPUT ${DPLAN_PROTO_OUT}/scenario.pb.cc ${DPLAN_PROTO_OUT}/scenario.pb.h
  COMMAND ${CMAKE_COMMAND} -E make_directory ${PROJECT_BINARY_DIR}/generated
  COMMAND protobuf::protoc --cpp_out=${PROJECT_BINARY_DIR}/generated
          -I${PROJECT_SOURCE_DIR}/proto ${PROJECT_SOURCE_DIR}/proto/dplan/scenario.proto
  DEPENDS ${PROJECT_SOURCE_DIR}/proto/dplan/scenario.proto protobuf::protoc
  COMMENT "protoc dplan/scenario.proto")
add_library(dplan_proto STATIC ${DPLAN_PROTO_OUT}/scenario.pb.cc)
target_include_directories(dplan_proto PUBLIC $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/generated>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(dplan_proto PUBLIC protobuf::libprotobuf)
set_target_properties(dplan_proto PROPERTIES EXPORT_NAME proto)
install(TARGETS dplan_proto EXPORT dplanTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})


dplan_library(dplan_scenario
  SOURCES scenario/agents.cpp scenario/map_elements.cpp scenario/map.cpp scenario/scenario.cpp
          scenario/codec.cpp scenario/store.cpp scenario/route_inference.cpp
  PUBLIC_DEPS dplan_geometry
  PRIVATE_DEPS Boost::headers dplan_proto SQLite::SQLite3 ZLIB::ZLIB zstd::libzstd_shared OpenSSL::Crypto)

# dplan::npz: NumPy .npy/.npz files (official samples and weights), libzip only: the network
# and the features read them without the importers' GDAL and SQLite.
dplan_library(dplan_npz
  SOURCES io/npz.cpp
  PUBLIC_DEPS dplan_core
  PRIVATE_DEPS libzip::zip)

dplan_library(dplan_io
  SOURCES io/json_reader.cpp io/lane_inference.cpp io/ego_kinematics.cpp io/scene_assembly.cpp io/womd_importer.cpp
          io/scenarionet_importer.cpp io/nuplan_importer.cpp io/importer.cpp
  PUBLIC_DEPS dplan_scenario dplan_npz
  PRIVATE_DEPS Boost::headers nlohmann_json::nlohmann_json GDAL::GDAL SQLite::SQLite3 OpenSSL::Crypto)


dplan_library(dplan_sim
  SOURCES sim/ego_state.cpp sim/controller.cpp sim/observation.cpp sim/idm_agents.cpp
          sim/path_geometry.cpp sim/planner.cpp sim/simulator.cpp
  PUBLIC_DEPS dplan_scenario
  PRIVATE_DEPS Eigen3::Eigen Boost::headers)

dplan_library(dplan_planners
  SOURCES planners/registry.cpp planners/log_replay_planner.cpp planners/idm_planner.cpp
  PUBLIC_DEPS dplan_sim
  PRIVATE_DEPS Boost::headers)

# Modules developed alongside (each folder has its own CMakeLists.txt).
# DPLAN_SKIP_MODULES (e.g. "world;viz") leaves modules out, for machines without SUMO or Cairo.
set(DPLAN_SKIP_MODULES "" CACHE STRING "Optional modules to leave out (world, guidance, viz)")
foreach(module metrics planners/pdm features model diffusion planners/diffusion world train guidance viz
               runner aggregate)
  if(module IN_LIST DPLAN_SKIP_MODULES)
    message(STATUS "dplan: leaving out ${module} (DPLAN_SKIP_MODULES)")
  elseif(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
