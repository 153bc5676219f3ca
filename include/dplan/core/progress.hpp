// A live progress line for long-running work (imports, feature building, training).
//
//   dplan::ProgressLine progress("import", files.size());
//   for (...) { ...; progress.advance(); }
//   progress.finish();
//
// On a terminal the line is redrawn in place; otherwise a line is printed every few seconds.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdio>
#include <string>

namespace dplan {

class ProgressLine {
 public:
  ProgressLine(std::string label, std::size_t total, std::FILE* out = stderr);
  ProgressLine(const ProgressLine&) = delete;
  ProgressLine& operator=(const ProgressLine&) = delete;
  ProgressLine(ProgressLine&&) = delete;
  ProgressLine& operator=(ProgressLine&&) = delete;
  ~ProgressLine();

  /// Marks `n` more items done; redraws at most every 0.2 s (terminal) or 5 s (log file).
  void advance(std::size_t n = 1, const std::string& note = {});
  /// Marks `n` items as done before this process started (a resumed run): they count towards
  /// done/total but not towards the rate or the ETA.
  void skip(std::size_t n) {
    done_ += n;
    skipped_ += n;
  }
  /// Prints the final line (done/total, rate, elapsed). Idempotent.
  void finish();
  /// Disables all output (used by --quiet).
  void set_quiet(bool quiet) { quiet_ = quiet; }

  std::size_t done() const { return done_; }

 private:
  void draw(bool final_line);

  std::string label_;
  std::size_t total_;
  std::size_t done_ = 0;
  std::size_t skipped_ = 0;
  std::FILE* out_;
  bool is_tty_;
  bool quiet_ = false;
  bool finished_ = false;
  std::string note_;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
};

/// Formats seconds as "1h02m", "3m05s" or "4.2s".
std::string format_duration(double seconds);

}  // namespace dplan
