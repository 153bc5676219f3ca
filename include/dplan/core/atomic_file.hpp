// Crash-safe file writes: the content goes to a temporary file beside the target, is flushed to
// disk and then renamed over the target, so readers see the old file or the new one, never half.
//
//   write_file_atomic(dir / "summary.json", json.dump(2));
#pragma once

#include <filesystem>
#include <string_view>

namespace dplan {

/// Throws dplan::DataError naming the path when the directory is not writable or the disk is
/// full; the target is then unchanged and no temporary file is left behind.
void write_file_atomic(const std::filesystem::path& path, std::string_view content);

/// A file name made from an id: characters other than [A-Za-z0-9._-] become '_'.
std::string safe_file_name(std::string_view id);

}  // namespace dplan
