#include "dplan/core/progress.hpp"

#include <fmt/format.h>
#include <unistd.h>

#include <cmath>

namespace dplan {

std::string format_duration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  if (seconds < 60) return fmt::format("{:.1f}s", seconds);
  const long long total = std::llround(seconds);
  if (total < 3600) return fmt::format("{}m{:02d}s", total / 60, static_cast<int>(total % 60));
  return fmt::format("{}h{:02d}m", total / 3600, static_cast<int>((total % 3600) / 60));
}

ProgressLine::ProgressLine(std::string label, std::size_t total, std::FILE* out)
    : label_(std::move(label)),
      total_(total),
      out_(out),
      is_tty_(out != nullptr && isatty(fileno(out)) != 0),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {}

ProgressLine::~ProgressLine() { finish(); }

void ProgressLine::advance(std::size_t n, const std::string& note) {
  done_ += n;
  if (!note.empty()) note_ = note;
  const auto now = std::chrono::steady_clock::now();
  const double since = std::chrono::duration<double>(now - last_draw_).count();
  if (since >= (is_tty_ ? 0.2 : 5.0)) {
    last_draw_ = now;
    draw(false);
  }
}

void ProgressLine::finish() {
  if (finished_) return;
  finished_ = true;
  draw(true);
}

void ProgressLine::draw(bool final_line) {
  if (quiet_ || out_ == nullptr) return;
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double rate = elapsed > 0 ? static_cast<double>(done_ - skipped_) / elapsed : 0.0;
  std::string line = fmt::format("{}: {}/{}", label_, done_, total_);
  if (total_ > 0) line += fmt::format(" ({:.0f}%)", 100.0 * static_cast<double>(done_) / total_);
  line += fmt::format(", {:.1f}/s", rate);
  if (final_line) {
    line += fmt::format(", {} elapsed", format_duration(elapsed));
  } else if (rate > 0 && total_ > done_) {
    line += fmt::format(", ETA {}", format_duration(static_cast<double>(total_ - done_) / rate));
  }
  if (!note_.empty() && !final_line) line += " | " + note_;
  if (is_tty_) {
    std::fprintf(out_, "\r\033[K%s%s", line.c_str(), final_line ? "\n" : "");
  } else {
    std::fprintf(out_, "%s\n", line.c_str());
  }
  std::fflush(out_);
}

}  // namespace dplan
