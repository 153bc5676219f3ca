#include "support/test_support.hpp"

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

#include "dplan/geometry/polygon.hpp"

namespace dplan::test {

namespace fs = std::filesystem;

std::optional<fs::path> shared_data_dir() {
  if (const char* env = std::getenv("DPLAN_SHARED_DATA"); env != nullptr && *env != '\0') {
    if (fs::exists(env)) return fs::path(env);
  }
  return std::nullopt;
}

TempDir::TempDir() {
  std::random_device rd;
  for (int attempt = 0; attempt < 100; ++attempt) {
    auto p = fs::temp_directory_path() / ("dplan-test-" + std::to_string(rd()));
    if (fs::create_directory(p)) {
      path_ = p;
      return;
    }
  }
  throw std::runtime_error("cannot create a temporary directory");
}

TempDir::~TempDir() {
  std::error_code ec;
  fs::remove_all(path_, ec);
}

std::vector<std::map<std::string, std::string>> read_csv(const fs::path& path) {
  const std::string text = read_file(path);
  std::vector<std::vector<std::string>> rows;
  std::vector<std::string> row;
  std::string field;
  bool quoted = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (quoted) {
      if (c == '"' && i + 1 < text.size() && text[i + 1] == '"') {
        field += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        field += c;
      }
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      row.push_back(field);
      field.clear();
    } else if (c == '\n' || c == '\r') {
      if (c == '\r' && i + 1 < text.size() && text[i + 1] == '\n') ++i;
      row.push_back(field);
      field.clear();
      rows.push_back(row);
      row.clear();
    } else {
      field += c;
    }
  }
  if (!field.empty() || !row.empty()) {
    row.push_back(field);
    rows.push_back(row);
  }
  std::vector<std::map<std::string, std::string>> out;
  if (rows.empty()) return out;
  for (std::size_t r = 1; r < rows.size(); ++r) {
    if (rows[r].size() == 1 && rows[r][0].empty()) continue;
    std::map<std::string, std::string> m;
    for (std::size_t c = 0; c < rows[0].size() && c < rows[r].size(); ++c)
      m[rows[0][c]] = rows[r][c];
    out.push_back(std::move(m));
  }
  return out;
}

void write_file(const fs::path& path, const std::string& text) {
  if (path.has_parent_path()) fs::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary);
  out << text;
}

std::string read_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

fs::path dplan_executable() {
  const char* dir = std::getenv("DPLAN_BINARY_DIR");
  return fs::path(dir != nullptr ? dir : ".") / "bin" / "dplan";
}

