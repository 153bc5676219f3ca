// Which map.gpkg a nuPlan log uses: --nuplan-map, else <maps root>/<map_version>/<version>/.
#pragma once

#include "io/nuplan/common.hpp"
#include "io/nuplan/log_db.hpp"

namespace dplan::io::nuplan {

// The map file for `log` (its choice noted in `notes`); DataError naming db_file when none.
fs::path resolve_map(const ImportOptions& options, const LogInfo& log, const std::string& db_file,
                     std::vector<std::string>& notes);

}  // namespace dplan::io::nuplan
