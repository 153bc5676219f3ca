# The Python module `dplan` (pybind11): the package directory build/<preset>/python/dplan
# holds __init__.py and the extension _core; PYTHONPATH=build/<preset>/python makes it
# importable (docs/python.md). Installed to PREFIX/lib/python3/dist-packages/dplan.
set(DPLAN_PYTHON_PACKAGE_DIR ${PROJECT_BINARY_DIR}/python/dplan)
pybind11_add_module(dplan_python MODULE NO_EXTRAS  # no LTO: links like the rest of dplan
  src/module.cpp src/convert.cpp src/store.cpp src/features.cpp src/simulate.cpp src/planner.cpp)
set_target_properties(dplan_python PROPERTIES
  OUTPUT_NAME _core
  LIBRARY_OUTPUT_DIRECTORY ${DPLAN_PYTHON_PACKAGE_DIR})
target_include_directories(dplan_python PRIVATE ${PROJECT_BINARY_DIR}/generated)
target_link_libraries(dplan_python PRIVATE
  dplan_runner dplan_planners dplan_diffusion_planner dplan_features dplan_model dplan_scenario
  dplan_warnings)
# The pure-Python part of the package, next to the extension.
add_custom_command(TARGET dplan_python POST_BUILD
  COMMAND ${CMAKE_COMMAND} -E copy_if_different ${CMAKE_CURRENT_SOURCE_DIR}/dplan/__init__.py
          ${DPLAN_PYTHON_PACKAGE_DIR}/__init__.py)
set(DPLAN_INSTALL_PYTHONDIR lib/python3/dist-packages CACHE STRING
    "Where cmake --install puts the Python package dplan (relative to the prefix)")
install(TARGETS dplan_python LIBRARY DESTINATION ${DPLAN_INSTALL_PYTHONDIR}/dplan)
install(FILES dplan/__init__.py DESTINATION ${DPLAN_INSTALL_PYTHONDIR}/dplan)
