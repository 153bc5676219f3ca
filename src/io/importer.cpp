#include "dplan/io/importer.hpp"

#include <cmath>

#include "dplan/core/error.hpp"
#include "io/nuplan_importer.hpp"
#include "io/scenarionet_importer.hpp"
#include "io/womd_importer.hpp"

namespace dplan::io {

void ImportReport::merge(const ImportReport& other) {
  skipped.insert(skipped.end(), other.skipped.begin(), other.skipped.end());
  inferred.insert(inferred.end(), other.inferred.begin(), other.inferred.end());
}

void ImportOptions::validate() const {
  auto positive = [](double v, const char* field) {
    if (!(v > 0.0) || !std::isfinite(v)) throw ConfigError("import options", field, "must be > 0");
  };
  positive(default_lane_width_m, "default_lane_width_m");
  positive(nuplan_scenario_duration_s, "nuplan_scenario_duration_s");
  positive(nuplan_map_radius_m, "nuplan_map_radius_m");
  if (!(nuplan_history_s >= 0.0))
    throw ConfigError("import options", "nuplan_history_s", "must be >= 0");
  if (!(nuplan_future_s >= 0.0))
    throw ConfigError("import options", "nuplan_future_s", "must be >= 0");
}

std::vector<scenario::Scenario> Importer::import_file(const std::filesystem::path& path,
                                                      ImportReport& report) {
  const std::string file = path.string();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw DataError(file, "", "no such file");
  if (std::filesystem::is_directory(path, ec))
    throw DataError(file, "", "is a directory, expected a file");
  auto scenarios = import_file_impl(path, report);
  for (const auto& sc : scenarios) {
    try {
      sc.validate();
    } catch (const DataError& e) {
      throw DataError(file, e.field(),
                      "imported scenario '" + sc.id + "' is inconsistent: " + e.message());
    }
  }
  return scenarios;
}

std::vector<std::string> importer_formats() { return {"womd", "scenarionet", "nuplan"}; }

std::unique_ptr<Importer> make_importer(const std::string& format, const ImportOptions& options) {
  options.validate();
  if (format == "womd") return std::make_unique<WomdImporter>(options);
  if (format == "scenarionet") return std::make_unique<ScenarioNetImporter>(options);
  if (format == "nuplan") return std::make_unique<NuplanImporter>(options);
  throw ConfigError("import", "format",
                    "unknown format '" + format + "' (expected womd, scenarionet or nuplan)");
}

}  // namespace dplan::io
