# PDM-Closed (tuplan_garage) and its pieces, added to the planners library.
target_sources(dplan_planners PRIVATE
  pdm_closed_planner.cpp path.cpp route.cpp centerline.cpp drivable_area.cpp observation.cpp idm_policy.cpp
  proposal_generator.cpp proposal_simulator.cpp comfort.cpp scorer.cpp emergency_brake.cpp
  factories.cpp)
dplan_planner_module(pdm_planner_factories)
target_link_libraries(dplan_planners PRIVATE Eigen3::Eigen)
set(DPLAN_HAVE_PDM ON PARENT_SCOPE)  # planners/diffusion adds diffusion-refine with it
