// The planner robustness suite: every planner (the baselines, and the Diffusion Planner and
// diffusion-refine with a random-weight tiny model when built) drives closed-loop simulations of
// broken scenes — empty map, no route, a route that does not connect, the ego far off any lane,
// NaN and infinite values in the agents, zero and 1,000 agents, degenerate polylines, absurd
// speeds and sizes. Nothing may throw, every recorded plan and simulated state must be finite,
// a non-ok plan must say why, and the metrics must score the result.
#include <gtest/gtest.h>
#include <sys/resource.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "dplan/core/error.hpp"
#include "dplan/metrics/score.hpp"
#include "dplan/planners/registry.hpp"
#include "dplan/sim/simulator.hpp"
#include "support/test_support.hpp"
#include "unit/features/test_scenes.hpp"
#ifdef DPLAN_HAVE_DIFFUSION
#include "dplan/model/checkpoint.hpp"
#include "dplan/model/normalizer.hpp"
#endif

namespace dplan::planners {
namespace {

namespace fs = std::filesystem;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// The shared test scene stretched to 60 steps (the ego at 10 m/s along y = 0, a lead, a cone).
scenario::Scenario base_scenario(const std::string& id) { return test::long_scenario(id, 60); }

scenario::Track vehicle(scenario::ElementId id) {
  scenario::Track t;
  t.id = id;
  t.source_id = "veh" + std::to_string(id);
  t.category = scenario::AgentCategory::kVehicle;
  return t;
}

struct BrokenScene {
  std::string name;
  std::function<void(scenario::Scenario&)> apply;
};

std::vector<BrokenScene> broken_scenes() {
  std::vector<BrokenScene> s;
  s.push_back({"empty_map", [](scenario::Scenario& sc) {
                 sc.map = scenario::Map();
                 sc.traffic_lights.clear();
               }});
  s.push_back({"no_route", [](scenario::Scenario& sc) { sc.route = {}; }});
  s.push_back({"route_not_connected", [](scenario::Scenario& sc) {
                 sc.route.roadblock_ids = {12, 999, 10};
                 sc.route.lane_ids = {4, 1};
               }});
  s.push_back({"ego_far_off_any_lane", [](scenario::Scenario& sc) {
                 for (auto& e : sc.ego.states) e.y += 400.0;
               }});
  s.push_back({"nan_in_agents", [](scenario::Scenario& sc) {
                 for (std::size_t t = 5; t < sc.tracks[0].states.size(); t += 3) {
                   sc.tracks[0].states[t].x = kNaN;
                   sc.tracks[0].states[t].heading = kNaN;
                 }
                 for (std::size_t t = 0; t < sc.tracks[1].states.size(); t += 2)
                   sc.tracks[1].states[t].vx = kInf;
               }});
  s.push_back({"nan_in_ego_future", [](scenario::Scenario& sc) {
                 for (std::size_t t = 30; t < sc.ego.states.size(); ++t) sc.ego.states[t].y = kNaN;
               }});
  s.push_back({"zero_agents", [](scenario::Scenario& sc) { sc.tracks.clear(); }});
  s.push_back({"thousand_agents", [](scenario::Scenario& sc) {
                 sc.tracks.clear();
                 for (int i = 0; i < 1000; ++i) {
                   scenario::Track t = vehicle(100 + i);
                   const double x = -300.0 + 0.6 * i, y = (i % 2 ? 1.0 : -1.0) * (8.0 + (i % 37));
                   t.states.assign(sc.timestamps_us.size(),
                                   {x, y, 0.3 * (i % 7), 5.0, 0.0, 4.5, 1.9, 1.5, true});
                   sc.tracks.push_back(std::move(t));
                 }
               }});
  s.push_back({"degenerate_polylines", [](scenario::Scenario& sc) {
                 scenario::MapData m = sc.map.data();
                 // A lane of one repeated point, and a connector of two identical points.
                 m.lanes[1].centerline = geometry::Polyline({{50.0, 3.5}, {50.0, 3.5}});
                 m.lanes[1].left_boundary = geometry::Polyline({{50.0, 5.25}});
                 m.lane_connectors[0].centerline = geometry::Polyline({{100.0, 0.0}, {100.0, 0.0}});
                 sc.map = scenario::Map(std::move(m));
               }});
  s.push_back({"absurd_speeds_and_sizes", [](scenario::Scenario& sc) {
                 for (auto& st : sc.tracks[0].states) {
                   st.vx = 1e6;
                   st.length = 1e4;
                   st.width = 1e3;
                 }
                 for (auto& st : sc.tracks[1].states) st.length = st.width = 0.0;
                 for (auto& e : sc.ego.states) e.v_lon = 300.0;
               }});
  return s;
}

bool finite(const sim::EgoDynamicState& s) {
  return std::isfinite(s.rear_axle.x) && std::isfinite(s.rear_axle.y) &&
         std::isfinite(s.rear_axle.heading) && std::isfinite(s.v_lon) && std::isfinite(s.v_lat) &&
         std::isfinite(s.a_lon) && std::isfinite(s.a_lat) && std::isfinite(s.steering_angle);
}

class Robustness : public ::testing::TestWithParam<std::string> {
 protected:
  std::unique_ptr<sim::Planner> make() {
    PlannerOptions o;
#ifdef DPLAN_HAVE_DIFFUSION
    if (GetParam().rfind("diffusion", 0) == 0) {
      // A random tiny model: its plans are arbitrary, which is what a robustness test wants.
      static const fs::path path = [] {
        const fs::path p = fs::temp_directory_path() / "dplan-robustness-tiny.dpt";
        model::DiffusionPlanner net(model::ModelConfig::named("tiny"), 5);
        model::save_checkpoint(model::Checkpoint::from_model(net, model::Normalization::official()),
                               p);
        return p;
      }();
      o.checkpoint = path.string();
      o.samples = GetParam() == "diffusion-refine" ? 2 : 1;
    }
#endif
    return make_planner(GetParam(), o);
  }
};

TEST_P(Robustness, BrokenScenesGiveFinitePlansAndAScore) {
  for (const BrokenScene& b : broken_scenes()) {
    SCOPED_TRACE(b.name);
    scenario::Scenario sc = base_scenario("robust-" + b.name);
    b.apply(sc);
    auto planner = make();
    sim::SimulationConfig cfg;
    cfg.record_plans = true;
    cfg.max_duration_s = 3.0;
    sim::SimulationHistory h;
    ASSERT_NO_THROW(h = sim::simulate(sc, *planner, cfg));
    ASSERT_GT(h.num_iterations(), 20u);
    for (std::size_t i = 0; i < h.plans.size(); ++i) {
      for (const auto& s : h.plans[i].trajectory.states()) {
        ASSERT_TRUE(finite(s)) << "plan " << i << " (" << h.plan_messages[i] << ")";
      }
      if (h.plan_status[i] != sim::PlanStatus::kOk) {
        EXPECT_FALSE(h.plan_messages[i].empty()) << i;
      }
    }
    for (const auto& e : h.ego) ASSERT_TRUE(finite(e));
    metrics::ScenarioScore score;
    ASSERT_NO_THROW(score = metrics::score_scenario(h, sc));
    EXPECT_TRUE(std::isfinite(score.score)) << score.score;
  }
}

// The scene again, inside a 50 km x 10 km map (20,000 more lanes in a grid of 250 m blocks, at
// least 1 km away) with 3,000 more vehicles driving on it (at least 1 km away). Nothing of it
// is within any planner's feature or search radius, so it must cost (nearly) nothing per plan.
scenario::Scenario far_away_world(const std::string& id) {
  scenario::Scenario sc = base_scenario(id);
  scenario::MapData m = sc.map.data();
  scenario::ElementId next = 100000;
  for (int row = 0; row < 40; ++row) {
    const double y = 1000.0 + 250.0 * row;
    for (int col = 0; col < 500; ++col) {
      const double x0 = -25000.0 + 100.0 * col;
      scenario::Lane l;
      l.id = next++;
      l.source_id = "far" + std::to_string(l.id);
      std::vector<geometry::Vec2> c, lb, rb;
      for (int k = 0; k <= 10; ++k) {
        const double x = x0 + 9.5 * k;
        c.push_back({x, y});
        lb.push_back({x, y + 1.75});
        rb.push_back({x, y - 1.75});
      }
      l.centerline = geometry::Polyline(c);
      l.left_boundary = geometry::Polyline(lb);
      l.right_boundary = geometry::Polyline(rb);
      l.polygon = geometry::polygon_from_boundaries(lb, rb);
      l.width_m = 3.5;
      l.speed_limit_mps = 15.0;
      m.lanes.push_back(std::move(l));
    }
  }
  sc.map = scenario::Map(std::move(m));
  for (int i = 0; i < 3000; ++i) {
    scenario::Track t = vehicle(10000 + i);
    const double x = -24000.0 + 16.0 * i, y = 1000.0 + 250.0 * (i % 40);
    t.states.resize(sc.timestamps_us.size());
    for (std::size_t k = 0; k < t.states.size(); ++k)
      t.states[k] = {x + 1.0 * static_cast<double>(k), y, 0.0, 10.0, 0.0, 4.5, 1.9, 1.5, true};
    sc.tracks.push_back(std::move(t));
  }
  return sc;
}

double median_plan_seconds(const sim::SimulationHistory& h) {
  std::vector<double> v = h.plan_seconds;
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

long max_rss_kb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss;
}

// Resource bounds: time and memory per plan must not grow with far-away agents or map size.
// The bound is generous (3x the small scene's median plan time plus 5 ms; 64 MB of peak memory
// for the whole simulation) so that a loaded machine does not fail it, but a planner that scans
// the 20,000 lanes or 3,000 agents each plan (or copies the map) is far outside it.
TEST_P(Robustness, FarAwayMapAndAgentsDoNotCostMorePerPlan) {
  const scenario::Scenario big = far_away_world("robust-far-away");
  sim::SimulationConfig cfg;
  cfg.max_duration_s = 3.0;
  // Warm up (a model's first call allocates its workspace), then the small scene, then the big.
  {
    auto planner = make();
    sim::simulate(base_scenario("robust-warm-up"), *planner, cfg);
  }
  auto small_planner = make();
  const sim::SimulationHistory small =
      sim::simulate(base_scenario("robust-small"), *small_planner, cfg);
  auto big_planner = make();
  const long rss_before = max_rss_kb();
  const sim::SimulationHistory far = sim::simulate(big, *big_planner, cfg);
  const long rss_growth_mb = (max_rss_kb() - rss_before) / 1024;
  const double t_small = median_plan_seconds(small), t_big = median_plan_seconds(far);
  EXPECT_LE(t_big, 3.0 * t_small + 0.005)
      << "median plan time " << 1e3 * t_small << " ms -> " << 1e3 * t_big << " ms";
  EXPECT_LE(rss_growth_mb, 64) << "peak memory grew by " << rss_growth_mb << " MB";
  // The far-away world changes nothing the planner can see: the same driven path.
  ASSERT_EQ(small.ego.size(), far.ego.size());
  for (std::size_t i = 0; i < small.ego.size(); ++i) {
    ASSERT_NEAR(small.ego[i].rear_axle.x, far.ego[i].rear_axle.x, 1e-6) << i;
    ASSERT_NEAR(small.ego[i].rear_axle.y, far.ego[i].rear_axle.y, 1e-6) << i;
  }
  std::printf(
      "[ bound    ] %s: median plan %.2f ms (scene) vs %.2f ms (50 km map, 3,000 more "
      "agents), peak memory +%ld MB\n",
      GetParam().c_str(), 1e3 * t_small, 1e3 * t_big, rss_growth_mb);
}

// The simulation itself cannot start from an ego state that is not finite: a clear DataError
// before any planner runs (and no crash).
TEST(RobustnessStart, ANonFiniteEgoStartIsAClearError) {
  scenario::Scenario sc = base_scenario("robust-ego-start");
  sc.ego.states[static_cast<std::size_t>(sc.current_step)].x = kNaN;
  auto planner = make_planner("idm", {});
  EXPECT_THROW(sim::simulate(sc, *planner, {}), DataError);
}

INSTANTIATE_TEST_SUITE_P(EveryPlanner, Robustness, ::testing::ValuesIn(planner_names()),
                         [](const auto& info) {
                           std::string n = info.param;
                           for (char& c : n)
                             c = std::isalnum(static_cast<unsigned char>(c)) ? c : '_';
                           return n;
                         });

}  // namespace
}  // namespace dplan::planners
