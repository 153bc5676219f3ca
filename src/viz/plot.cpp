#include "dplan/viz/plot.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>

#include "dplan/core/atomic_file.hpp"
#include "dplan/core/error.hpp"
#include "viz/detail/canvas.hpp"

namespace dplan::viz {

namespace fs = std::filesystem;
using detail::Align;
using detail::Canvas;
using geometry::Vec2;

namespace {

struct Range {
  double lo = std::numeric_limits<double>::infinity();
  double hi = -std::numeric_limits<double>::infinity();
  void add(double v) {
    if (!std::isfinite(v)) return;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  bool valid() const { return lo <= hi; }
};

double nice_step(double span, int target) {
  const double raw = span / std::max(1, target);
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double f : {1.0, 2.0, 2.5, 5.0, 10.0}) {
    if (f * p >= raw) return f * p;
  }
  return 10.0 * p;
}

std::string tick_label(double v, double step) {
  if (v == 0.0) return "0";
  const double a = std::abs(v);
  if (a >= 1e5 || a < 1e-3) return fmt::format("{:.2g}", v);
  const int decimals = std::max(0, static_cast<int>(std::ceil(-std::log10(step) - 1e-9)));
  return fmt::format("{:.{}f}", v, std::min(decimals, 6));
}

struct Rect {
  double x, y, w, h;
};

// Draws one line plot (axes, grid, ticks, labels, legend, series) into `r`.
void draw_plot(Canvas& c, const LinePlot& p, Rect r) {
  const double u = std::clamp(r.w / 900.0, 0.7, 2.0);
  const double f_tick = 12 * u, f_label = 13 * u, f_title = 15 * u;
  const Rect a{r.x + 78 * u, r.y + 34 * u, r.w - 78 * u - 24 * u, r.h - 34 * u - 54 * u};
  auto ty = [&](double v) { return p.log_y ? (v > 0 ? std::log10(v) : NAN) : v; };
  Range xr, yr;
  for (const auto& s : p.series) {
    for (std::size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(ty(s.y[i]))) continue;
      xr.add(s.x[i]);
      yr.add(ty(s.y[i]));
    }
  }
  if (!xr.valid()) xr = {0, 1};
  if (!yr.valid()) yr = {0, 1};
  if (xr.hi - xr.lo < 1e-12) {
    xr.lo -= 0.5;
    xr.hi += 0.5;
  }
  if (yr.hi - yr.lo < 1e-12 * std::max(1.0, std::abs(yr.hi))) {
    const double d = std::max(std::abs(yr.hi) * 0.1, 0.5);
    yr.lo -= d;
    yr.hi += d;
  }
  // Round the y range out to ticks; x ticks inside the data range.
  const double ys = p.log_y ? std::max(1.0, std::round(nice_step(yr.hi - yr.lo, 5)))
                            : nice_step(yr.hi - yr.lo, 6);
  if (p.log_y) {
    yr.lo = std::floor(yr.lo);
    yr.hi = std::ceil(yr.hi);
    if (yr.hi - yr.lo < 1) yr.hi = yr.lo + 1;
  } else {
    yr.lo = std::floor(yr.lo / ys) * ys;
    yr.hi = std::ceil(yr.hi / ys) * ys;
  }
  const double xs = nice_step(xr.hi - xr.lo, 7);
  auto X = [&](double v) { return a.x + (v - xr.lo) / (xr.hi - xr.lo) * a.w; };
  auto Y = [&](double v) { return a.y + a.h - (v - yr.lo) / (yr.hi - yr.lo) * a.h; };

