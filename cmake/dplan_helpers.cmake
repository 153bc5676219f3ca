# Shared build helpers: warnings, sanitizers, the test helper and the git revision.
include(GNUInstallDirs)

add_library(dplan_warnings INTERFACE)
target_compile_options(dplan_warnings INTERFACE -Wall -Wextra -Wno-unused-parameter
  # Boost.Geometry's overlay code trips GCC's flow analysis (false positives in its headers).
  $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)
if(DPLAN_WERROR)
  target_compile_options(dplan_warnings INTERFACE -Werror)
endif()

add_library(dplan_sanitizers INTERFACE)
# Static libraries carry their private link dependencies into the export: these two go too.
install(TARGETS dplan_warnings dplan_sanitizers EXPORT dplanTargets)
if(DPLAN_SANITIZE)
  target_compile_options(dplan_sanitizers INTERFACE -fsanitize=address,undefined
                         -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(dplan_sanitizers INTERFACE -fsanitize=address,undefined)
endif()

# dplan_library(NAME SOURCES ... DEPS ...): one library per module, public headers in include/.
# Installed into the `dplanTargets` export as dplan::<module> (dplan_model -> dplan::model).
function(dplan_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(${name} ${ARG_SOURCES})
  string(REGEX REPLACE "^dplan_" "" short ${name})
  add_library(dplan::${short} ALIAS ${name})
  set_target_properties(${name} PROPERTIES EXPORT_NAME ${short})
  target_include_directories(${name} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
    $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/generated>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/src)
  target_link_libraries(${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS}
                        dplan_warnings dplan_sanitizers)
  install(TARGETS ${name} EXPORT dplanTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
endfunction()

# dplan_add_test(NAME SOURCES ... LIBS ... LABELS ...): one GoogleTest executable, one CTest entry.
function(dplan_add_test name)
  cmake_parse_arguments(ARG "" "TIMEOUT" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} dplan_test_support GTest::gtest GTest::gtest_main
                        dplan_warnings dplan_sanitizers)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR}/src)
  add_test(NAME ${name} COMMAND ${name})
  if(NOT ARG_LABELS)
    set(ARG_LABELS unit)
  endif()
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 600)
  endif()
  set_tests_properties(${name} PROPERTIES LABELS "${ARG_LABELS}" TIMEOUT ${ARG_TIMEOUT}
    ENVIRONMENT "DPLAN_SHARED_DATA=${DPLAN_SHARED_DATA};DPLAN_BINARY_DIR=${PROJECT_BINARY_DIR};SUMO_HOME=/usr/share/sumo")
endfunction()

function(dplan_git_revision out_var)
  set(rev "unknown")
  find_package(Git QUIET)
  if(GIT_FOUND)
    execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse --short=12 HEAD
      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} OUTPUT_VARIABLE git_rev
      OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET RESULT_VARIABLE git_rc)
    if(git_rc EQUAL 0 AND git_rev)
      set(rev "${git_rev}")
      execute_process(COMMAND ${GIT_EXECUTABLE} status --porcelain --untracked-files=no
        WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} OUTPUT_VARIABLE git_dirty ERROR_QUIET)
      if(git_dirty)
        set(rev "${rev}-dirty")
      endif()
    endif()
  endif()
  set(${out_var} "${rev}" PARENT_SCOPE)
endfunction()

# Where the shared (read-only, non-redistributable) data lives; tests skip cleanly without it.
if(NOT DEFINED DPLAN_SHARED_DATA)
  get_filename_component(DPLAN_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)
endif()

# dplan_planner_module(FUNCTION): a planner module's `std::vector<planners::PlannerFactory>
# FUNCTION()`, which the registry calls (src/CMakeLists.txt writes the list it includes).
function(dplan_planner_module fn)
  set_property(GLOBAL APPEND PROPERTY DPLAN_PLANNER_MODULES ${fn})
endfunction()
