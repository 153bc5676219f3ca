// nuPlan log (.db, SQLite) + map (.gpkg, GeoPackage) importer.
//
// What it reads, and how (following nuplan-devkit's queries and column semantics):
//   lidar_pc      the 20 Hz time base; scenarios take every 2nd row (10 Hz), as the devkit does
//   ego_pose      rear axle, global UTM, quaternion; vx/vy and accelerations are body-frame
//   lidar_box     box centres, world velocities, per-box sizes; joined with track and category
//   scenario_tag  one scenario per tagged lidar_pc (tags at nearby rows merge), extracted 15 s
//                 long starting 3 s before the tag, plus 2.1 s of history and 8 s of future
//   scene         roadblock_ids (the route) and goal_ego_pose_token (the mission goal)
//   traffic_light_status   per lane connector and lidar_pc
//   map.gpkg      vector layers in EPSG:4326, reprojected with PROJ to meta.projectedCoordSystem;
//                 found at <maps root>/<log.map_version>/<version>/map.gpkg (log.location is
//                 tried second), the version from nuplan-maps-v1.0.json or the only one there
//
// Each scenario's map is cropped to nuplan_map_radius_m around its ego path (all steps); its
// frame is the projected CRS minus the ego position at the first planning step, rounded to 1 m.
//
// Map ids are the GPKG fids. fids are unique per table, not across tables, while a scenario map
// needs ids unique across its layers: each table keeps its fids unless they collide with a table
// taken before it (order: lane_connectors, lanes_polygons, lane_groups_polygons,
// lane_group_connectors, stop_polygons, intersections, crosswalks, road_segments,
// generic_drivable_areas, carpark_areas, boundaries); a colliding table is remapped as a whole to
// rank * 10^k + fid, where 10^k exceeds every fid of the map. source_id always holds the fid.
//
// The pieces live beside this file: log_db (the SQLite log), gpkg_map (the GeoPackage map),
// map_locator (which map), assembly (a scenario's cropped map and expert lanes).
#include "io/nuplan/assembly.hpp"
#include "io/nuplan/common.hpp"
#include "io/nuplan/gpkg_map.hpp"
#include "io/nuplan/log_db.hpp"
#include "io/nuplan/map_locator.hpp"
#include "io/nuplan_importer.hpp"

