# nuPlan's closed-loop metrics, the CLS aggregator and open-loop plan errors.
dplan_library(dplan_metrics
  SOURCES savgol.cpp config.cpp route_objects.cpp collisions.cpp map_compliance.cpp progress.cpp
          comfort.cpp score.cpp open_loop.cpp
  PUBLIC_DEPS dplan_sim
  PRIVATE_DEPS Eigen3::Eigen Boost::headers)