  c.fill_rect(a.x, a.y, a.w, a.h, colors::kBackground);
  // Grid and ticks.
  for (double v = std::ceil(xr.lo / xs) * xs; v <= xr.hi + 1e-9 * xs; v += xs) {
    c.line({X(v), a.y}, {X(v), a.y + a.h}, colors::kGrid, 1.0);
    c.text(X(v), a.y + a.h + 17 * u, tick_label(v, xs), f_tick, colors::kTextMuted, Align::kCenter);
  }
  for (double v = yr.lo; v <= yr.hi + 1e-9 * ys; v += ys) {
    c.line({a.x, Y(v)}, {a.x + a.w, Y(v)}, colors::kGrid, 1.0);
    const std::string label = p.log_y ? fmt::format("{:g}", std::pow(10.0, v)) : tick_label(v, ys);
    c.text(a.x - 7 * u, Y(v) + 4 * u, label, f_tick, colors::kTextMuted, Align::kRight);
  }
  c.stroke_rect(a.x, a.y, a.w, a.h, colors::kTextMuted, 1.0);
  // Labels.
  if (!p.title.empty())
    c.text(a.x, r.y + 22 * u, p.title, f_title, colors::kText, Align::kLeft, true);
  if (!p.x_label.empty())
    c.text(a.x + 0.5 * a.w, r.y + r.h - 12 * u, p.x_label, f_label, colors::kText, Align::kCenter);
  if (!p.y_label.empty())
    c.vertical_text(r.x + 18 * u, a.y + 0.5 * a.h, p.y_label + (p.log_y ? " (log)" : ""), f_label,
                    colors::kText);
  // Series, clipped to the axes; gaps at non-finite values.
  cairo_t* cr = c.cr();
  cairo_save(cr);
  cairo_rectangle(cr, a.x, a.y, a.w, a.h);
  cairo_clip(cr);
  for (std::size_t k = 0; k < p.series.size(); ++k) {
    const Series& s = p.series[k];
    const Rgb col = s.color ? *s.color : series_color(k);
    std::vector<Vec2> run;
    auto flush = [&] {
      if (s.fill && run.size() >= 2) {
        const double base = Y(p.log_y ? yr.lo : std::clamp(0.0, yr.lo, yr.hi));
        std::vector<Vec2> area = run;
        area.push_back({run.back().x, base});
        area.push_back({run.front().x, base});
        c.polygon_path(area);
        c.set_color(col, 0.35);
        cairo_fill(cr);
      }
      if (run.size() == 1) {
        c.set_color(col);
        cairo_arc(cr, run[0].x, run[0].y, 2.5 * u, 0, 2 * geometry::kPi);
        cairo_fill(cr);
      }
      c.polyline(run, col, 2.0 * u,
                 s.dashed ? std::vector<double>{6 * u, 4 * u} : std::vector<double>{});
      run.clear();
    };
    for (std::size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      const double yv = ty(s.y[i]);
      if (!std::isfinite(s.x[i]) || !std::isfinite(yv)) {
        flush();
        continue;
      }
      run.push_back({X(s.x[i]), Y(yv)});
    }
    flush();
  }
  cairo_restore(cr);
  // Legend, top right inside the axes.
  std::vector<std::size_t> named;
  for (std::size_t k = 0; k < p.series.size(); ++k)
    if (!p.series[k].label.empty()) named.push_back(k);
  if (!named.empty()) {
    double tw = 0;
    for (std::size_t k : named) tw = std::max(tw, c.text_width(p.series[k].label, f_tick));
    const double row = f_tick * 1.5, sw = 24 * u, pad = 7 * u;
    const double w = sw + tw + 3 * pad, h = row * static_cast<double>(named.size()) + pad;
    const double x0 = a.x + a.w - w - 6 * u, y0 = a.y + 6 * u;
    c.fill_rect(x0, y0, w, h, colors::kPanel);
    c.stroke_rect(x0, y0, w, h, colors::kGrid, 1.0);
    for (std::size_t i = 0; i < named.size(); ++i) {
      const Series& s = p.series[named[i]];
      const double yc = y0 + 0.5 * pad + row * (static_cast<double>(i) + 0.5);
      c.polyline({{x0 + pad, yc}, {x0 + pad + sw, yc}}, s.color ? *s.color : series_color(named[i]),
                 2.4 * u, s.dashed ? std::vector<double>{6 * u, 4 * u} : std::vector<double>{});
      c.text(x0 + 2 * pad + sw, yc + 0.35 * f_tick, s.label, f_tick, colors::kText);
    }
  }
}

void write_canvas(Canvas& c, const fs::path& path) {
  if (path.has_parent_path()) fs::create_directories(path.parent_path());
  write_file_atomic(path, c.finish());
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto i = static_cast<std::size_t>(std::floor(pos));
  const std::size_t j = std::min(i + 1, v.size() - 1);
  return v[i] + (pos - static_cast<double>(i)) * (v[j] - v[i]);
}

}  // namespace

