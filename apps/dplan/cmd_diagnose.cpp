// dplan diagnose open-loop --data NPZ_DIR [--checkpoint M.dpt] [--store STORE] [--json]: where a
// model's plans and predictions go wrong open loop, next to constant velocity and standing
// still (docs/training.md, "Diagnostics").
#include <iostream>

#include "commands.hpp"
#include "dplan/aggregate/diagnostics.hpp"

namespace dplan::cli {

namespace {

struct DiagnoseOptions {
  aggregate::OpenLoopOptions open_loop;
  bool json = false;
};

void register_diagnose(CLI::App& app, Action& action) {
  auto o = std::make_shared<DiagnoseOptions>();
  auto* cmd = app.add_subcommand("diagnose", "Diagnostics of a learned planner");
  cmd->require_subcommand(1);
  auto* ol = cmd->add_subcommand(
      "open-loop",
      "ADE/FDE at 1, 3, 8 s of plans and neighbour predictions on held-out samples, next to "
      "constant velocity and standing still, first points, route coverage; per scenario type");
  ol->add_option("--data", o->open_loop.data, ".npz samples (dplan features build)")->required();
  ol->add_option("--checkpoint", o->open_loop.checkpoint,
                 "The model (default: $DPLAN_MODEL, else the shipped one)")
      ->envname("DPLAN_MODEL");
  ol->add_option("--store", o->open_loop.store, "The samples' store, for the scenario types");
  ol->add_option("--limit", o->open_loop.limit, "At most this many samples, evenly spaced");
  ol->add_option("--seed", o->open_loop.seed, "Noise seed")->default_val(0);
  ol->add_option("--batch", o->open_loop.batch, "Samples per forward pass")->default_val(16);
  ol->add_flag("--json", o->json, "Print JSON instead of a markdown table");
  ol->callback([o, &action] {
    action = [o] {
      const aggregate::OpenLoopReport r = aggregate::open_loop_diagnostics(o->open_loop);
      std::cout << (o->json ? aggregate::to_json(r) : aggregate::to_markdown(r)) << '\n';
      return kOk;
    };
  });
}

const CommandRegistrar kRegisterDiagnose(66, register_diagnose);

}  // namespace

}  // namespace dplan::cli
