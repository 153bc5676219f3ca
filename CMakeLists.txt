cmake_minimum_required(VERSION 3.21)
project(dplan VERSION 0.1.0 LANGUAGES C CXX)

# dplan: a C++ implementation of Diffusion Planner (Zheng et al., ICLR 2025).
# Every dependency comes from a system package (Debian bookworm); nothing is downloaded.

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

option(DPLAN_BUILD_TESTS "Build the unit and integration tests" ${PROJECT_IS_TOP_LEVEL})
option(DPLAN_BUILD_APPS "Build the dplan command-line tool" ${PROJECT_IS_TOP_LEVEL})
option(DPLAN_BUILD_BENCH "Build the benchmarks" ${PROJECT_IS_TOP_LEVEL})
option(DPLAN_WERROR "Treat compiler warnings as errors" OFF)
option(DPLAN_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(DPLAN_FUZZ "Build the libFuzzer targets in tests/fuzz (clang; needs no libtorch)" OFF)
# The Python module (python/, docs/python.md): on when pybind11 and Python's headers are found,
# off in the sanitizer and fuzz builds (an instrumented extension needs an instrumented Python).
if(DPLAN_SANITIZE OR DPLAN_FUZZ)
  set(DPLAN_PYTHON_DEFAULT OFF)
else()
  set(DPLAN_PYTHON_DEFAULT ${PROJECT_IS_TOP_LEVEL})
endif()
option(DPLAN_BUILD_PYTHON "Build the Python module dplan (pybind11) when pybind11 is found"
       ${DPLAN_PYTHON_DEFAULT})

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(dplan_helpers)

# ---- dependencies -----------------------------------------------------------------------------
find_package(Threads REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(nlohmann_json 3.9 REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(spdlog CONFIG REQUIRED)
find_package(fmt CONFIG REQUIRED)
find_package(Boost 1.71 REQUIRED)            # header-only parts: Geometry (polygons, R-trees)
find_package(Protobuf REQUIRED)
find_package(ZLIB REQUIRED)
# libzip (.npz files). Its CMake package on Debian bookworm lists the zipcmp/zipmerge/ziptool
# executables, which live in other packages, and fails without them: use pkg-config instead.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET GLOBAL libzip)
add_library(libzip::zip ALIAS PkgConfig::LIBZIP)
find_package(zstd CONFIG REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(GDAL CONFIG REQUIRED)          # GeoPackage reading + PROJ reprojection (nuPlan maps)
if(DPLAN_FUZZ)
  find_package(Torch QUIET)                 # the fuzz targets read outside data without libtorch
else()
  find_package(Torch REQUIRED)
endif()
find_package(SUMO CONFIG QUIET)             # embedded world (libsumo); optional until it is used

if(DPLAN_BUILD_TESTS)
  find_package(GTest REQUIRED)
endif()
if(DPLAN_BUILD_BENCH)
  find_package(benchmark REQUIRED)
endif()

dplan_git_revision(DPLAN_GIT_REVISION)
configure_file(cmake/version.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/dplan/core/version.hpp @ONLY)

if(DPLAN_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "DPLAN_FUZZ needs clang (libFuzzer): CC=clang CXX=clang++ cmake ...")
  endif()
  # Coverage feedback and sanitizers in every library the fuzz targets reach (tests/fuzz/README.md).
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
add_subdirectory(src)
if(DPLAN_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
if(DPLAN_BUILD_APPS)
  add_subdirectory(apps/dplan)
endif()
if(DPLAN_BUILD_PYTHON)
  # Debian's /usr/bin/python3 (its numpy and torch), not whatever python3 comes first on PATH.
  if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python3_EXECUTABLE /usr/bin/python3)
  endif()
  find_package(Python3 COMPONENTS Interpreter Development.Module QUIET)
  if(Python3_FOUND)
    set(PYBIND11_FINDPYTHON ON)
    find_package(pybind11 CONFIG QUIET)
  endif()
  if(pybind11_FOUND AND TARGET dplan_runner AND TARGET dplan_diffusion_planner)
    add_subdirectory(python)
  else()
    message(STATUS "dplan: the Python module is left out (needs pybind11-dev, python3-dev, "
                   "the runner and the diffusion planner)")
  endif()
endif()
if(DPLAN_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

# ---- install: cmake --install BUILD --prefix PREFIX (docs/api.md) ------------------------------
# bin/dplan, the static libraries, the public headers, share/dplan/models and the CMake package
# (find_package(dplan) -> dplan::<module>).
include(CMakePackageConfigHelpers)
set(DPLAN_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/dplan)
set(DPLAN_INSTALL_MODELDIR ${CMAKE_INSTALL_DATADIR}/dplan/models)
install(DIRECTORY include/dplan DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES ${PROJECT_BINARY_DIR}/generated/dplan/core/version.hpp
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/dplan/core)
install(FILES ${PROJECT_BINARY_DIR}/generated/dplan/scenario.pb.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/dplan)
install(FILES models/dplan-world.dpt models/dplan-world-official.dpt models/README.md
              models/train_world.json
        DESTINATION ${DPLAN_INSTALL_MODELDIR})
if(TARGET dplan)
  install(TARGETS dplan RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()
if(TARGET dplan_world)
  set(DPLAN_PACKAGE_WITH_WORLD TRUE)
else()
  set(DPLAN_PACKAGE_WITH_WORLD FALSE)
endif()
if(TARGET dplan_viz)
  set(DPLAN_PACKAGE_WITH_VIZ TRUE)
else()
  set(DPLAN_PACKAGE_WITH_VIZ FALSE)
endif()
install(EXPORT dplanTargets NAMESPACE dplan:: DESTINATION ${DPLAN_INSTALL_CMAKEDIR})
configure_package_config_file(cmake/dplanConfig.cmake.in
  ${PROJECT_BINARY_DIR}/dplanConfig.cmake INSTALL_DESTINATION ${DPLAN_INSTALL_CMAKEDIR}
  PATH_VARS DPLAN_INSTALL_MODELDIR)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/dplanConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/dplanConfig.cmake ${PROJECT_BINARY_DIR}/dplanConfigVersion.cmake
        DESTINATION ${DPLAN_INSTALL_CMAKEDIR})
if(DPLAN_BUILD_BENCH)
  add_subdirectory(bench)
endif()

# ---- packages: `cpack -G DEB` (or TGZ) in the build directory, from the install rules above ----
set(CPACK_PACKAGE_NAME dplan)
set(CPACK_PACKAGE_VENDOR dplan)
set(CPACK_PACKAGE_CONTACT "dplan maintainers <dplan@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY
    "Diffusion Planner in C++: the planner, its training, guidance and closed-loop evaluation")
set(CPACK_GENERATOR TGZ)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)  # run-time dependencies from the binaries (dpkg-shlibdeps)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
include(CPack)

# The layering, checked on every configure (cmake/dplan_layering.cmake).
include(dplan_layering)
dplan_forbid_links(dplan_model GDAL::GDAL SQLite::SQLite3 dplan_io dplan_scenario)
dplan_forbid_links(dplan_npz GDAL::GDAL SQLite::SQLite3 torch)
dplan_forbid_links(dplan_features GDAL::GDAL dplan_io torch)
foreach(module dplan_scenario dplan_sim dplan_metrics)
  dplan_forbid_links(${module} torch dplan_model dplan_features)
endforeach()
