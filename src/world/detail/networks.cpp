#include "world/detail/networks.hpp"

#include <fmt/format.h>

#include <cmath>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <vector>

#include "dplan/core/error.hpp"
#include "world/detail/subprocess.hpp"

namespace dplan::world::detail {

namespace fs = std::filesystem;

namespace {

std::string read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw DataError(p.string(), "", "cannot read");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

void write_file(const fs::path& p, const std::string& text) {
  std::ofstream out(p, std::ios::binary);
  out << text;
  if (!out) throw DataError(p.string(), "", "cannot write");
}

std::string attr(const std::string& tag, const std::string& name) {
  const std::string key = " " + name + "=\"";
  const std::size_t a = tag.find(key);
  if (a == std::string::npos) return "";
  const std::size_t b = tag.find('"', a + key.size());
  return b == std::string::npos ? "" : tag.substr(a + key.size(), b - a - key.size());
}

struct PlainEdge {
  std::string id, from, to, shape;
  int lanes = 1;
  std::size_t tag_begin = 0, tag_end = 0;  // the opening tag in the file
};

// netgenerate builds a lane-number change (turn lanes) as a node a few metres long, so vehicles
// entering a turn pocket swerve 3 m sideways within 8 m. Real pockets taper over tens of metres:
// pull the edge ends back from such nodes so netconvert builds a longer junction with a smooth
// s-curve (netconvert's own --junctions.scurve-stretch does not act on edges with shapes).
std::string stretch_lane_changes(const std::string& edges_xml,
                                 const std::map<std::string, std::pair<double, double>>& nodes,
                                 double pull_back_m) {
  std::vector<PlainEdge> edges;
  const std::regex edge_re("<edge [^>]*>");
  for (auto it = std::sregex_iterator(edges_xml.begin(), edges_xml.end(), edge_re);
       it != std::sregex_iterator(); ++it) {
    PlainEdge e;
    const std::string tag = it->str();
    e.id = attr(tag, "id");
    e.from = attr(tag, "from");
    e.to = attr(tag, "to");
    e.shape = attr(tag, "shape");
    const std::string n = attr(tag, "numLanes");
    e.lanes = n.empty() ? 1 : std::stoi(n);
    e.tag_begin = static_cast<std::size_t>(it->position());
    e.tag_end = e.tag_begin + tag.size();
    edges.push_back(e);
  }
  std::map<std::string, std::vector<std::size_t>> in, out;
  for (std::size_t i = 0; i < edges.size(); ++i) {
    in[edges[i].to].push_back(i);
    out[edges[i].from].push_back(i);
  }
  auto parse_shape = [&](const PlainEdge& e) {
    std::vector<std::pair<double, double>> pts;
    if (e.shape.empty()) {
      auto a = nodes.find(e.from), b = nodes.find(e.to);
      if (a != nodes.end() && b != nodes.end()) pts = {a->second, b->second};
      return pts;
    }
    std::istringstream s(e.shape);
    std::string p;
    while (s >> p) {
      const auto c = p.find(',');
      if (c == std::string::npos) continue;
      pts.emplace_back(std::stod(p.substr(0, c)), std::stod(p.substr(c + 1)));
    }
    return pts;
  };
  std::map<std::size_t, std::vector<std::pair<double, double>>> new_shapes;
  for (const auto& [node, ins] : in) {
    const auto o = out.find(node);
    if (ins.size() != 1 || o == out.end() || o->second.size() != 1) continue;
    const std::size_t a = ins[0], b = o->second[0];
    if (edges[a].lanes == edges[b].lanes) continue;
    for (const auto& [idx, at_end] : {std::pair{a, true}, std::pair{b, false}}) {
      auto pts = new_shapes.count(idx) ? new_shapes[idx] : parse_shape(edges[idx]);
      if (pts.size() < 2) continue;
      auto& p = at_end ? pts[pts.size() - 1] : pts[0];
      const auto& q = at_end ? pts[pts.size() - 2] : pts[1];
      const double len = std::hypot(p.first - q.first, p.second - q.second);
      if (len < 3.0 * pull_back_m) continue;
      p.first += (q.first - p.first) / len * pull_back_m;
      p.second += (q.second - p.second) / len * pull_back_m;
      new_shapes[idx] = pts;
    }
  }
  std::string out_xml;
  std::size_t pos = 0;
  for (std::size_t i = 0; i < edges.size(); ++i) {
    auto it = new_shapes.find(i);
    if (it == new_shapes.end()) continue;
    std::string shape;
    for (const auto& [x, y] : it->second)
      shape += fmt::format("{}{:.2f},{:.2f}", shape.empty() ? "" : " ", x, y);
    std::string tag = edges_xml.substr(edges[i].tag_begin, edges[i].tag_end - edges[i].tag_begin);
    if (edges[i].shape.empty()) {
      const std::size_t close =
          tag.rfind(tag.size() >= 2 && tag[tag.size() - 2] == '/' ? "/>" : ">");
      tag.insert(close, " shape=\"" + shape + "\"");
    } else {
      const std::string old = "shape=\"" + edges[i].shape + "\"";
      tag.replace(tag.find(old), old.size(), "shape=\"" + shape + "\"");
    }
    out_xml += edges_xml.substr(pos, edges[i].tag_begin - pos);
    out_xml += tag;
    pos = edges[i].tag_end;
  }
  out_xml += edges_xml.substr(pos);
  return out_xml;
}

std::map<std::string, std::pair<double, double>> read_nodes(const std::string& nodes_xml) {
  std::map<std::string, std::pair<double, double>> nodes;
  const std::regex node_re("<node [^>]*>");
  for (auto it = std::sregex_iterator(nodes_xml.begin(), nodes_xml.end(), node_re);
       it != std::sregex_iterator(); ++it) {
    const std::string tag = it->str();
    const std::string x = attr(tag, "x"), y = attr(tag, "y");
    if (!x.empty() && !y.empty()) nodes[attr(tag, "id")] = {std::stod(x), std::stod(y)};
  }
  return nodes;
}

std::string num(double v) { return fmt::format("{:.2f}", v); }

}  // namespace

std::optional<fs::path> example_network_path(const NetworkSpec& spec, const std::string& sumo_home,
                                             std::string* why) {
  const fs::path p = fs::path(sumo_home) / "tools" / spec.example_path;
  std::error_code ec;
  if (fs::is_regular_file(p, ec)) return p;
  if (why != nullptr) {
    *why = fmt::format("{} not found (install Debian's sumo-tools and set SUMO_HOME)", p.string());
  }
  return std::nullopt;
}

fs::path prepare_network(const NetworkSpec& spec, const std::string& sumo_home,
                         const fs::path& dir) {
  if (!spec.generated()) {
    std::string why;
    auto p = example_network_path(spec, sumo_home, &why);
    if (!p) throw DataError(spec.name, "", why);
    return *p;
  }
  fs::create_directories(dir);
  const fs::path plain = dir / "plain";
  std::vector<std::string> gen = {
      "netgenerate",  "--seed", std::to_string(spec.net_seed),         "--plain-output-prefix",
      plain.string(), "-o",     (dir / "netgenerate.net.xml").string()};
  switch (spec.kind) {
    case NetworkSpec::Kind::kGrid:
      gen.insert(gen.end(),
                 {"--grid", "--grid.x-number", std::to_string(spec.grid_x), "--grid.y-number",
                  std::to_string(spec.grid_y), "--grid.length", num(spec.grid_length_m),
                  "--grid.attach-length", num(spec.attach_length_m)});
      break;
    case NetworkSpec::Kind::kSpider:
      gen.insert(gen.end(), {"--spider", "--spider.arm-number", std::to_string(spec.spider_arms),
                             "--spider.circle-number", std::to_string(spec.spider_circles),
                             "--spider.space-radius", num(spec.spider_radius_m)});
      break;
    case NetworkSpec::Kind::kRandom:
      gen.insert(gen.end(), {"--rand", "--rand.iterations", std::to_string(spec.rand_iterations),
                             "--rand.min-distance", num(spec.rand_min_distance_m),
                             "--rand.max-distance", num(spec.rand_max_distance_m),
                             "--rand.connectivity", "0.95", "--rand.min-angle", "45"});
      break;
    case NetworkSpec::Kind::kSumoExample:
      break;
  }
  gen.insert(gen.end(), {"--default.lanenumber", std::to_string(spec.lanes), "--default.speed",
                         num(spec.speed_mps), "--default-junction-type", spec.junction_type,
                         "--default.lanewidth", "3.2", "--no-turnarounds", "true"});
  if (spec.random_lanes) gen.emplace_back("--random-lanenumber");
  if (spec.guess_traffic_lights) gen.insert(gen.end(), {"--tls.guess", "true"});
  if (spec.turn_lanes > 0) {
    gen.insert(gen.end(), {"--turn-lanes", std::to_string(spec.turn_lanes), "--turn-lanes.length",
                           num(spec.turn_lane_length_m)});
  }
  if (spec.perturb_m > 0.0) {
    gen.insert(gen.end(), {"--perturb-x", num(spec.perturb_m), "--perturb-y", num(spec.perturb_m)});
  }
  run_tool(gen, sumo_home, dir / "netgenerate.log");

  const fs::path nod = dir / "plain.nod.xml", edg = dir / "plain.edg.xml",
                 con = dir / "plain.con.xml", edg2 = dir / "plain.stretched.edg.xml";
  write_file(edg2, stretch_lane_changes(read_file(edg), read_nodes(read_file(nod)), 10.0));
  fs::path net = dir / (spec.name + ".net.xml");
  std::vector<std::string> conv = {"netconvert", "--seed",     std::to_string(spec.net_seed),
                                   "-n",         nod.string(), "-e",
                                   edg2.string()};
  std::error_code ec;
  if (fs::exists(con, ec)) conv.insert(conv.end(), {"-x", con.string()});
  // No U-turns anywhere (netgenerate's connections, passed on in plain.con.xml, neither): SUMO
  // turns a car around within one lane width, which no car can drive (its rear axle would be
  // pushed backwards), and dead-end turnarounds would also hide the fringe edges that through
  // traffic enters and leaves by. Junction corners get a 9 m radius (SUMO's default is 4 m, a
  // corner tighter than a car's rear axle can follow at a turn).
  conv.insert(conv.end(), {"--no-turnarounds", "true", "--junctions.corner-detail", "6",
                           "--default.junctions.radius", "9", "--junctions.internal-link-detail",
                           "8", "--tls.default-type", "static", "-o", net.string()});
  if (spec.sidewalks) conv.insert(conv.end(), {"--sidewalks.guess", "--crossings.guess"});
  if (spec.bike_lanes) conv.emplace_back("--bikelanes.guess");
  run_tool(conv, sumo_home, dir / "netconvert.log");
  return net;
}

}  // namespace dplan::world::detail
