#include "dplan/core/runtime_info.hpp"

#include <dlfcn.h>
#include <link.h>

#include <filesystem>
#include <vector>

namespace dplan {

namespace {

int collect(struct dl_phdr_info* info, size_t, void* data) {
  auto* names = static_cast<std::vector<std::string>*>(data);
  if (info->dlpi_name != nullptr && info->dlpi_name[0] != '\0')
    names->emplace_back(info->dlpi_name);
  return 0;
}

std::string resolve(const std::string& path) {
  std::error_code ec;
  auto canonical = std::filesystem::canonical(path, ec);
  return ec ? path : canonical.string();
}

}  // namespace

BlasInfo detect_blas() {
  std::vector<std::string> names;
  dl_iterate_phdr(collect, &names);
  BlasInfo info;
  std::string blas_path;
  for (const auto& n : names) {
    const std::string base = std::filesystem::path(n).filename().string();
    if (base.rfind("libblas.so", 0) == 0 || base.rfind("libopenblas", 0) == 0 ||
        base.rfind("libmkl_rt", 0) == 0) {
      blas_path = resolve(n);
      if (base.rfind("libblas.so", 0) != 0) break;  // prefer a named implementation
    }
  }
  info.library = blas_path;
  using ConfigFn = char* (*)();
  if (auto* fn = reinterpret_cast<ConfigFn>(dlsym(RTLD_DEFAULT, "openblas_get_config"))) {
    info.kind = BlasKind::kOpenBlas;
    info.description = fn();
    if (blas_path.find("openblas-pthread") != std::string::npos) {
      info.description += " (pthread)";
    } else if (blas_path.find("openblas-openmp") != std::string::npos) {
      info.description += " (openmp)";
    }
  } else if (dlsym(RTLD_DEFAULT, "MKL_Get_Version") != nullptr) {
    info.kind = BlasKind::kMkl;
    info.description = "Intel MKL";
  } else if (blas_path.find("/blas/") != std::string::npos) {
    info.kind = BlasKind::kReference;
    info.description = "reference BLAS (netlib) - about 8x slower; install libopenblas0-pthread";
  } else if (!blas_path.empty()) {
    info.kind = BlasKind::kOther;
    info.description = "unrecognised BLAS";
  } else {
    info.description = "no BLAS library loaded";
  }
  return info;
}

std::string to_string(const BlasInfo& info) {
  std::string out = info.description;
  if (!info.library.empty()) out += " [" + info.library + "]";
  return out;
}

}  // namespace dplan
