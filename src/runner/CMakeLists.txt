# dplan::runner: a planner over a set of scenarios in the closed loop (thread pool, scoring, the
# run directory's writer, shards and their merge).
dplan_library(dplan_runner
  SOURCES runner.cpp
  PUBLIC_DEPS dplan_planners dplan_metrics dplan_sim nlohmann_json::nlohmann_json
  PRIVATE_DEPS fmt::fmt)
