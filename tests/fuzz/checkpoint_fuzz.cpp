// libFuzzer target 'checkpoint' (see README.md): a dplan checkpoint (.dpt) or an official-key
// .npz, read the way `dplan plan --checkpoint FILE` reads it (load_any_weights), then the model
// built from it. Needs libtorch, so it is built only when the fuzz build includes the model
// module (scripts/fuzz_configure.sh does); seeds come from dplan_fuzz_checkpoint_seeds.
#include <torch/torch.h>

#include <cstdint>
#include <fstream>
#include <stdexcept>

#include "dplan/core/error.hpp"
#include "dplan/model/checkpoint.hpp"
#include "fuzz/fuzz_targets.hpp"

extern "C" int LLVMFuzzerInitialize(int* /*argc*/, char*** /*argv*/) {
  torch::set_num_threads(1);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto path = dplan::fuzz::scratch_dir() / "checkpoint.dpt";
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
    if (!out) throw std::runtime_error("fuzz: cannot write " + path.string());
  }
  try {
    const auto ck = dplan::model::load_any_weights(path, dplan::model::ModelConfig::named("tiny"));
    torch::NoGradGuard no_grad;
    (void)ck.make_model();
  } catch (const dplan::Error&) {
    // The contract for bad data.
  }
  return 0;
}
