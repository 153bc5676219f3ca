// dplan_fuzz_checkpoint_seeds DIR: writes the seeds of the 'checkpoint' fuzz target: a dplan
// checkpoint of the tiny model with an EMA copy (tiny.dpt) and the same weights as an
// official-key .npz with its args.json (tiny_official.npz). Random weights, fixed seed.
#include <torch/torch.h>

#include <filesystem>
#include <iostream>

#include "dplan/model/checkpoint.hpp"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: dplan_fuzz_checkpoint_seeds DIR\n";
    return 2;
  }
  namespace fs = std::filesystem;
  using namespace dplan::model;
  const fs::path dir = argv[1];
  fs::create_directories(dir);
  const auto cfg = ModelConfig::named("tiny");
  DiffusionPlanner model(cfg, 1), ema(cfg, 2);
  save_checkpoint(Checkpoint::from_model(model, Normalization::official(), &ema), dir / "tiny.dpt");
  OfficialWeights official;
  official.weights = state_dict(*model);
  official.args_json = cfg.to_json();
  write_official_npz(official, dir / "tiny_official.npz");
  return 0;
}
