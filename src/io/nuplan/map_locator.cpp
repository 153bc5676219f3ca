#include "io/nuplan/map_locator.hpp"

namespace dplan::io::nuplan {

fs::path resolve_map(const ImportOptions& options, const LogInfo& log, const std::string& db_file,
                     std::vector<std::string>& notes) {
  std::error_code ec;
  if (options.nuplan_map) {
    const fs::path& p = *options.nuplan_map;
    if (!fs::is_regular_file(p, ec))
      throw DataError(p.string(), "", "no such map file (--nuplan-map)");
    notes.push_back("map: " + p.string() + " (given)");
    return p;
  }
  fs::path root;
  std::string root_from;
  if (options.nuplan_maps_root) {
    root = *options.nuplan_maps_root;
    root_from = "--nuplan-maps-root";
  } else {
    throw DataError(db_file, "log.map_version",
                    "no map for map '" +
                        (log.map_version.empty() ? log.location : log.map_version) +
                        "': give --nuplan-map, --nuplan-maps-root or set $NUPLAN_MAPS_ROOT");
  }
  if (!fs::is_directory(root, ec))
    throw DataError(root.string(), "", "maps root is not a directory (" + root_from + ")");

  // Maps are filed under log.map_version (e.g. us-nv-las-vegas-strip); log.location is a looser
  // label (las_vegas), tried second.
  std::vector<std::string> names;
  for (const std::string& n : {log.map_version, log.location}) {
    if (!n.empty() && std::find(names.begin(), names.end(), n) == names.end()) names.push_back(n);
  }
  const fs::path json_path = root / "nuplan-maps-v1.0.json";
  nlohmann::json versions;
  if (fs::is_regular_file(json_path, ec)) {
    std::ifstream in(json_path);
    try {
      versions = nlohmann::json::parse(in);
    } catch (const nlohmann::json::exception& e) {
      throw DataError(json_path.string(), "", std::string("not valid JSON: ") + e.what());
    }
    if (!versions.is_object())
      throw DataError(json_path.string(), "", "expected a JSON object keyed by map name");
  }
  std::vector<std::string> tried;
  for (const std::string& name : names) {
    if (versions.is_object() && versions.contains(name)) {
      const auto& entry = versions[name];
      if (!entry.is_object() || !entry.contains("version") || !entry["version"].is_string()) {
        throw DataError(json_path.string(), name + ".version", "expected a string");
      }
      fs::path p = root / name / entry["version"].get<std::string>() / "map.gpkg";
      if (fs::is_regular_file(p, ec)) {
        notes.push_back("map: " + p.string() + " (version from nuplan-maps-v1.0.json)");
        return p;
      }
      tried.push_back(p.string());
    }
    // No version file, or it does not list the map: use the only version directory there is.
    std::vector<fs::path> found;
    if (fs::is_directory(root / name, ec)) {
      for (const auto& e : fs::directory_iterator(root / name, ec)) {
        if (e.is_directory() && fs::is_regular_file(e.path() / "map.gpkg", ec))
          found.push_back(e.path() / "map.gpkg");
      }
    }
    if (found.size() == 1) {
      notes.push_back("map: " + found[0].string() + " (the only version of " + name + ")");
      return found[0];
    }
    if (found.size() > 1) {
      throw DataError(
          db_file, "log.map_version",
          fmt::format("{} versions of map '{}' under {} and {} does not say which to use",
                      found.size(), name, root.string(), json_path.string()));
    }
    tried.push_back((root / name / "<version>" / "map.gpkg").string());
  }
  std::string list;
  for (const auto& t : tried) list += (list.empty() ? "" : ", ") + t;
  throw DataError(db_file, "log.map_version",
                  "map '" + names.front() + "' not found under " + root.string() + " (" +
                      root_from + "); looked for " + list);
}

}  // namespace dplan::io::nuplan
