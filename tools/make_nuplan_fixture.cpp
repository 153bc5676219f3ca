// dplan_make_nuplan_fixture DIR [--colliding-fids]: writes a tiny, schema-faithful nuPlan log and
// map (the nuPlan importer's test fixture) so that the importer can be tried without the dataset:
//
//   dplan_make_nuplan_fixture /tmp/np
//   dplan import nuplan /tmp/np/<log>.db --nuplan-maps-root /tmp/np/maps --out /tmp/np.db
#include <cstring>
#include <exception>
#include <iostream>
#include <string>

#include "support/nuplan_fixture.hpp"

int main(int argc, char** argv) {
  std::string dir;
  dplan::test::NuplanFixtureOptions options;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--colliding-fids") {
      options.colliding_fids = true;
    } else if (arg == "-h" || arg == "--help") {
      std::cout << "usage: dplan_make_nuplan_fixture DIR [--colliding-fids]\n"
                   "Writes DIR/<log>.db and DIR/maps/<map>/<version>/map.gpkg (+ "
                   "nuplan-maps-v1.0.json).\n";
      return 0;
    } else if (dir.empty() && !arg.empty() && arg[0] != '-') {
      dir = arg;
    } else {
      std::cerr << "dplan_make_nuplan_fixture: unexpected argument '" << arg << "'\n";
      return 2;
    }
  }
  if (dir.empty()) {
    std::cerr << "usage: dplan_make_nuplan_fixture DIR [--colliding-fids]\n";
    return 2;
  }
  try {
    const auto fx = dplan::test::write_nuplan_fixture(dir, options);
    std::cout << "log:  " << fx.db_path.string() << " (" << fx.frames.size() << " lidar_pc, "
              << fx.agents.size() << " tracks, " << fx.tags.size() << " scenario tags)\n"
              << "map:  " << fx.gpkg_path.string() << "\n"
              << "maps root: " << fx.maps_root.string() << "\n";
  } catch (const std::exception& e) {
    std::cerr << "dplan_make_nuplan_fixture: " << e.what() << '\n';
    return 1;
  }
  return 0;
}
