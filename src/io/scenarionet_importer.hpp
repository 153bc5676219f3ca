// Private to dplan_io.
#pragma once

#include "dplan/io/importer.hpp"

namespace dplan::io {

class ScenarioNetImporter final : public Importer {
 public:
  explicit ScenarioNetImporter(ImportOptions options) : options_(std::move(options)) {}

 private:
  std::vector<scenario::Scenario> import_file_impl(const std::filesystem::path& path,
                                                   ImportReport& report) override;
  ImportOptions options_;
};

}  // namespace dplan::io
