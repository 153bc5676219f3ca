# dplan_viz: renderer, GIF/MP4, plots, run directories and the HTML report; the report in
# headless Chromium (skips without it); dplan render/report end to end.
if(TARGET dplan_viz)
  find_package(GIF 5 REQUIRED)
  dplan_add_test(viz_test
    SOURCES unit/viz/renderer_test.cpp unit/viz/animation_test.cpp unit/viz/plot_test.cpp
            unit/viz/report_test.cpp
    LIBS dplan_viz GIF::GIF nlohmann_json::nlohmann_json)
  dplan_add_test(viz_browser_test SOURCES unit/viz/browser_test.cpp
    LIBS dplan_viz nlohmann_json::nlohmann_json LABELS integration)
  dplan_add_test(viz_cli_test SOURCES unit/viz/viz_cli_test.cpp
    LIBS dplan_viz nlohmann_json::nlohmann_json LABELS integration)
  if(TARGET dplan)
    add_dependencies(viz_cli_test dplan)
  endif()
endif()
