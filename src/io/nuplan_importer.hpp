// Private to dplan_io.
#pragma once

#include "dplan/io/importer.hpp"

namespace dplan::io {

class NuplanImporter final : public Importer {
 public:
  explicit NuplanImporter(ImportOptions options) : options_(std::move(options)) {}

 private:
  std::vector<scenario::Scenario> import_file_impl(const std::filesystem::path& path,
                                                   ImportReport& report) override;
  ImportOptions options_;
};

}  // namespace dplan::io