void render_plot(const LinePlot& plot, const fs::path& path, int width_px, int height_px) {
  Canvas c(image_format_for(path), width_px, height_px);
  c.fill_rect(0, 0, width_px, height_px, colors::kBackground);
  draw_plot(c, plot, {0, 0, static_cast<double>(width_px), static_cast<double>(height_px)});
  write_canvas(c, path);
}

void render_figure(const Figure& fig, const fs::path& path) {
  if (fig.panels.empty()) throw Error("render_figure: no panels");
  const int h = fig.panel_height_px * static_cast<int>(fig.panels.size());
  Canvas c(image_format_for(path), fig.width_px, h);
  c.fill_rect(0, 0, fig.width_px, h, colors::kBackground);
  for (std::size_t i = 0; i < fig.panels.size(); ++i)
    draw_plot(c, fig.panels[i],
              {0, static_cast<double>(i) * fig.panel_height_px, static_cast<double>(fig.width_px),
               static_cast<double>(fig.panel_height_px)});
  write_canvas(c, path);
}

std::vector<TrainingRecord> read_training_log(const fs::path& file_or_dir) {
  const fs::path file = fs::is_directory(file_or_dir) ? file_or_dir / "metrics.jsonl" : file_or_dir;
  std::ifstream in(file);
  if (!in) throw DataError(file.string(), "", "cannot be opened");
  std::vector<TrainingRecord> out;
  std::string line;
  std::size_t n = 0;
  auto opt = [](const nlohmann::json& j, const char* k) -> std::optional<double> {
    if (j.contains(k) && j[k].is_number()) return j[k].get<double>();
    return std::nullopt;
  };
  while (std::getline(in, line)) {
    ++n;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(line);
    } catch (const nlohmann::json::exception& e) {
      throw DataError(file.string(), fmt::format("line {}", n), "not valid JSON");
    }
    if (!j.is_object() || !j.contains("step") || !j["step"].is_number())
      throw DataError(file.string(), fmt::format("line {}: step", n), "missing or not a number");
    out.push_back({j["step"].get<double>(), opt(j, "loss"), opt(j, "val_loss"), opt(j, "lr")});
  }
  return out;
}

void plot_training_curves(const fs::path& file_or_dir, const fs::path& out) {
  const auto records = read_training_log(file_or_dir);
  Series loss{"loss", {}, {}, colors::kPlan, false};
  Series val{"validation loss", {}, {}, colors::kHistory, false};
  Series lr{"learning rate", {}, {}, colors::kGroundTruth, false};
  bool positive = true;
  for (const auto& r : records) {
    if (r.loss) {
      loss.x.push_back(r.step);
      loss.y.push_back(*r.loss);
      positive = positive && *r.loss > 0;
    }
    if (r.val_loss) {
      val.x.push_back(r.step);
      val.y.push_back(*r.val_loss);
      positive = positive && *r.val_loss > 0;
    }
    if (r.lr) {
      lr.x.push_back(r.step);
      lr.y.push_back(*r.lr);
    }
  }
  Figure fig;
  LinePlot a{"Training and validation loss", "step", "loss", {}, positive};
  if (!loss.x.empty()) a.series.push_back(loss);
  if (!val.x.empty()) a.series.push_back(val);
  LinePlot b{"Learning rate", "step", "lr", {lr}, false};
  fig.panels = {a, b};
  render_figure(fig, out);
}