namespace dplan::io {

using namespace nuplan;  // NOLINT(google-build-using-namespace): the importer's own pieces

// ============================================================================================
// The importer
// ============================================================================================

namespace {

// What import_file_impl reads from one log, once for all of its scenarios.
struct LogData {
  std::string file;
  std::string log_name;
  std::vector<LidarRow> rows;                           // the time base (20 Hz)
  std::unordered_map<std::string, std::size_t> row_of;  // lidar_pc token -> row
  std::vector<char> needed;                             // rows any scenario uses
  std::vector<std::string> track_tokens;
  std::unordered_map<std::size_t, std::vector<BoxRow>> boxes;  // lidar row -> boxes
  LightRows lights;
  std::unordered_map<std::string, SceneRow> scenes;
};

// The log's map around every scenario's ego path, read once.
struct LogMap {
  fs::path gpkg_path;
  std::vector<std::string> notes;  // how the map file was found
  RawMap raw;
  std::string name;
  double radius = 0.0;
};

void require_tables(const LogDb& db) {
  db.require("lidar_pc", {"token", "ego_pose_token", "lidar_token", "scene_token", "timestamp"});
  db.require("ego_pose", {"token", "x", "y", "qw", "qx", "qy", "qz", "vx", "vy", "acceleration_x",
                          "acceleration_y", "angular_rate_z"});
  db.require("lidar_box", {"token", "lidar_pc_token", "track_token", "x", "y", "yaw", "vx", "vy",
                           "length", "width", "height"});
  db.require("track", {"token", "category_token", "length", "width", "height"});
  db.require("category", {"token", "name"});
  db.require("scene", {"token", "goal_ego_pose_token", "roadblock_ids"});
  db.require("scenario_tag", {"lidar_pc_token", "type"});
  db.require("traffic_light_status", {"lidar_pc_token", "lane_connector_id", "status"});
  db.require("lidar", {"token", "channel"});
}

// lidar row -> the scenario types tagged there.
std::map<std::size_t, std::set<std::string>> read_tags(const LogDb& db, const LogData& d,
                                                       ImportReport& report) {
  const std::string& file = d.file;
  const auto& row_of = d.row_of;
  std::map<std::size_t, std::set<std::string>> tagged;  // lidar row -> types
  Query q(db, "SELECT lidar_pc_token, type FROM scenario_tag", "scenario_tag");
  std::size_t unknown = 0;
  while (q.step()) {
    const std::string tk = q.token(0, "scenario_tag.lidar_pc_token",
                                   [] { return std::string("in a scenario_tag row"); });
    const auto type = q.opt_text(1);
    auto it = row_of.find(tk);
    if (it == row_of.end()) {
      ++unknown;
      continue;
    }
    if (!type || type->empty()) {
      report.skip(file, "", "a scenario_tag row at lidar_pc " + hex(tk) + " has no type");
      continue;
    }
    tagged[it->second].insert(*type);
  }
  if (unknown > 0) {
    report.skip(
        file, "",
        fmt::format("{} scenario_tag rows refer to lidar_pc tokens not in the time base", unknown));
  }
  return tagged;
}

// One plan per tag (tags within kNearbyTagS merged): its window, history and future rows.
std::vector<Plan> plan_scenarios(const std::map<std::size_t, std::set<std::string>>& tagged,
                                 const LogData& d, const ImportOptions& options_,
                                 ImportReport& report) {
  const std::string& file = d.file;
  const std::string& log_name = d.log_name;
  const auto& rows = d.rows;
  const std::size_t n_rows = rows.size();
  const std::int64_t duration_us = std::llround(options_.nuplan_scenario_duration_s * 1e6);
  const std::int64_t offset_us = std::llround(kExtractionOffsetS * 1e6);
  const auto history_steps =
      static_cast<std::size_t>(std::floor(options_.nuplan_history_s / kStepS + 1e-6));
  const auto future_steps =
      static_cast<std::size_t>(std::floor(options_.nuplan_future_s / kStepS + 1e-6));
  std::vector<Plan> plans;
  for (const auto& [row, types] : tagged) {
    if (!plans.empty() && rows[row].timestamp_us - rows[plans.back().anchor].timestamp_us <=
                              std::llround(kNearbyTagS * 1e6)) {
      Plan& p = plans.back();
      p.merged.push_back(row);
      for (const auto& t : types) {
        if (std::find(p.types.begin(), p.types.end(), t) == p.types.end()) p.types.push_back(t);
      }
      std::sort(p.types.begin(), p.types.end());
      continue;
    }
    Plan p;
    p.anchor = row;
    p.types.assign(types.begin(), types.end());
    plans.push_back(std::move(p));
  }
  for (Plan& p : plans) {
    const std::int64_t t0 = rows[p.anchor].timestamp_us + offset_us;
    const auto first =
        std::lower_bound(rows.begin(), rows.end(), t0,
                         [](const LidarRow& r, std::int64_t t) { return r.timestamp_us < t; });
    const std::size_t i0 = static_cast<std::size_t>(first - rows.begin());
    p.clipped_start = t0 < rows.front().timestamp_us;
    std::vector<std::size_t> window;
    for (std::size_t i = i0; i < n_rows && rows[i].timestamp_us <= t0 + duration_us;
         i += kSubsample)
      window.push_back(i);
    p.clipped_end = t0 + duration_us > rows.back().timestamp_us;
    std::vector<std::size_t> history;
    for (std::size_t k = 1; k <= history_steps && i0 >= k * kSubsample; ++k)
      history.push_back(i0 - k * kSubsample);
    std::reverse(history.begin(), history.end());
    p.current_step = static_cast<int>(history.size());
    p.window_steps = window.size();
    p.rows = history;
    p.rows.insert(p.rows.end(), window.begin(), window.end());
    if (!window.empty()) {
      for (std::size_t k = 1; k <= future_steps && window.back() + k * kSubsample < n_rows; ++k) {
        p.rows.push_back(window.back() + k * kSubsample);
      }
    }
  }
  plans.erase(std::remove_if(plans.begin(), plans.end(),
                             [&](const Plan& p) {
                               if (p.window_steps >= 2) return false;
                               report.skip(
                                   file, log_name + "-" + hex(rows[p.anchor].token),
                                   "the log has less than 2 steps of this scenario's window");
                               return true;
                             }),
              plans.end());
  return plans;
}

// Every box of the needed rows, with its track (one pass over lidar_box).
void read_boxes(const LogDb& db, LogData& d, ImportReport& report) {
  const std::string& file = d.file;
  const auto& row_of = d.row_of;
  const auto& needed = d.needed;
  auto& track_tokens = d.track_tokens;
  auto& boxes = d.boxes;
  std::unordered_map<std::string, std::size_t> track_index;
  Query q(db,
          "SELECT lb.lidar_pc_token, lb.token, lb.track_token, c.name, lb.x, lb.y, lb.yaw, "
          "lb.vx, lb.vy, "
          "lb.length, lb.width, lb.height, t.length, t.width, t.height, t.token "
          "FROM lidar_box AS lb LEFT JOIN track AS t ON t.token = lb.track_token "
          "LEFT JOIN category AS c ON c.token = t.category_token",
          "lidar_box");
  std::map<std::string, std::size_t> unknown_categories;
  std::size_t orphans = 0;
  while (q.step()) {
    if (q.type(0) != SQLITE_BLOB) {
      q.token(0, "lidar_box.lidar_pc_token", [] { return std::string("in a lidar_box row"); });
    }
    auto it = row_of.find(q.raw_blob(0));
    if (it == row_of.end() || !needed[it->second]) continue;
    const std::string box =
        q.token(1, "lidar_box.token", [] { return std::string("in a lidar_box row"); });
    auto where = [&] { return "in the row of lidar_box token " + hex(box); };
    const std::string track = q.token(2, "lidar_box.track_token", where);
    if (q.is_null(15)) {
      ++orphans;
      continue;
    }
    const auto name = q.opt_text(3);
    const auto cat = name ? scenario::parse_agent_category(*name) : std::nullopt;
    if (!cat) {
      ++unknown_categories[name.value_or("<none>")];
      continue;
    }
    BoxRow b;
    b.category = *cat;
    b.x = q.number(4, "lidar_box.x", where);
    b.y = q.number(5, "lidar_box.y", where);
    b.yaw = geometry::wrap_angle(q.number(6, "lidar_box.yaw", where));
    b.vx = q.number(7, "lidar_box.vx", where);
    b.vy = q.number(8, "lidar_box.vy", where);
    auto size = [&](int col, int track_col, const char* field) {
      if (!q.is_null(col)) return q.number(col, std::string("lidar_box.") + field, where);
      return q.number(track_col, std::string("track.") + field, [&] {
        return "for lidar_box " + hex(box) + " (and lidar_box." + field + " is NULL)";
      });
    };
    b.length = size(9, 12, "length");
    b.width = size(10, 13, "width");
    b.height = q.is_null(11) && q.is_null(14) ? 0.0 : size(11, 14, "height");
    if (b.length < 0.0 || b.width < 0.0 || b.height < 0.0) {
      throw DataError(file, "lidar_box.length", "negative box size " + where());
    }
    auto [ti, inserted] = track_index.emplace(track, track_tokens.size());
    if (inserted) track_tokens.push_back(track);
    b.track = ti->second;
    boxes[it->second].push_back(b);
  }
  for (const auto& [name, count] : unknown_categories) {
    report.skip(file, "", fmt::format("{} lidar_box rows of unknown category '{}'", count, name));
  }
  if (orphans > 0)
    report.skip(file, "",
                fmt::format("{} lidar_box rows whose track is not in the track table", orphans));
}

// Traffic light states of the needed rows (one pass).
void read_lights(const LogDb& db, LogData& d) {
  const auto& rows = d.rows;
  const auto& row_of = d.row_of;
  const auto& needed = d.needed;
  auto& lights = d.lights;
  Query q(db, "SELECT lidar_pc_token, lane_connector_id, status FROM traffic_light_status",
          "traffic_light_status");
  while (q.step()) {
    if (q.type(0) != SQLITE_BLOB) {
      q.token(0, "traffic_light_status.lidar_pc_token",
              [] { return std::string("in a traffic_light_status row"); });
    }
    auto it = row_of.find(q.raw_blob(0));
    if (it == row_of.end() || !needed[it->second]) continue;
    if (q.is_null(1)) continue;
    const Fid lc = q.integer(1, "traffic_light_status.lane_connector_id",
                             [&] { return "in a row of lidar_pc " + hex(rows[it->second].token); });
    lights[it->second].push_back({lc, light_state(q.opt_text(2))});
  }
}

void read_scenes(const LogDb& db, LogData& d) {
  auto& scenes = d.scenes;
  Query q(db, "SELECT token, name, goal_ego_pose_token, roadblock_ids FROM scene", "scene");
  while (q.step()) {
    const std::string tk = q.token(0, "scene.token", [] { return std::string("in a scene row"); });
    auto where = [&] { return "in the row of scene token " + hex(tk); };
    SceneRow s;
    s.name = q.opt_text(1).value_or("");
    s.goal_pose = q.opt_token(2, "scene.goal_ego_pose_token", where);
    s.roadblock_ids = q.opt_text(3);
    scenes.emplace(tk, std::move(s));
  }
}

// The map file and its elements within the crop radius (plus a margin) of every plan's path.
LogMap read_map(const ImportOptions& options_, const LogInfo& log, const LogData& d,
                const std::vector<Plan>& plans, ImportReport& report) {
  const std::string& file = d.file;
  const auto& rows = d.rows;
  LogMap m;
  m.gpkg_path = resolve_map(options_, log, file, m.notes);
  GpkgReader gpkg(m.gpkg_path);
  m.radius = options_.nuplan_map_radius_m;
  const double radius = m.radius;
  geometry::Aabb region{
      {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()},
      {-std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()}};
  for (const Plan& p : plans) {
    for (std::size_t r : p.rows) {
      region.min = {std::min(region.min.x, rows[r].ego.x), std::min(region.min.y, rows[r].ego.y)};
      region.max = {std::max(region.max.x, rows[r].ego.x), std::max(region.max.y, rows[r].ego.y)};
    }
  }
  const double pad = radius + kMapMarginM;
  region.min = region.min - Vec2{pad, pad};
  region.max = region.max + Vec2{pad, pad};
  m.raw = gpkg.read(region, report, file);
  m.name = !log.map_version.empty() ? log.map_version : log.location;
  return m;
}

void report_unknown_connectors(const LogMap& m, const RawMapIndex& index, const std::string& file,
                               ImportReport& report) {
  const RawMap& raw = m.raw;
  const fs::path& gpkg_path = m.gpkg_path;
  std::set<Fid> unknown;
  for (Fid f : index.signalised) {
    if (!raw.ids.has(kConnectors, f)) unknown.insert(f);
  }
  for (Fid f : unknown) {
    report.skip(
        file, "",
        fmt::format("traffic_light_status.lane_connector_id {}: no such lane connector in {}", f,
                    gpkg_path.string()));
  }
}

// A scenario's identity, frame, notes, time base and ego track.
Scenario scenario_with_ego(const Plan& plan, const LogData& d, const LogMap& m,
                           const ImportOptions& options_, ImportReport& report) {
  const std::string& file = d.file;
  const std::string& log_name = d.log_name;
  const auto& rows = d.rows;
  const RawMap& raw = m.raw;
  const std::string& map_name = m.name;
  const auto& map_notes = m.notes;
  Scenario sc;
  const LidarRow& anchor = rows[plan.anchor];
  sc.id = log_name + "-" + hex(anchor.token);
  sc.source = "nuplan";
  sc.dataset = "nuplan";
  sc.split = options_.split;
  sc.city = map_name;
  sc.tags = plan.types;
  for (const auto& t : options_.tags) {
    if (std::find(sc.tags.begin(), sc.tags.end(), t) == sc.tags.end()) sc.tags.push_back(t);
  }
  sc.dt_s = kStepS;
  sc.current_step = plan.current_step;
  // The closed loop ends with the 15 s window; the steps after it are the expert's future.
  sc.end_step = plan.current_step + static_cast<int>(plan.window_steps) - 1;
  const std::size_t n = plan.rows.size();
  const LidarRow& start = rows[plan.rows[static_cast<std::size_t>(plan.current_step)]];
  const Vec2 origin{std::round(start.ego.x), std::round(start.ego.y)};
  sc.frame = {raw.crs, origin.x, origin.y};
  sc.notes.push_back(
      fmt::format("nuplan: log {}, tag at lidar_pc {} ({:.2f} s into the log); window {} steps "
                  "from {:.1f} s before it, "
                  "{} history and {} future steps",
                  log_name, hex(anchor.token),
                  1e-6 * static_cast<double>(anchor.timestamp_us - rows.front().timestamp_us),
                  plan.window_steps, -kExtractionOffsetS, plan.current_step,
                  n - plan.window_steps - plan.current_step));
  for (std::size_t m : plan.merged) {
    sc.notes.push_back(
        fmt::format("tags: also tagged at lidar_pc {} ({:+.2f} s), merged into this scenario",
                    hex(rows[m].token),
                    1e-6 * static_cast<double>(rows[m].timestamp_us - anchor.timestamp_us)));
  }
  if (plan.clipped_start) {
    report.infer(
        file, sc.id,
        "the tag is less than 3 s into the log: the window starts at the log's first lidar_pc");
  }
  if (plan.clipped_end) {
    report.infer(file, sc.id,
                 fmt::format("the log ends before the {:.1f} s window does",
                             options_.nuplan_scenario_duration_s));
  }
  for (const auto& note : map_notes) sc.notes.push_back(note);
  for (const auto& note : raw.notes) sc.notes.push_back(note);

  // ---- time, ego ----
  sc.timestamps_us.resize(n);
  sc.ego.states.resize(n);
  sc.ego.source_id = "ego";
  for (std::size_t s = 0; s < n; ++s) {
    const LidarRow& r = rows[plan.rows[s]];
    sc.timestamps_us[s] = r.timestamp_us;
    scenario::EgoState& e = sc.ego.states[s];
    e.x = r.ego.x - origin.x;
    e.y = r.ego.y - origin.y;
    e.heading = geometry::wrap_angle(r.ego.heading);
    e.v_lon = r.ego.vx;
    e.v_lat = r.ego.vy;
    e.a_lon = r.ego.ax;
    e.a_lat = r.ego.ay;
    e.yaw_rate = r.ego.yaw_rate;
    e.steering_angle = 0.0;
    e.valid = true;
  }
  return sc;
}

// Every object seen in the scenario, in order of first appearance.
void add_tracks(Scenario& sc, const Plan& plan, const LogData& d, const Vec2& origin,
                ImportReport& report) {
  const std::string& file = d.file;
  const auto& boxes = d.boxes;
  const auto& track_tokens = d.track_tokens;
  const std::size_t n = plan.rows.size();
  std::unordered_map<std::size_t, std::size_t> slot;  // track index -> sc.tracks index
  std::size_t duplicates = 0;
  for (std::size_t s = 0; s < n; ++s) {
    auto it = boxes.find(plan.rows[s]);
    if (it == boxes.end()) continue;
    std::vector<const BoxRow*> here;
    for (const BoxRow& b : it->second) here.push_back(&b);
    std::sort(here.begin(), here.end(), [&](const BoxRow* a, const BoxRow* b) {
      return track_tokens[a->track] < track_tokens[b->track];
    });
    for (const BoxRow* b : here) {
      auto [si, inserted] = slot.emplace(b->track, sc.tracks.size());
      if (inserted) {
        scenario::Track t;
        t.id = static_cast<std::int64_t>(sc.tracks.size()) + 1;
        t.source_id = hex(track_tokens[b->track]);
        t.category = b->category;
        t.states.resize(n);
        sc.tracks.push_back(std::move(t));
      }
      scenario::AgentState& a = sc.tracks[si->second].states[s];
      if (a.valid) {
        ++duplicates;
        continue;
      }
      a = {b->x - origin.x, b->y - origin.y, b->yaw,    b->vx, b->vy,
           b->length,       b->width,        b->height, true};
    }
  }
  if (duplicates > 0) {
    report.skip(
        file, sc.id,
        fmt::format("{} duplicate boxes of a track in one lidar_pc (first kept)", duplicates));
  }
}

// The map cropped around the ego path, in the scenario frame.
void add_map(Scenario& sc, const Plan& plan, const LogData& d, const LogMap& m,
             const RawMapIndex& index, const Vec2& origin, const ImportOptions& options_,
             ImportReport& report) {
  const std::string& file = d.file;
  const auto& rows = d.rows;
  const RawMap& raw = m.raw;
  const double radius = m.radius;
  const std::string& map_name = m.name;
  const fs::path& gpkg_path = m.gpkg_path;
  const std::size_t n = plan.rows.size();
  PathSamples path;
  for (std::size_t s = 0; s < n; ++s) {
    const Vec2 p{rows[plan.rows[s]].ego.x, rows[plan.rows[s]].ego.y};
    if (path.points.empty() || geometry::distance(path.points.back(), p) >= kPathSampleM ||
        s + 1 == n) {
      path.points.push_back(p);
    }
  }
  path.bounds = {path.points.front(), path.points.front()};
  for (const Vec2& p : path.points) {
    path.bounds.min = {std::min(path.bounds.min.x, p.x), std::min(path.bounds.min.y, p.y)};
    path.bounds.max = {std::max(path.bounds.max.x, p.x), std::max(path.bounds.max.y, p.y)};
  }

  scenario::MapData md = crop_map(raw, index, path, radius, origin, options_.default_lane_width_m,
                                  report, file, sc.id);
  md.name = map_name;
  sc.notes.push_back(
      fmt::format("map: cropped to {:.0f} m around the ego path: {} lanes, {} connectors, "
                  "{} roadblocks, {} roadblock connectors, {} stop lines, {} crosswalks, "
                  "{} intersections, {} drivable areas",
                  radius, md.lanes.size(), md.lane_connectors.size(), md.roadblocks.size(),
                  md.roadblock_connectors.size(), md.stop_lines.size(), md.crosswalks.size(),
                  md.intersections.size(), md.drivable_areas.size()));
  try {
    sc.map = scenario::Map(std::move(md));
  } catch (const DataError&) {
    throw;
  } catch (const Error& e) {
    throw DataError(gpkg_path.string(), "",
                    std::string("the cropped map is inconsistent: ") + e.what());
  }
}

void add_traffic_lights(Scenario& sc, const Plan& plan, const LogData& d, const IdMap& ids) {
  const auto& lights = d.lights;
  const std::size_t n = plan.rows.size();
  std::map<ElementId, scenario::TrafficLightTimeline> timelines;
  for (std::size_t s = 0; s < n; ++s) {
    auto it = lights.find(plan.rows[s]);
    if (it == lights.end()) continue;
    for (const auto& [fid, state] : it->second) {
      if (!ids.has(kConnectors, fid)) continue;
      const ElementId id = ids.id(kConnectors, fid);
      const scenario::Lane* lane = sc.map.lane(id);
      if (lane == nullptr || !lane->is_connector) continue;
      auto [tl, inserted] = timelines.try_emplace(id);
      if (inserted) {
        tl->second.lane_connector_id = id;
        tl->second.states.assign(n, scenario::TrafficLightState::kUnknown);
      }
      tl->second.states[s] = state;
    }
  }
  for (auto& [id, tl] : timelines) sc.traffic_lights.push_back(std::move(tl));
}

// The route roadblocks and the mission goal, from the scene of the first planning step.
void add_route_and_goal(Scenario& sc, const LidarRow& start, const LogDb& db, const LogData& d,
                        const LogMap& m, const Vec2& origin, ImportReport& report) {
  const std::string& file = d.file;
  const auto& scenes = d.scenes;
  const IdMap& ids = m.raw.ids;
  const double radius = m.radius;
  const auto scene_it = scenes.find(start.scene);
  if (scene_it == scenes.end()) {
    sc.notes.emplace_back(
        "route: the start lidar_pc has no scene; no route roadblocks or mission goal");
    report.skip(file, sc.id,
                "lidar_pc " + hex(start.token) + " has no scene row: no route, no mission goal");
  } else {
    const SceneRow& scene = scene_it->second;
    // The devkit splits roadblock_ids on spaces; its schema doc says commas: accept both.
    std::vector<Fid> route_fids;
    if (scene.roadblock_ids) {
      const auto parsed = parse_id_list(*scene.roadblock_ids);
      if (!parsed) {
        throw DataError(file, "scene.roadblock_ids",
                        "scene " + hex(scene_it->first) + ": expected roadblock ids, got '" +
                            *scene.roadblock_ids + "'");
      }
      route_fids = *parsed;
    }
    std::size_t unknown = 0;
    std::size_t outside = 0;
    for (Fid f : route_fids) {
      // A roadblock first, else a roadblock connector (as the planners look them up).
      ElementId id = kNoId;
      if (ids.has(kRoadblocks, f))
        id = ids.id(kRoadblocks, f);
      else if (ids.has(kRoadblockConnectors, f))
        id = ids.id(kRoadblockConnectors, f);
      if (id == kNoId) {
        ++unknown;
        continue;
      }
      if (sc.map.roadblock(id) == nullptr) {
        ++outside;
        continue;
      }
      if (sc.route.roadblock_ids.empty() || sc.route.roadblock_ids.back() != id)
        sc.route.roadblock_ids.push_back(id);
    }
    if (unknown > 0) {
      report.skip(file, sc.id,
                  fmt::format("{} of {} scene.roadblock_ids are neither roadblocks nor roadblock "
                              "connectors of the map",
                              unknown, route_fids.size()));
    }
    if (outside > 0) {
      sc.notes.push_back(
          fmt::format("route: {} of {} roadblocks lie outside the {:.0f} m crop and are left out",
                      outside, route_fids.size(), radius));
    }
    if (route_fids.empty()) sc.notes.emplace_back("route: scene.roadblock_ids is empty");

    if (scene.goal_pose.empty()) {
      sc.notes.emplace_back("goal: the scene has no goal_ego_pose_token");
    } else {
      Query q(db, "SELECT x, y, qw, qx, qy, qz FROM ego_pose WHERE token = ?", "ego_pose");
      q.bind_blob(1, scene.goal_pose);
      if (q.step()) {
        auto where = [&] {
          return "in the row of ego_pose token " + hex(scene.goal_pose) + " (a scene goal)";
        };
        const double x = q.number(0, "ego_pose.x", where);
        const double y = q.number(1, "ego_pose.y", where);
        const double h =
            quaternion_yaw(q.number(2, "ego_pose.qw", where), q.number(3, "ego_pose.qx", where),
                           q.number(4, "ego_pose.qy", where), q.number(5, "ego_pose.qz", where));
        sc.mission_goal = geometry::Pose2{x - origin.x, y - origin.y, geometry::wrap_angle(h)};
      } else {
        report.skip(file, sc.id,
                    "scene.goal_ego_pose_token " + hex(scene.goal_pose) + " is not in ego_pose");
      }
    }
  }
}

}  // namespace

std::vector<Scenario> NuplanImporter::import_file_impl(const std::filesystem::path& path,
                                                       ImportReport& report) {
  LogData d;
  d.file = path.string();
  const LogDb db(path, d.file);
  require_tables(db);
  const LogInfo log = read_log_info(db);
  d.log_name = path.stem().string();

  const std::string lidar = choose_lidar(db, report, d.file);
  d.rows = read_lidar_rows(db, lidar);
  d.row_of.reserve(d.rows.size());
  for (std::size_t i = 0; i < d.rows.size(); ++i) d.row_of.emplace(d.rows[i].token, i);

  const auto tagged = read_tags(db, d, report);
  if (tagged.empty()) {
    report.skip(d.file, "", "no scenario_tag rows: nothing to extract");
    return {};
  }
  const std::vector<Plan> plans = plan_scenarios(tagged, d, options_, report);
  if (plans.empty()) return {};
  d.needed.assign(d.rows.size(), 0);
  for (const Plan& p : plans) {
    for (std::size_t r : p.rows) d.needed[r] = 1;
  }
  read_boxes(db, d, report);
  read_lights(db, d);
  read_scenes(db, d);

  const LogMap m = read_map(options_, log, d, plans, report);
  const RawMapIndex index(m.raw, d.lights);
  report_unknown_connectors(m, index, d.file, report);

  std::vector<Scenario> out;
  for (const Plan& plan : plans) {
    Scenario sc = scenario_with_ego(plan, d, m, options_, report);
    const Vec2 origin{sc.frame.origin_x, sc.frame.origin_y};
    add_tracks(sc, plan, d, origin, report);
    add_map(sc, plan, d, m, index, origin, options_, report);
    add_traffic_lights(sc, plan, d, m.raw.ids);
    const LidarRow& start = d.rows[plan.rows[static_cast<std::size_t>(plan.current_step)]];
    add_route_and_goal(sc, start, db, d, m, origin, report);
    std::unordered_set<ElementId> route_set(sc.route.roadblock_ids.begin(),
                                            sc.route.roadblock_ids.end());
    sc.route.lane_ids =
        expert_lanes(sc.map, sc.ego, static_cast<std::size_t>(sc.current_step), route_set);
    out.push_back(std::move(sc));
  }
  return out;
}

}  // namespace dplan::io
