# nuPlan closed-loop metrics, the CLS aggregator and open-loop errors (dplan_metrics).
dplan_add_test(metrics_test
  SOURCES unit/metrics/savgol_test.cpp unit/metrics/route_objects_test.cpp unit/metrics/metrics_test.cpp
          unit/metrics/open_loop_test.cpp
  LIBS dplan_metrics)
