#include "dplan/core/version.hpp"

#include <ATen/Parallel.h>
#include <fmt/format.h>
#include <torch/version.h>

#include "commands.hpp"
#include "dplan/core/runtime_info.hpp"

namespace dplan::cli {

std::string version_text() {
  // Touch libtorch's BLAS-backed code path so that the library is resolved before we look.
  const int threads = at::get_num_threads();
  const BlasInfo blas = detect_blas();
  return fmt::format(
      "dplan {}\n"
      "git revision: {}\n"
      "libtorch: {} (intra-op threads: {})\n"
      "BLAS: {}",
      kVersion, kGitRevision, TORCH_VERSION, threads, to_string(blas));
}

}  // namespace dplan::cli
