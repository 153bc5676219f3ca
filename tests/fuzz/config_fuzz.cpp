// libFuzzer target 'config' (see README.md); the entry point lives in fuzz_targets.cpp.
#include "fuzz/fuzz_targets.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const dplan::fuzz::FuzzTarget& target = dplan::fuzz::fuzz_target("config");
  dplan::fuzz::run_input(target, data, size);
  return 0;
}
