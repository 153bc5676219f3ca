// dplan.Store and dplan.Scenario: a scenario store opened read-only, its index, and scenarios
// with their ego, agents, map layers and route as NumPy arrays and plain Python objects.
#include "dplan/scenario/store.hpp"

#include <pybind11/stl.h>

#include <string>

#include "bindings.hpp"

namespace dplan::python {

namespace {

using scenario::Scenario;
using scenario::ScenarioStore;

py::array_t<double> points(const std::vector<geometry::Vec2>& pts) {
  py::array_t<double> a({static_cast<py::ssize_t>(pts.size()), py::ssize_t{2}});
  auto v = a.mutable_unchecked<2>();
  for (std::size_t i = 0; i < pts.size(); ++i) {
    v(static_cast<py::ssize_t>(i), 0) = pts[i].x;
    v(static_cast<py::ssize_t>(i), 1) = pts[i].y;
  }
  return a;
}

py::dict polygon(const geometry::Polygon& p) {
  py::list holes;
  for (const auto& h : p.holes) holes.append(points(h));
  py::dict d;
  d["outer"] = points(p.outer);
  d["holes"] = holes;
  return d;
}

py::object optional_id(scenario::ElementId id) {
  return id == scenario::kNoId ? py::object(py::none()) : py::object(py::int_(id));
}

py::dict lane(const scenario::Lane& l) {
  py::dict d;
  d["id"] = l.id;
  d["source_id"] = l.source_id;
  d["is_connector"] = l.is_connector;
  d["type"] = scenario::to_string(l.type);
  d["centerline"] = points(l.centerline.points());
  d["left_boundary"] = points(l.left_boundary.points());
  d["right_boundary"] = points(l.right_boundary.points());
  d["polygon"] = polygon(l.polygon);
  d["width_m"] = l.width_m;
  d["speed_limit_mps"] =
      l.speed_limit_mps ? py::object(py::float_(*l.speed_limit_mps)) : py::none();
  d["roadblock_id"] = optional_id(l.roadblock_id);
  d["incoming"] = l.incoming;
  d["outgoing"] = l.outgoing;
  d["left_neighbor"] = optional_id(l.left_neighbor);
  d["right_neighbor"] = optional_id(l.right_neighbor);
  d["traffic_light_link"] = l.traffic_light_link;
  d["stop_line_ids"] = l.stop_line_ids;
  return d;
}

py::dict roadblock(const scenario::Roadblock& r) {
  py::dict d;
  d["id"] = r.id;
  d["source_id"] = r.source_id;
  d["is_connector"] = r.is_connector;
  d["lane_ids"] = r.lane_ids;
  d["incoming"] = r.incoming;
  d["outgoing"] = r.outgoing;
  d["polygon"] = polygon(r.polygon);
  d["intersection_id"] = optional_id(r.intersection_id);
  return d;
}

template <class T, class F>
py::list rows(const std::vector<T>& items, F&& row) {
  py::list out;
  for (const T& x : items) out.append(row(x));
  return out;
}

// Every map layer: lists of dicts, geometry as (n, 2) float64 arrays (world frame, metres).
py::dict map_layers(const scenario::MapData& m) {
  py::dict d;
  d["name"] = m.name;
  d["lanes"] = rows(m.lanes, lane);
  d["lane_connectors"] = rows(m.lane_connectors, lane);
  d["roadblocks"] = rows(m.roadblocks, roadblock);
  d["roadblock_connectors"] = rows(m.roadblock_connectors, roadblock);
  d["stop_lines"] = rows(m.stop_lines, [](const scenario::StopLine& s) {
    py::dict r;
    r["id"] = s.id;
    r["source_id"] = s.source_id;
    r["type"] = scenario::to_string(s.type);
    r["polygon"] = polygon(s.polygon);
    r["lane_ids"] = s.lane_ids;
    return r;
  });
  d["crosswalks"] = rows(m.crosswalks, [](const scenario::Crosswalk& c) {
    py::dict r;
    r["id"] = c.id;
    r["source_id"] = c.source_id;
    r["polygon"] = polygon(c.polygon);
    return r;
  });
  d["intersections"] = rows(m.intersections, [](const scenario::Intersection& i) {
    py::dict r;
    r["id"] = i.id;
    r["source_id"] = i.source_id;
    r["type"] = scenario::to_string(i.type);
    r["polygon"] = polygon(i.polygon);
    return r;
  });
  d["road_lines"] = rows(m.road_lines, [](const scenario::RoadLine& l) {
    py::dict r;
    r["id"] = l.id;
    r["source_id"] = l.source_id;
    r["type"] = scenario::to_string(l.type);
    r["line"] = points(l.line.points());
    return r;
  });
  d["drivable_areas"] = rows(m.drivable_areas, [](const scenario::DrivableArea& a) {
    py::dict r;
    r["id"] = a.id;
    r["source_id"] = a.source_id;
    r["kind"] = a.kind;
    r["polygon"] = polygon(a.polygon);
    return r;
  });
  return d;
}

py::dict vehicle(const scenario::VehicleParameters& v) {
  py::dict d;
  d["name"] = v.name;
  d["width_m"] = v.width_m;
  d["length_m"] = v.length_m;
  d["height_m"] = v.height_m;
  d["wheelbase_m"] = v.wheelbase_m;
  d["rear_axle_to_front_m"] = v.rear_axle_to_front_m;
  d["rear_axle_to_rear_m"] = v.rear_axle_to_rear_m;
  return d;
}

// The ego track: states (T, 9) float64 [x, y, heading, v_lon, v_lat, a_lon, a_lat,
// steering_angle, yaw_rate] (rear axle, world frame; velocities body frame), valid (T,).
py::dict ego(const scenario::EgoTrack& e) {
  const auto n = static_cast<py::ssize_t>(e.states.size());
  py::array_t<double> states({n, py::ssize_t{9}});
  py::array_t<bool> valid(n);
  auto s = states.mutable_unchecked<2>();
  auto v = valid.mutable_unchecked<1>();
  for (py::ssize_t t = 0; t < n; ++t) {
    const scenario::EgoState& x = e.states[static_cast<std::size_t>(t)];
    const double row[9] = {x.x,     x.y,     x.heading,        x.v_lon,   x.v_lat,
                           x.a_lon, x.a_lat, x.steering_angle, x.yaw_rate};
    for (py::ssize_t c = 0; c < 9; ++c) s(t, c) = row[c];
    v(t) = x.valid;
  }
  py::dict d;
  d["states"] = states;
  d["valid"] = valid;
  d["columns"] = std::vector<std::string>{"x",     "y",     "heading",        "v_lon",   "v_lat",
                                          "a_lon", "a_lat", "steering_angle", "yaw_rate"};
  d["vehicle"] = vehicle(e.vehicle);
  d["source_id"] = e.source_id;
  d["inferred"] = e.inferred;
  return d;
}

// Every other object: states (N, T, 8) float64 [x, y, heading, vx, vy, length, width, height]
// (box centre, world frame), valid (N, T), ids (N,), categories and source ids (N strings).
py::dict agents(const Scenario& sc) {
  const auto n = static_cast<py::ssize_t>(sc.tracks.size());
  const auto steps = static_cast<py::ssize_t>(sc.num_steps());
  py::array_t<double> states({n, steps, py::ssize_t{8}});
  py::array_t<bool> valid({n, steps});
  py::array_t<std::int64_t> ids(n);
  std::fill_n(states.mutable_data(), states.size(), 0.0);
  std::fill_n(valid.mutable_data(), valid.size(), false);
  auto s = states.mutable_unchecked<3>();
  auto v = valid.mutable_unchecked<2>();
  py::list categories, source_ids;
  for (py::ssize_t i = 0; i < n; ++i) {
    const scenario::Track& tr = sc.tracks[static_cast<std::size_t>(i)];
    ids.mutable_at(i) = tr.id;
    categories.append(scenario::to_string(tr.category));
    source_ids.append(tr.source_id);
    const auto len = std::min(steps, static_cast<py::ssize_t>(tr.states.size()));
    for (py::ssize_t t = 0; t < len; ++t) {
      const scenario::AgentState& x = tr.states[static_cast<std::size_t>(t)];
      const double row[8] = {x.x, x.y, x.heading, x.vx, x.vy, x.length, x.width, x.height};
      for (py::ssize_t c = 0; c < 8; ++c) s(i, t, c) = row[c];
      v(i, t) = x.valid;
    }
  }
  py::dict d;
  d["ids"] = ids;
  d["source_ids"] = source_ids;
  d["categories"] = categories;
  d["states"] = states;
  d["valid"] = valid;
  d["columns"] =
      std::vector<std::string>{"x", "y", "heading", "vx", "vy", "length", "width", "height"};
  return d;
}

py::dict traffic_lights(const Scenario& sc) {
  const auto n = static_cast<py::ssize_t>(sc.traffic_lights.size());
  const auto steps = static_cast<py::ssize_t>(sc.num_steps());
  py::array_t<std::int64_t> ids(n);
  py::array_t<std::uint8_t> states({n, steps});
  std::fill_n(states.mutable_data(), states.size(),
              static_cast<std::uint8_t>(scenario::TrafficLightState::kUnknown));
  auto s = states.mutable_unchecked<2>();
  for (py::ssize_t i = 0; i < n; ++i) {
    const auto& tl = sc.traffic_lights[static_cast<std::size_t>(i)];
    ids.mutable_at(i) = tl.lane_connector_id;
    const auto len = std::min(steps, static_cast<py::ssize_t>(tl.states.size()));
    for (py::ssize_t t = 0; t < len; ++t)
      s(i, t) = static_cast<std::uint8_t>(tl.states[static_cast<std::size_t>(t)]);
  }
  py::dict d;
  d["lane_connector_ids"] = ids;
  d["states"] = states;
  d["state_names"] = std::vector<std::string>{"green", "yellow", "red", "unknown"};
  return d;
}

py::dict entry(const scenario::StoreEntry& e) {
  py::dict d;
  d["id"] = e.id;
  d["source"] = e.source;
  d["dataset"] = e.dataset;
  d["split"] = e.split;
  d["city"] = e.city;
  d["tags"] = e.tags;
  d["num_steps"] = e.num_steps;
  d["dt_s"] = e.dt_s;
  d["duration_s"] = e.duration_s;
  d["num_agents"] = e.num_agents;
  return d;
}

scenario::StoreFilter make_filter(const std::optional<std::string>& split,
                                  const std::optional<std::string>& tag,
                                  const std::optional<std::string>& source,
                                  const std::optional<std::vector<std::string>>& ids,
                                  const std::optional<std::size_t>& limit) {
  scenario::StoreFilter f;
  f.split = split;
  f.tag = tag;
  f.source = source;
  if (ids) f.ids = *ids;
  f.limit = limit;
  return f;
}

void register_scenario(py::module_& m) {
  py::class_<Scenario, std::shared_ptr<Scenario>>(
      m, "Scenario",
      "One scenario of a store. Properties convert on access (a copy each time: keep the "
      "result); arrays are NumPy, world frame, metres, radians, seconds.")
      .def_readonly("id", &Scenario::id)
      .def_readonly("source", &Scenario::source)
      .def_readonly("dataset", &Scenario::dataset)
      .def_readonly("split", &Scenario::split)
      .def_readonly("city", &Scenario::city)
      .def_readonly("tags", &Scenario::tags)
      .def_readonly("dt_s", &Scenario::dt_s)
      .def_readonly("current_step", &Scenario::current_step)
      .def_readonly("notes", &Scenario::notes)
      .def_property_readonly("num_steps", &Scenario::num_steps)
      .def_property_readonly("last_simulation_step", &Scenario::last_simulation_step)
      .def_property_readonly("duration_s", &Scenario::duration_s)
      .def_property_readonly(
          "timestamps_us",
          [](const Scenario& s) {
            return copy_array(s.timestamps_us, {static_cast<py::ssize_t>(s.timestamps_us.size())});
          })
      .def_property_readonly("frame",
                             [](const Scenario& s) {
                               py::dict d;
                               d["crs"] = s.frame.crs;
                               d["origin_x"] = s.frame.origin_x;
                               d["origin_y"] = s.frame.origin_y;
                               return d;
                             })
      .def_property_readonly("ego", [](const Scenario& s) { return ego(s.ego); })
      .def_property_readonly("agents", &agents)
      .def_property_readonly("map", [](const Scenario& s) { return map_layers(s.map.data()); })
      .def_property_readonly("route",
                             [](const Scenario& s) {
                               py::dict d;
                               d["roadblock_ids"] = s.route.roadblock_ids;
                               d["lane_ids"] = s.route.lane_ids;
                               return d;
                             })
      .def_property_readonly("mission_goal",
                             [](const Scenario& s) -> py::object {
                               if (!s.mission_goal) return py::none();
                               return py::make_tuple(s.mission_goal->x, s.mission_goal->y,
                                                     s.mission_goal->heading);
                             })
      .def_property_readonly("traffic_lights", &traffic_lights)
      .def("__repr__", [](const Scenario& s) {
        return "<dplan.Scenario '" + s.id + "' " + std::to_string(s.num_steps()) + " steps, " +
               std::to_string(s.tracks.size()) + " agents>";
      });
}

}  // namespace

void register_store(py::module_& m) {
  register_scenario(m);
  py::class_<ScenarioStore>(m, "Store", "A dplan scenario store (SQLite), opened read-only.")
      .def(py::init([](const std::string& path) {
             return std::make_unique<ScenarioStore>(ScenarioStore::open(path));
           }),
           py::arg("path"), "Opens a store; raises dplan.StoreError naming the path otherwise.")
      .def_property_readonly("path", [](const ScenarioStore& s) { return s.path().string(); })
      .def("__len__", &ScenarioStore::size)
      .def("__contains__", &ScenarioStore::contains)
      .def(
          "list",
          [](const ScenarioStore& s, const std::optional<std::string>& split,
             const std::optional<std::string>& tag, const std::optional<std::string>& source,
             const std::optional<std::vector<std::string>>& ids,
             const std::optional<std::size_t>& limit) {
            py::list out;
            for (const auto& e : s.list(make_filter(split, tag, source, ids, limit)))
              out.append(entry(e));
            return out;
          },
          py::arg("split") = py::none(), py::arg("tag") = py::none(),
          py::arg("source") = py::none(), py::arg("ids") = py::none(),
          py::arg("limit") = py::none(),
          "Index rows (dicts) matching every given filter, in the store's order.")
      .def(
          "ids",
          [](const ScenarioStore& s, const std::optional<std::string>& split,
             const std::optional<std::string>& tag, const std::optional<std::size_t>& limit) {
            std::vector<std::string> out;
            for (const auto& e : s.list(make_filter(split, tag, std::nullopt, std::nullopt, limit)))
              out.push_back(e.id);
            return out;
          },
          py::arg("split") = py::none(), py::arg("tag") = py::none(), py::arg("limit") = py::none(),
          "The ids of list(...).")
      .def(
          "load",
          [](const ScenarioStore& s, const std::string& id) {
            std::shared_ptr<Scenario> sc;
            {
              py::gil_scoped_release nogil;
              sc = std::make_shared<Scenario>(s.load(id));
            }
            return sc;
          },
          py::arg("id"), "One scenario; raises dplan.StoreError for an unknown id.")
      .def("summary",
           [](const ScenarioStore& s) {
             const scenario::StoreSummary x = s.summary();
             py::dict d;
             d["num_scenarios"] = x.num_scenarios;
             d["by_source"] = x.by_source;
             d["by_split"] = x.by_split;
             d["by_tag"] = x.by_tag;
             d["total_duration_s"] = x.total_duration_s;
             d["mean_agents"] = x.mean_agents;
             return d;
           })
      .def("__repr__", [](const ScenarioStore& s) {
        return "<dplan.Store '" + s.path().string() + "' " + std::to_string(s.size()) +
               " scenarios>";
      });
}

}  // namespace dplan::python
