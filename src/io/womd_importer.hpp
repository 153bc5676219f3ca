// Waymo Open Motion scenes in the Nocturne / GPUDrive JSON layout (private to dplan_io).
// Variant, heading unit, invalid-value filler and ego are detected from the file itself.
#pragma once

#include "dplan/io/importer.hpp"

namespace dplan::io {

class WomdImporter final : public Importer {
 public:
  explicit WomdImporter(ImportOptions options) : options_(std::move(options)) {}

 private:
  std::vector<scenario::Scenario> import_file_impl(const std::filesystem::path& path,
                                                   ImportReport& report) override;
  ImportOptions options_;
};

}  // namespace dplan::io