void plot_speed_jerk_profiles(const std::vector<ProfileSeries>& series, const fs::path& out) {
  LinePlot speed{"Speed", "t [s]", "speed [m/s]", {}, false};
  LinePlot jerk{"Longitudinal jerk", "t [s]", "jerk [m/s^3]", {}, false};
  for (std::size_t k = 0; k < series.size(); ++k) {
    const auto& st = series[k].states;
    if (st.empty()) continue;
    Series v{series[k].label, {}, {}, series_color(k), false};
    std::vector<double> t, a;
    bool has_accel = false;
    for (const auto& s : st) {
      t.push_back(static_cast<double>(s.time_us - st.front().time_us) * 1e-6);
      v.y.push_back(s.v_lon);
      a.push_back(s.a_lon);
      has_accel = has_accel || std::abs(s.a_lon) > 1e-9;
    }
    v.x = t;
    speed.series.push_back(v);
    // Plans often carry no acceleration: difference the speed first.
    if (!has_accel) {
      for (std::size_t i = 0; i + 1 < st.size(); ++i) {
        const double dt = t[i + 1] - t[i];
        a[i] = dt > 0 ? (v.y[i + 1] - v.y[i]) / dt : 0.0;
      }
      if (st.size() >= 2) a.back() = a[a.size() - 2];
    }
    Series j{series[k].label, {}, {}, series_color(k), false};
    for (std::size_t i = 0; i + 1 < st.size(); ++i) {
      const double dt = t[i + 1] - t[i];
      if (dt <= 0) continue;
      j.x.push_back(0.5 * (t[i] + t[i + 1]));
      j.y.push_back((a[i + 1] - a[i]) / dt);
    }
    jerk.series.push_back(j);
  }
  Figure fig;
  fig.panels = {speed, jerk};
  render_figure(fig, out);
}

void plot_latency_histogram(const std::vector<double>& ms, const fs::path& out,
                            const std::string& title, int bins) {
  if (bins < 1) throw Error("plot_latency_histogram: bins must be >= 1");
  std::vector<double> v;
  for (double x : ms)
    if (std::isfinite(x)) v.push_back(x);
  if (v.empty()) throw Error("plot_latency_histogram: no finite latencies");
  const double lo = *std::min_element(v.begin(), v.end());
  double hi = *std::max_element(v.begin(), v.end());
  if (hi - lo < 1e-9) hi = lo + 1.0;
  const double w = (hi - lo) / bins;
  std::vector<double> counts(static_cast<std::size_t>(bins), 0.0);
  for (double x : v)
    counts[std::min<std::size_t>(static_cast<std::size_t>((x - lo) / w), bins - 1)] += 1.0;
  double mean = 0;
  for (double x : v) mean += x;
  mean /= static_cast<double>(v.size());
  const double p50 = percentile(v, 0.5), p90 = percentile(v, 0.9), p99 = percentile(v, 0.99);
  // Bars as a filled step outline, markers as vertical lines; the legend names the statistics.
  LinePlot p{fmt::format("{} ({} samples)", title, v.size()), "latency [ms]", "count", {}, false};
  Series bars{"", {}, {}, colors::kPlan, false, true};
  bars.x.push_back(lo);
  bars.y.push_back(0);
  for (int b = 0; b < bins; ++b) {
    bars.x.insert(bars.x.end(), {lo + b * w, lo + (b + 1) * w});
    bars.y.insert(bars.y.end(), {counts[b], counts[b]});
  }
  bars.x.push_back(hi);
  bars.y.push_back(0);
  p.series.push_back(bars);
  const double top = *std::max_element(counts.begin(), counts.end());
  auto marker = [&](const std::string& label, double x, Rgb c, bool dashed) {
    p.series.push_back({fmt::format("{} {:.2f} ms", label, x), {x, x}, {0, top}, c, dashed});
  };
  marker("mean", mean, colors::kHistory, false);
  marker("p50", p50, colors::kGroundTruth, true);
  marker("p90", p90, colors::kPrediction, true);
  marker("p99", p99, {0xE6, 0x9F, 0x00}, true);
  render_plot(p, out);
}

}  // namespace dplan::viz
