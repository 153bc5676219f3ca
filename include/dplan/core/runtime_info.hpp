// Facts about the running process that users need when they report numbers: which BLAS the
// linear algebra resolves to, and the shared libraries that provide it.
//
//   BlasInfo blas = detect_blas();
//   if (blas.kind == BlasKind::kReference) warn("reference BLAS: about 8x slower");
#pragma once

#include <string>

namespace dplan {

enum class BlasKind { kOpenBlas, kReference, kMkl, kOther, kNone };

struct BlasInfo {
  BlasKind kind = BlasKind::kNone;
  std::string library;  ///< resolved path of the loaded BLAS shared object
  std::string
      description;  ///< e.g. "OpenBLAS 0.3.21 DYNAMIC_ARCH NO_AFFINITY Haswell MAX_THREADS=64"
};

/// Inspects the shared objects loaded into this process (call after libtorch is loaded).
BlasInfo detect_blas();
std::string to_string(const BlasInfo& info);

}  // namespace dplan
