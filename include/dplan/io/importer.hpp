// Importers turn outside driving logs into dplan scenarios. One per format:
//   womd         Waymo Open Motion scenes in the Nocturne / GPUDrive JSON layout
//   scenarionet  ScenarioNet ScenarioDescription JSON (nuScenes, Waymo, nuPlan, AV2 conversions)
//   nuplan       nuPlan log .db (SQLite) + map .gpkg (GeoPackage)
//
//   ImportOptions opt;
//   auto importer = make_importer("womd", opt);
//   ImportReport report;
//   std::vector<Scenario> scenes = importer->import_file("scene.json", report);
//
// Bad input throws dplan::DataError naming the file and the field; data that is only partly
// usable is imported with the bad parts marked invalid and listed in the report.
#pragma once

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "dplan/scenario/scenario.hpp"

namespace dplan::io {

/// What an import skipped, repaired or inferred, per file.
struct ImportReport {
  struct Item {
    std::string file;
    std::string scenario_id;
    std::string what;
  };
  std::vector<Item> skipped;   ///< data left out (a lane with one point, an unusable step, ...)
  std::vector<Item> inferred;  ///< facts the file did not state (ego index, heading unit, ...)

  void skip(const std::string& file, const std::string& scenario, const std::string& what) {
    skipped.push_back({file, scenario, what});
  }
  void infer(const std::string& file, const std::string& scenario, const std::string& what) {
    inferred.push_back({file, scenario, what});
  }
  void merge(const ImportReport& other);
};

struct ImportOptions {
  std::string split;              ///< split assigned to every imported scenario ("" = none)
  std::vector<std::string> tags;  ///< extra tags for every imported scenario

  /// Lane width when the source gives none and no road line or edge bounds the lane (m).
  double default_lane_width_m = 3.7;

  // nuPlan only.
  std::optional<std::filesystem::path> nuplan_map;        ///< explicit map.gpkg
  std::optional<std::filesystem::path> nuplan_maps_root;  ///< maps/<location>/<version>/map.gpkg
  double nuplan_scenario_duration_s = 15.0;
  double nuplan_history_s = 2.1;       ///< log history kept before each scenario start
  double nuplan_future_s = 8.0;        ///< expert future kept after the last planning step
  double nuplan_map_radius_m = 200.0;  ///< map kept around the ego's path

  /// Throws dplan::ConfigError on invalid values.
  void validate() const;
};

class Importer {
 public:
  Importer() = default;
  Importer(const Importer&) = delete;
  Importer& operator=(const Importer&) = delete;
  Importer(Importer&&) = delete;
  Importer& operator=(Importer&&) = delete;
  virtual ~Importer() = default;

  /// Reads one input file (a scene JSON, a log .db) into one or more scenarios.
  std::vector<scenario::Scenario> import_file(const std::filesystem::path& path,
                                              ImportReport& report);

 private:
  virtual std::vector<scenario::Scenario> import_file_impl(const std::filesystem::path& path,
                                                           ImportReport& report) = 0;
};

/// "womd", "scenarionet" or "nuplan". Throws dplan::ConfigError for other names.
std::unique_ptr<Importer> make_importer(const std::string& format, const ImportOptions& options);
std::vector<std::string> importer_formats();

}  // namespace dplan::io
