dplan_add_test(sim_test SOURCES unit/sim/controller_test.cpp unit/sim/simulator_test.cpp LIBS dplan_sim dplan_planners Eigen3::Eigen)
