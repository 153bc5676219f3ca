// dplan import FORMAT INPUT... --out STORE: bring recorded driving logs into a scenario store.
// The whole import is one transaction: if any input fails, the store is left as it was.
#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <thread>

#include "commands.hpp"
#include "dplan/core/error.hpp"
#include "dplan/core/progress.hpp"
#include "dplan/io/importer.hpp"
#include "dplan/scenario/store.hpp"

namespace dplan::cli {

namespace {

namespace fs = std::filesystem;

struct ImportCliOptions {
  std::string format;
  std::vector<std::string> inputs;
  std::string out;
  bool replace = false;
  int jobs = 1;
  bool quiet = false;
  std::string report_path;
  io::ImportOptions io;
  std::string nuplan_map;
  std::string nuplan_maps_root;
};

// Expands directories into the files of the format, sorted; checks that every input exists.
std::vector<fs::path> expand_inputs(const ImportCliOptions& opt) {
  const std::string ext = opt.format == "nuplan" ? ".db" : ".json";
  std::vector<fs::path> files;
  for (const auto& in : opt.inputs) {
    const fs::path p(in);
    std::error_code ec;
    if (!fs::exists(p, ec)) throw DataError(in, "", "no such file or directory");
    if (fs::is_directory(p, ec)) {
      std::vector<fs::path> found;
      for (const auto& entry : fs::directory_iterator(p)) {
        if (entry.is_regular_file() && entry.path().extension() == ext)
          found.push_back(entry.path());
      }
      std::sort(found.begin(), found.end());
      if (found.empty()) throw DataError(in, "", "directory holds no " + ext + " files");
      files.insert(files.end(), found.begin(), found.end());
    } else {
      files.push_back(p);
    }
  }
  return files;
}

struct FileResult {
  std::vector<scenario::Scenario> scenarios;
  io::ImportReport report;
  std::exception_ptr error;
};

int run_import(ImportCliOptions opt) {
  if (!opt.nuplan_map.empty()) opt.io.nuplan_map = opt.nuplan_map;
  if (!opt.nuplan_maps_root.empty()) opt.io.nuplan_maps_root = opt.nuplan_maps_root;
  if (opt.jobs < 1) throw ConfigError("command line", "--jobs", "must be >= 1");
  // Validate the format before touching the store.
  (void)io::make_importer(opt.format, opt.io);
  const auto files = expand_inputs(opt);

  auto store = scenario::ScenarioStore::open(opt.out, scenario::ScenarioStore::Mode::kReadWrite);
  auto tx = store.begin();

  // Workers parse files ahead of the writer, which puts them in input order (so the store's
  // content does not depend on --jobs). The window bounds the memory held by parsed scenes.
  const std::size_t n = files.size();
  const std::size_t window = static_cast<std::size_t>(opt.jobs) * 4;
  std::vector<std::optional<FileResult>> slots(n);
  std::mutex mu;
  std::condition_variable cv;
  std::size_t next = 0;
  std::size_t written = 0;
  bool stop = false;
  auto worker = [&]() {
    auto importer = io::make_importer(opt.format, opt.io);
    for (;;) {
      std::size_t i;
      {
        std::unique_lock<std::mutex> lock(mu);
        cv.wait(lock, [&] { return stop || next >= n || next < written + window; });
        if (stop || next >= n) return;
        i = next++;
      }
      FileResult r;
      try {
        r.scenarios = importer->import_file(files[i], r.report);
      } catch (...) {
        r.error = std::current_exception();
      }
      {
        std::lock_guard<std::mutex> lock(mu);
        slots[i] = std::move(r);
      }
      cv.notify_all();
    }
  };
  std::vector<std::thread> threads;
  for (int k = 0; k < std::min<int>(opt.jobs, static_cast<int>(n)); ++k)
    threads.emplace_back(worker);
  auto join_all = [&]() {
    {
      std::lock_guard<std::mutex> lock(mu);
      stop = true;
    }
    cv.notify_all();
    for (auto& t : threads) t.join();
    threads.clear();
  };

  ProgressLine progress("import " + opt.format, n);
  progress.set_quiet(opt.quiet);
  io::ImportReport report;
  std::size_t num_scenarios = 0;
  try {
    for (std::size_t i = 0; i < n; ++i) {
      FileResult r;
      {
        std::unique_lock<std::mutex> lock(mu);
        cv.wait(lock, [&] { return slots[i].has_value(); });
        r = std::move(*slots[i]);
        slots[i].reset();
        written = i + 1;
      }
      cv.notify_all();
      if (r.error) std::rethrow_exception(r.error);
      if (r.scenarios.empty()) {
        report.skip(files[i].string(), "", "no scenario in this file");
      }
      for (auto& sc : r.scenarios) {
        tx.put(sc, opt.replace);
        ++num_scenarios;
      }
      report.merge(r.report);
      progress.advance(1, files[i].filename().string());
    }
  } catch (...) {
    join_all();
    progress.finish();
    std::cerr << "dplan import: nothing was written; " << opt.out << " is unchanged\n";
    throw;
  }
  join_all();
  tx.log("import " + opt.format, fmt::format("{} files, {} scenarios, {} items skipped", n,
                                             num_scenarios, report.skipped.size()));
  tx.commit();
  progress.finish();

  if (!opt.report_path.empty()) {
    nlohmann::json j;
    auto items = [](const std::vector<io::ImportReport::Item>& v) {
      nlohmann::json a = nlohmann::json::array();
      for (const auto& it : v)
        a.push_back({{"file", it.file}, {"scenario", it.scenario_id}, {"what", it.what}});
      return a;
    };
    j["files"] = n;
    j["scenarios"] = num_scenarios;
    j["skipped"] = items(report.skipped);
    j["inferred"] = items(report.inferred);
    std::ofstream(opt.report_path) << j.dump(2) << '\n';
  }
  if (!opt.quiet) {
    std::cerr << fmt::format("imported {} scenarios from {} files into {}\n", num_scenarios, n,
                             opt.out);
    if (!report.inferred.empty()) {
      std::cerr << fmt::format("inferred ({}):\n", report.inferred.size());
      for (const auto& it : report.inferred) {
        std::cerr << fmt::format("  {} [{}]: {}\n", fs::path(it.file).filename().string(),
                                 it.scenario_id, it.what);
      }
    }
    if (!report.skipped.empty()) {
      std::cerr << fmt::format("skipped ({}):\n", report.skipped.size());
      for (const auto& it : report.skipped) {
        std::cerr << fmt::format("  {} [{}]: {}\n", fs::path(it.file).filename().string(),
                                 it.scenario_id, it.what);
      }
    }
  }
  return kOk;
}

}  // namespace

namespace {

void register_import(CLI::App& app, Action& action) {
  auto opt = std::make_shared<ImportCliOptions>();
  auto* cmd = app.add_subcommand(
      "import",
      "Import driving logs into a scenario store (one transaction: on any error nothing is "
      "written)");
  cmd->add_option("format", opt->format, "Input format")
      ->required()
      ->check(CLI::IsMember(io::importer_formats()));
  cmd->add_option("inputs", opt->inputs,
                  "Input files or directories (womd/scenarionet: *.json, nuplan: *.db)")
      ->required();
  cmd->add_option("--out", opt->out, "Scenario store to create or extend")->required();
  cmd->add_option("--split", opt->io.split, "Split to assign (train, val, test, ...)");
  cmd->add_option("--tag", opt->io.tags, "Extra tag for every scenario (repeatable)");
  cmd->add_flag("--replace", opt->replace, "Overwrite scenarios whose id is already in the store");
  cmd->add_option("--jobs,-j", opt->jobs, "Parallel parser threads")->default_val(1);
  cmd->add_option("--default-lane-width", opt->io.default_lane_width_m,
                  "Lane width (m) where the source gives none and no line bounds the lane")
      ->default_val(3.7);
  cmd->add_option("--nuplan-map", opt->nuplan_map, "nuplan: the map .gpkg to use for every log");
  cmd->add_option(
         "--nuplan-maps-root", opt->nuplan_maps_root,
         "nuplan: maps root (<root>/<location>/<version>/map.gpkg); default $NUPLAN_MAPS_ROOT")
      ->envname("NUPLAN_MAPS_ROOT");
  cmd->add_option("--nuplan-duration", opt->io.nuplan_scenario_duration_s,
                  "nuplan: scenario length in seconds")
      ->default_val(15.0);
  cmd->add_option("--report", opt->report_path, "Write what was skipped or inferred as JSON");
  cmd->add_flag("-q,--quiet", opt->quiet, "No progress or summary");
  cmd->callback([opt, &action] { action = [opt] { return run_import(*opt); }; });
}

const CommandRegistrar kRegisterImport(20, register_import);

}  // namespace

}  // namespace dplan::cli