bool kill_dplan_when(const std::vector<std::string>& args, const std::function<bool()>& ready,
                     std::chrono::milliseconds extra_delay) {
  const std::string exe = dplan_executable().string();
  const pid_t pid = fork();
  if (pid < 0) return false;
  if (pid == 0) {
    const int null = open("/dev/null", O_WRONLY);
    dup2(null, 1);
    dup2(null, 2);
    std::vector<char*> argv{const_cast<char*>(exe.c_str())};
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(exe.c_str(), argv.data());
    _exit(127);
  }
  int status = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (!ready()) {
    if (waitpid(pid, &status, WNOHANG) == pid) return false;
    if (std::chrono::steady_clock::now() > deadline) {
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      return false;  // it was never ready: not the kill the caller asked for
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  std::this_thread::sleep_for(extra_delay);
  const bool alive = waitpid(pid, &status, WNOHANG) == 0;
  kill(pid, SIGKILL);
  waitpid(pid, &status, 0);
  return alive && WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL;
}

CommandResult run_command(const std::string& command) {
  CommandResult r;
  const std::string full = command + " 2>&1";
  FILE* pipe = popen(full.c_str(), "r");
  if (pipe == nullptr) return r;
  std::array<char, 4096> buf{};
  std::size_t n = 0;
  while ((n = fread(buf.data(), 1, buf.size(), pipe)) > 0) r.output.append(buf.data(), n);
  const int status = pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

scenario::Scenario make_test_scenario(const std::string& id) {
  using geometry::Polyline;
  using geometry::Vec2;
  using scenario::Lane;
  scenario::MapData m;
  m.name = "test-town";
  // Two parallel eastbound lanes (y = 0 and y = 3.5) from x = 0 to 100, then a connector
  // continuing the right lane to a third lane from x = 120 to 200.
  auto make_lane = [](scenario::ElementId id, double x0, double x1, double y, bool connector) {
    Lane l;
    l.id = id;
    l.source_id = std::to_string(id);
    l.is_connector = connector;
    l.centerline = Polyline({{x0, y}, {x1, y}});
    l.left_boundary = Polyline({{x0, y + 1.75}, {x1, y + 1.75}});
    l.right_boundary = Polyline({{x0, y - 1.75}, {x1, y - 1.75}});
    l.polygon =
        geometry::polygon_from_boundaries(l.left_boundary.points(), l.right_boundary.points());
    l.width_m = 3.5;
    l.speed_limit_mps = 15.0;
    return l;
  };
  Lane a = make_lane(1, 0, 100, 0, false);
  Lane b = make_lane(2, 0, 100, 3.5, false);
  Lane c = make_lane(3, 100, 120, 0, true);
  Lane d = make_lane(4, 120, 200, 0, false);
  a.left_neighbor = 2;
  b.right_neighbor = 1;
  a.outgoing = {3};
  c.incoming = {1};
  c.outgoing = {4};
  d.incoming = {3};
  a.roadblock_id = 10;
  b.roadblock_id = 10;
  c.roadblock_id = 11;
  d.roadblock_id = 12;
  c.traffic_light_link = "tl:0";
  scenario::Roadblock rb1{10, "rb10", false, {2, 1}, {}, {11}, {}, scenario::kNoId};
  rb1.polygon = geometry::Polygon{{{0, -1.75}, {100, -1.75}, {100, 5.25}, {0, 5.25}}, {}};
  scenario::Roadblock rb2{11, "rb11", true, {3}, {10}, {12}, c.polygon, 20};
  scenario::Roadblock rb3{12, "rb12", false, {4}, {11}, {}, d.polygon, scenario::kNoId};
  m.intersections.push_back({20, "x20", scenario::IntersectionType::kTrafficLight,
                             geometry::Polygon{{{100, -5}, {120, -5}, {120, 5}, {100, 5}}, {}}});
  m.crosswalks.push_back(
      {30, "cw30", geometry::Polygon{{{101, -5}, {104, -5}, {104, 5}, {101, 5}}, {}}});
  m.stop_lines.push_back(
      {40,
       "sl40",
       scenario::StopLineType::kTrafficLight,
       geometry::Polygon{{{99.5, -1.75}, {100, -1.75}, {100, 1.75}, {99.5, 1.75}}, {}},
       {3}});
  c.stop_line_ids = {40};
  m.road_lines.push_back(
      {50, "edge", scenario::RoadLineType::kRoadEdge, Polyline({{0, -1.75}, {200, -1.75}})});
  m.lanes = {a, b, d};
  m.lane_connectors = {c};
  m.roadblocks = {rb1, rb3};
  m.roadblock_connectors = {rb2};

  scenario::Scenario sc;
  sc.id = id;
  sc.source = "test";
  sc.dataset = "synthetic";
  sc.split = "train";
  sc.city = "test-town";
  sc.tags = {"following_lane_with_lead", "synthetic"};
  sc.frame = {"local", 1000.0, 2000.0};
  sc.dt_s = 0.1;
  const std::size_t n = 30;
  sc.current_step = 10;
  sc.map = scenario::Map(std::move(m));
  sc.ego.source_id = "ego";
  sc.ego.states.resize(n);
  scenario::Track lead;
  lead.id = 7;
  lead.source_id = "veh7";
  lead.category = scenario::AgentCategory::kVehicle;
  lead.states.resize(n);
  scenario::Track cone;
  cone.id = 8;
  cone.source_id = "cone8";
  cone.category = scenario::AgentCategory::kTrafficCone;
  cone.states.resize(n);
  for (std::size_t t = 0; t < n; ++t) {
    sc.timestamps_us.push_back(static_cast<std::int64_t>(t) * 100000);
    auto& e = sc.ego.states[t];
    e.x = 10.0 + 10.0 * 0.1 * static_cast<double>(t);
    e.y = 0.0;
    e.v_lon = 10.0;
    e.valid = true;
    auto& l = lead.states[t];
    l.x = 40.0 + 8.0 * 0.1 * static_cast<double>(t);
    l.vx = 8.0;
    l.length = 4.5;
    l.width = 1.9;
    l.height = 1.5;
    l.valid = t >= 2;  // appears late
    auto& k = cone.states[t];
    k.x = 150.0;
    k.y = 1.0;
    k.length = k.width = 0.5;
    k.height = 0.8;
    k.valid = true;
  }
  sc.tracks = {lead, cone};
  sc.route.roadblock_ids = {10, 11, 12};
  sc.route.lane_ids = {1, 3, 4};
  sc.mission_goal = geometry::Pose2{190.0, 0.0, 0.0};
  sc.traffic_lights.push_back(
      {3, std::vector<scenario::TrafficLightState>(n, scenario::TrafficLightState::kGreen)});
  sc.traffic_lights[0].states[20] = scenario::TrafficLightState::kRed;
  sc.notes = {"synthetic scenario for tests"};
  return sc;
}

}  // namespace dplan::test
