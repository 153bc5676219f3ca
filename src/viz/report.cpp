#include "dplan/viz/report.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <ctime>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <set>
#include <sstream>

#include "dplan/core/atomic_file.hpp"
#include "dplan/core/error.hpp"
#include "dplan/core/progress.hpp"
#include "dplan/core/version.hpp"
#include "dplan/scenario/store.hpp"
#include "dplan/viz/animation.hpp"
#include "dplan/viz/renderer.hpp"
#include "dplan/viz/run_dir.hpp"
#include "dplan/viz/scene.hpp"

namespace dplan::viz {

namespace fs = std::filesystem;

namespace {

// nuPlan's scored metrics in the order of the CLS formula, with short column names.
const std::vector<std::pair<std::string, std::string>>& metric_columns() {
  static const std::vector<std::pair<std::string, std::string>> m = {
      {"no_ego_at_fault_collisions", "no collision"},
      {"drivable_area_compliance", "drivable area"},
      {"driving_direction_compliance", "direction"},
      {"ego_is_making_progress", "making progress"},
      {"ego_progress_along_expert_route", "progress"},
      {"time_to_collision_within_bound", "TTC"},
      {"speed_limit_compliance", "speed limit"},
      {"ego_is_comfortable", "comfort"},
  };
  return m;
}

std::string esc(const std::string& s) {
  std::string o;
  o.reserve(s.size());
  for (char c : s) {
    switch (c) {
      case '&':
        o += "&amp;";
        break;
      case '<':
        o += "&lt;";
        break;
      case '>':
        o += "&gt;";
        break;
      case '"':
        o += "&quot;";
        break;
      case '\'':
        o += "&#39;";
        break;
      default:
        o += c;
    }
  }
  return o;
}

std::string join(const std::vector<std::string>& v, const std::string& sep) {
  std::string o;
  for (const auto& s : v) o += (o.empty() ? "" : sep) + s;
  return o;
}

// A relative URL for a path under the report directory (forward slashes, escaped).
std::string url(const fs::path& rel) {
  std::string s = rel.generic_string();
  std::string o;
  for (unsigned char c : s) {
    if (std::isalnum(c) || c == '/' || c == '.' || c == '-' || c == '_') {
      o += static_cast<char>(c);
    } else {
      o += fmt::format("%{:02X}", c);
    }
  }
  return esc(o);
}

void copy_atomic(const fs::path& from, const fs::path& to) {
  std::ifstream in(from, std::ios::binary);
  if (!in) throw DataError(from.string(), "", "cannot be read");
  std::stringstream ss;
  ss << in.rdbuf();
  fs::create_directories(to.parent_path());
  write_file_atomic(to, ss.str());
}

constexpr const char* kCss = R"CSS(
:root { --plan:#2fa8df; --pred:#60b083; --gt:#6472ec; --hist:#d32b2d; --cand:#a5acb1; }
* { box-sizing: border-box; }
body { font: 14px/1.45 "DejaVu Sans", system-ui, sans-serif; color:#222; margin:0; background:#fafafa; }
header { background:#fff; border-bottom:1px solid #ddd; padding:14px 24px; }
header h1 { margin:0 0 4px; font-size:20px; }
main { padding:8px 24px 40px; }
h2 { font-size:16px; margin:26px 0 8px; }
.muted { color:#666; font-size:12px; }
table { border-collapse: collapse; background:#fff; }
th, td { border:1px solid #e2e2e2; padding:4px 8px; text-align:right; white-space:nowrap; }
th { background:#f0f2f4; font-weight:600; position:sticky; top:0; z-index:1; }
td.l, th.l { text-align:left; }
td.best { background:#dff3e4; font-weight:600; }
td.worse { color:#8a1c1c; }
td.failed { color:#8a1c1c; font-style:italic; }
th.sortable { cursor:pointer; user-select:none; }
th.sortable:after { content:" \2195"; color:#aaa; }
th.sorted-asc:after { content:" \2191"; color:#222; }
th.sorted-desc:after { content:" \2193"; color:#222; }
tr.differs td.spread { background:#fff0d6; font-weight:600; }
img.thumb { display:block; width:110px; height:110px; border:1px solid #ddd; background:#fff; }
.swatch { display:inline-block; width:12px; height:12px; border-radius:2px; vertical-align:-1px; margin-right:5px; }
.controls { margin:8px 0; display:flex; gap:16px; align-items:center; }
a { color:#1f6fa8; }
a.media { text-decoration:none; margin-left:6px; }
#lightbox { display:none; position:fixed; inset:0; background:rgba(0,0,0,.75); z-index:10;
            align-items:center; justify-content:center; flex-direction:column; }
#lightbox.open { display:flex; }
#lightbox img, #lightbox video { max-width:92vw; max-height:86vh; background:#fff; }
#lightbox .cap { color:#fff; margin-top:8px; }
)CSS";

constexpr const char* kJs = R"JS(
(function () {
  'use strict';
  function value(cell, numeric) {
    var v = cell.getAttribute('data-v');
    if (v === null) v = cell.textContent.trim();
    if (!numeric) return v.toLowerCase();
    if (v === '') return null;
    var x = parseFloat(v);
    return isNaN(x) ? null : x;
  }
  function sortTable(key, dir) {
    var table = document.getElementById('scenarios');
    if (!table) return false;
    var ths = table.tHead.rows[0].cells, idx = -1, th = null;
    for (var i = 0; i < ths.length; i++) {
      if ((ths[i].getAttribute('data-key') || '').toLowerCase() === key.toLowerCase()) { idx = i; th = ths[i]; }
    }
    if (idx < 0) return false;
    key = th.getAttribute('data-key');
    var numeric = th.getAttribute('data-type') === 'num';
    var sign = dir === 'desc' ? -1 : 1;
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows);
    rows.forEach(function (r, k) { r._k = k; });
    rows.sort(function (a, b) {
      var va = value(a.cells[idx], numeric), vb = value(b.cells[idx], numeric);
      if (va === null && vb === null) return a._k - b._k;
      if (va === null) return 1;       // missing values last in either direction
      if (vb === null) return -1;
      if (va < vb) return -sign;
      if (va > vb) return sign;
      return a._k - b._k;
    });
    rows.forEach(function (r) { body.appendChild(r); });
    for (var j = 0; j < ths.length; j++) ths[j].classList.remove('sorted-asc', 'sorted-desc');
    th.classList.add(dir === 'desc' ? 'sorted-desc' : 'sorted-asc');
    document.body.setAttribute('data-sorted', key + ':' + dir);
    return true;
  }
  function applyFilter() {
    var only = document.getElementById('only-differs');
    var q = (document.getElementById('search').value || '').toLowerCase();
    var rows = document.getElementById('scenarios').tBodies[0].rows, shown = 0;
    for (var i = 0; i < rows.length; i++) {
      var r = rows[i];
      var ok = (!only.checked || r.classList.contains('differs')) &&
               (q === '' || r.getAttribute('data-search').indexOf(q) >= 0);
      r.style.display = ok ? '' : 'none';
      if (ok) shown++;
    }
    document.getElementById('shown').textContent = shown;
  }
  function openMedia(href, caption) {
    var box = document.getElementById('lightbox'), holder = document.getElementById('lightbox-media');
    holder.innerHTML = '';
    var el;
    if (/\.mp4$/i.test(href)) { el = document.createElement('video'); el.controls = true; el.autoplay = true; el.loop = true; }
    else { el = document.createElement('img'); }
    el.src = href;
    holder.appendChild(el);
    document.getElementById('lightbox-cap').textContent = caption;
    box.classList.add('open');
  }
  document.addEventListener('DOMContentLoaded', function () {
    var ths = document.querySelectorAll('#scenarios th.sortable');
    Array.prototype.forEach.call(ths, function (th) {
      th.addEventListener('click', function () {
        var dir = th.classList.contains('sorted-desc') ? 'asc' :
                  th.classList.contains('sorted-asc') ? 'desc' :
                  (th.getAttribute('data-type') === 'num' ? 'desc' : 'asc');
        sortTable(th.getAttribute('data-key'), dir);
      });
    });
    document.getElementById('only-differs').addEventListener('change', applyFilter);
    document.getElementById('search').addEventListener('input', applyFilter);
    Array.prototype.forEach.call(document.querySelectorAll('a.media'), function (a) {
      a.addEventListener('click', function (ev) { ev.preventDefault(); openMedia(a.getAttribute('href'), a.getAttribute('title') || ''); });
    });
    var box = document.getElementById('lightbox');
    box.addEventListener('click', function () { box.classList.remove('open'); });
    document.addEventListener('keydown', function (ev) { if (ev.key === 'Escape') box.classList.remove('open'); });
    // ?sort=KEY[&dir=asc|desc] starts sorted (e.g. ?sort=cls0&dir=desc); 'CLS' is the first run.
    var params = new URLSearchParams(window.location.search);
    var key = params.get('sort');
    if (key) {
      if (key.toLowerCase() === 'cls') key = 'cls0';
      var dir = (params.get('dir') || 'desc').toLowerCase() === 'asc' ? 'asc' : 'desc';
      sortTable(key, dir);
    }
    applyFilter();
    window.dplanSort = sortTable;
    document.body.setAttribute('data-ready', '1');
  });
  window.addEventListener('load', function () {
    var imgs = document.images, ok = 0;
    for (var i = 0; i < imgs.length; i++) if (imgs[i].complete && imgs[i].naturalWidth > 0) ok++;
    document.body.setAttribute('data-images-loaded', ok + '/' + imgs.length);
  });
})();
)JS";

struct RunData {
  RunSummary summary;
  std::string label;
  std::map<std::string, const RunScenarioRow*> rows;
  std::map<std::string, std::string> failed;
  std::map<std::string, std::string> media;  // id -> relative path of the animation
};

struct ScenarioInfo {
  std::string id;
  std::vector<std::string> tags;
  std::string thumb;  // relative paths, empty when absent
  std::string full;
};

fs::path resolve_store(const ReportOptions& o, const std::vector<RunData>& runs,
                       std::vector<std::string>& notes) {
  if (!o.store.empty()) {
    if (!fs::exists(o.store)) throw DataError(o.store.string(), "", "store not found");
    return o.store;
  }
  for (const auto& r : runs) {
    if (r.summary.store.empty()) continue;
    fs::path s = r.summary.store;
    if (fs::exists(s)) return s;
    // A relative path in summary.json is relative to where simulate ran; try the run's parent.
    if (s.is_relative() && fs::exists(r.summary.dir.parent_path() / s))
      return r.summary.dir.parent_path() / s;
  }
  notes.emplace_back("no scenario store found (pass --store): no thumbnails");
  return {};
}

std::string fmt_score(double v) { return fmt::format("{:.2f}", v); }

}  // namespace

void ReportOptions::validate() const {
  if (runs.empty()) throw ConfigError("command line", "--runs", "at least one run directory");
  if (out.empty()) throw ConfigError("command line", "--out", "required");
  if (thumbnail_px < 32 || thumbnail_px > 2048)
    throw ConfigError("command line", "thumbnail_px", "must be within 32..2048");
  if (!(highlight_gap >= 0.0)) throw ConfigError("command line", "highlight_gap", "must be >= 0");
}

namespace {

// The runs' summaries, labelled "planner (mode)" (made unique with the directory name).
std::vector<RunData> load_runs(const ReportOptions& o) {
  std::vector<RunData> runs;
  for (const auto& dir : o.runs) {
    RunData r;
    r.summary = read_run_summary(dir);
    runs.push_back(std::move(r));
  }
  std::map<std::string, int> label_count;
  for (const auto& r : runs) ++label_count[r.summary.label()];
  for (auto& r : runs) {
    r.label = r.summary.label();
    if (label_count[r.label] > 1) r.label += " [" + r.summary.dir.filename().string() + "]";
    for (const auto& row : r.summary.per_scenario) r.rows[row.id] = &row;
    for (const auto& f : r.summary.failed) r.failed[f.id] = f.reason;
  }
  return runs;
}

// Every scenario of any run, in first-seen order.
std::vector<ScenarioInfo> collect_scenarios(const std::vector<RunData>& runs) {
  std::vector<ScenarioInfo> scenarios;
  std::map<std::string, std::size_t> index;
  for (const auto& r : runs) {
    for (const auto& row : r.summary.per_scenario) {
      if (index.count(row.id) > 0) continue;
      index[row.id] = scenarios.size();
      scenarios.push_back({row.id, row.tags, "", ""});
    }
    for (const auto& f : r.summary.failed) {
      if (index.count(f.id) > 0) continue;
      index[f.id] = scenarios.size();
      scenarios.push_back({f.id, {}, "", ""});
    }
  }
  return scenarios;
}

// One scenario's thumbnails and animations (copied from the runs or rendered).
void add_media(ScenarioInfo& info, std::vector<RunData>& runs,
               std::optional<scenario::ScenarioStore>& store, const ReportOptions& o,
               ReportResult& result) {
  std::optional<scenario::Scenario> sc;
  if (store && store->contains(info.id)) {
    try {
      sc = store->load(info.id);
    } catch (const DataError& e) {
      result.notes.push_back(info.id + ": " + e.what());
    }
  }
  std::vector<std::optional<RunHistory>> histories(runs.size());
  if (sc) {
    for (std::size_t k = 0; k < runs.size(); ++k) {
      if (!fs::exists(run_scenario_file(runs[k].summary.dir, info.id))) continue;
      try {
        histories[k] = read_run_history(runs[k].summary.dir, info.id, *sc);
      } catch (const DataError& e) {
        result.notes.emplace_back(e.what());
      }
    }
  }
  if (sc && o.thumbnails) {
    std::size_t start = static_cast<std::size_t>(std::max(0, sc->current_step));
    for (const auto& h : histories)
      if (h) start = h->history.start_step;
    SceneOptions so;
    so.ground_truth_s = 1e6;  // the whole logged future: what the planners were scored against
    Scene s = scene_at_step(*sc, std::min(start, sc->num_steps() - 1), so);
    for (std::size_t k = 0; k < runs.size(); ++k) {
      if (!histories[k]) continue;
      Path p;
      for (const auto& e : histories[k]->history.ego) p.push_back(e.rear_axle.position());
      s.extra_paths.push_back({runs[k].label, std::move(p)});
    }
    s.subtitle = "driven paths";
    RenderOptions ro;
    ro.view = ViewMode::kMap;
    ro.map_max_extent_m = 160.0;
    ro.map_margin_m = 8.0;
    const std::string name = safe_file_name(info.id) + ".png";
    ro.width_px = ro.height_px = 720;
    render_file(s, ro, o.out / "img" / "full" / name);
    ro.width_px = ro.height_px = o.thumbnail_px;
    ro.legend = ro.time_stamp = ro.scale_bar = false;
    render_file(s, ro, o.out / "img" / "thumb" / name);
    info.thumb = "img/thumb/" + name;
    info.full = "img/full/" + name;
    ++result.thumbnails;
  }
  for (std::size_t k = 0; k < runs.size(); ++k) {
    const fs::path rel = fs::path("anim") / std::to_string(k) / (safe_file_name(info.id) + ".gif");
    const fs::path gif = run_gif_file(runs[k].summary.dir, info.id);
    fs::path mp4 = gif;
    mp4.replace_extension(".mp4");
    if (fs::exists(gif)) {
      copy_atomic(gif, o.out / rel);
      runs[k].media[info.id] = rel.generic_string();
      ++result.animations;
    } else if (fs::exists(mp4)) {
      fs::path rel_mp4 = rel;
      rel_mp4.replace_extension(".mp4");
      copy_atomic(mp4, o.out / rel_mp4);
      runs[k].media[info.id] = rel_mp4.generic_string();
      ++result.animations;
    } else if (o.render_missing_gifs && sc && histories[k]) {
      RunRenderOptions ro;
      ro.mp4 = false;
      ro.every = 2;
      ro.subtitle = runs[k].label;
      render_run(*sc, histories[k]->history, ro, o.out / rel);
      runs[k].media[info.id] = rel.generic_string();
      ++result.animations;
    }
  }
}

// The metric columns: the known ones in their order, then any others.
std::vector<std::string> metric_keys_of(const std::vector<RunData>& runs) {
  std::vector<std::string> metric_keys;
  for (const auto& [k, name] : metric_columns()) {
    for (const auto& r : runs)
      if (r.summary.metric_means.count(k) > 0) {
        metric_keys.push_back(k);
        break;
      }
  }
  {
    std::set<std::string> extra;
    for (const auto& r : runs)
      for (const auto& [k, v] : r.summary.metric_means)
        if (std::find(metric_keys.begin(), metric_keys.end(), k) == metric_keys.end())
          extra.insert(k);
    metric_keys.insert(metric_keys.end(), extra.begin(), extra.end());
  }
  return metric_keys;
}

std::string short_metric_name(const std::string& k) {
  for (const auto& [key, name] : metric_columns())
    if (key == k) return name;
  return k;
}

void page_head(std::ostream& h, const ReportOptions& o, std::size_t n_runs,
               std::size_t n_scenarios) {
  char date[64] = {0};
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  std::strftime(date, sizeof(date), "%Y-%m-%d %H:%M UTC", &tm);
  h << "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n"
    << "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; "
       "img-src 'self' file: data:; media-src 'self' file:; style-src 'unsafe-inline'; "
       "script-src 'unsafe-inline'\">\n"
    << "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
    << "<title>" << esc(o.title) << "</title>\n<style>" << kCss << "</style>\n</head>\n<body>\n";
  h << "<header><h1>" << esc(o.title) << "</h1><div class=\"muted\">" << n_runs << " runs, "
    << n_scenarios << " scenarios &middot; generated " << date << " by dplan " << kVersion << " ("
    << esc(kGitRevision) << ")</div></header>\n<main>\n";
}

void runs_section(std::ostream& h, const std::vector<RunData>& runs) {
  h << "<h2>Runs</h2>\n<table id=\"runs\"><thead><tr><th class=\"l\">run</th><th "
       "class=\"l\">directory</th><th class=\"l\">store</th><th>scenarios</th><th>failed</th></tr>"
       "</thead><tbody>\n";
  for (std::size_t k = 0; k < runs.size(); ++k) {
    const auto& r = runs[k];
    h << R"(<tr><td class="l"><span class="swatch" style="background:)" << to_hex(series_color(k))
      << "\"></span>" << esc(r.label) << "</td><td class=\"l\">" << esc(r.summary.dir.string())
      << "</td><td class=\"l\">" << esc(r.summary.store) << "</td><td>" << r.summary.num_scenarios
      << "</td><td>" << r.summary.num_failed << "</td></tr>\n";
  }
  h << "</tbody></table>\n";
}

// CLS and each metric's mean; the best run per column highlighted.
void overall_section(std::ostream& h, const std::vector<RunData>& runs) {
  const std::vector<std::string> metric_keys = metric_keys_of(runs);
  const auto short_name = short_metric_name;
  h << "<h2>Overall</h2>\n<p class=\"muted\">CLS = 100 &times; the mean scenario score; metric "
       "columns are means over scenarios (0&ndash;1). The best run per column is "
       "highlighted.</p>\n<table id=\"overall\"><thead><tr><th class=\"l\">run</th><th>CLS</th>";
  for (const auto& k : metric_keys)
    h << "<th title=\"" << esc(k) << "\">" << esc(short_name(k)) << "</th>";
  h << "</tr></thead><tbody>\n";
  auto best_of = [&](auto get) {
    double best = -1e300;
    for (const auto& r : runs) {
      const auto v = get(r);
      if (v) best = std::max(best, *v);
    }
    return best;
  };
  const double best_cls =
      best_of([](const RunData& r) { return std::optional<double>(r.summary.cls); });
  for (const auto& r : runs) {
    h << "<tr data-run=\"" << esc(r.label) << R"("><td class="l">)" << esc(r.label) << "</td>";
    h << "<td class=\"" << (runs.size() > 1 && r.summary.cls >= best_cls - 1e-9 ? "best" : "")
      << "\">" << fmt_score(r.summary.cls) << "</td>";
    for (const auto& k : metric_keys) {
      const auto it = r.summary.metric_means.find(k);
      if (it == r.summary.metric_means.end()) {
        h << "<td>&ndash;</td>";
        continue;
      }
      const double best = best_of([&](const RunData& q) -> std::optional<double> {
        const auto j = q.summary.metric_means.find(k);
        return j == q.summary.metric_means.end() ? std::nullopt : std::optional<double>(j->second);
      });
      h << "<td class=\"" << (runs.size() > 1 && it->second >= best - 1e-9 ? "best" : "") << "\">"
        << fmt::format("{:.3f}", it->second) << "</td>";
    }
    h << "</tr>\n";
  }
  h << "</tbody></table>\n";
}

void by_type_section(std::ostream& h, const std::vector<RunData>& runs, const ReportOptions& o) {
  std::set<std::string> types;
  for (const auto& r : runs)
    for (const auto& [t, v] : r.summary.by_type) types.insert(t);
  if (!types.empty()) {
    h << "<h2>By scenario type</h2>\n<table id=\"by-type\"><thead><tr><th class=\"l\">type</th>";
    for (const auto& r : runs) h << "<th>" << esc(r.label) << "</th>";
    h << "</tr></thead><tbody>\n";
    for (const auto& t : types) {
      double best = -1e300;
      std::size_t count = 0;
      for (const auto& r : runs) {
        const auto it = r.summary.by_type.find(t);
        if (it != r.summary.by_type.end()) {
          best = std::max(best, it->second.score);
          count = std::max(count, it->second.count);
        }
      }
      h << "<tr><td class=\"l\">" << esc(t) << " <span class=\"muted\">(" << count
        << ")</span></td>";
      for (const auto& r : runs) {
        const auto it = r.summary.by_type.find(t);
        if (it == r.summary.by_type.end()) {
          h << "<td>&ndash;</td>";
        } else {
          const bool is_best = runs.size() > 1 && it->second.score >= best - 1e-9;
          const bool worse = it->second.score < best - o.highlight_gap;
          h << "<td class=\""
            << (is_best ? "best"
                : worse ? "worse"
                        : "")
            << "\">" << fmt_score(it->second.score) << "</td>";
        }
      }
      h << "</tr>\n";
    }
    h << "</tbody></table>\n";
  }
}

// On how many scenarios run i beats run j by more than the gap.
void head_to_head_section(std::ostream& h, const std::vector<RunData>& runs,
                          const ReportOptions& o) {
  if (runs.size() > 1) {
    h << "<h2>Head to head</h2>\n<p class=\"muted\">Cell (row, column): scenarios where the row's "
         "run scores more than "
      << fmt::format("{:g}", o.highlight_gap)
      << " points above the column's / below it.</p>\n<table id=\"pairs\"><thead><tr><th "
         "class=\"l\"></th>";
    for (const auto& r : runs) h << "<th>" << esc(r.label) << "</th>";
    h << "</tr></thead><tbody>\n";
    for (const auto& a : runs) {
      h << "<tr><td class=\"l\">" << esc(a.label) << "</td>";
      for (const auto& b : runs) {
        if (&a == &b) {
          h << "<td>&ndash;</td>";
          continue;
        }
        int wins = 0, losses = 0;
        for (const auto& [id, ra] : a.rows) {
          const auto it = b.rows.find(id);
          if (it == b.rows.end()) continue;
          const double d = 100.0 * (ra->score - it->second->score);
          wins += d > o.highlight_gap ? 1 : 0;
          losses += d < -o.highlight_gap ? 1 : 0;
        }
        h << "<td><span style=\"color:#1b7a3a\">" << wins
          << "</span> / <span "
             "style=\"color:#8a1c1c\">"
          << losses << "</span></td>";
      }
      h << "</tr>\n";
    }
    h << "</tbody></table>\n";
  }
}

void per_scenario_section(std::ostream& h, const std::vector<RunData>& runs,
                          const std::vector<ScenarioInfo>& scenarios, const ReportOptions& o) {
  const auto short_name = short_metric_name;
  h << "<h2>Per scenario</h2>\n<div class=\"controls\"><label><input type=\"checkbox\" "
       "id=\"only-differs\"> only scenarios where the runs differ by more than "
    << fmt::format("{:g}", o.highlight_gap)
    << " points</label><label>filter <input type=\"search\" id=\"search\" placeholder=\"id or "
       "tag\"></label><span class=\"muted\"><span id=\"shown\">"
    << scenarios.size()
    << "</span> shown &middot; click a column to sort &middot; &#9654; plays the run</span></div>\n"
    << "<table id=\"scenarios\"><thead><tr><th class=\"l\">scene</th><th class=\"l sortable\" "
       "data-key=\"id\" data-type=\"text\">scenario</th><th class=\"l sortable\" data-key=\"tags\" "
       "data-type=\"text\">tags</th>";
  for (std::size_t k = 0; k < runs.size(); ++k)
    h << R"(<th class="sortable" data-key="cls)" << k << R"(" data-type="num"><span )"
      << R"(class="swatch" style="background:)" << to_hex(series_color(k)) << "\"></span>"
      << esc(runs[k].label) << "</th>";
  if (runs.size() > 1)
    h << "<th class=\"sortable\" data-key=\"spread\" data-type=\"num\" title=\"best minus worst "
         "score\">spread</th>";
  h << "</tr></thead><tbody>\n";
  for (const auto& info : scenarios) {
    std::vector<std::optional<double>> score(runs.size());
    double best = -1e300, worst = 1e300;
    for (std::size_t k = 0; k < runs.size(); ++k) {
      const auto it = runs[k].rows.find(info.id);
      if (it == runs[k].rows.end()) continue;
      score[k] = 100.0 * it->second->score;
      best = std::max(best, *score[k]);
      worst = std::min(worst, *score[k]);
    }
    const bool any = best > -1e299;
    const double spread = any ? best - worst : 0.0;
    const bool differs = runs.size() > 1 && any && spread > o.highlight_gap;
    const std::string tags = join(info.tags, ", ");
    std::string search = info.id + " " + tags;
    std::transform(search.begin(), search.end(), search.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    h << "<tr data-id=\"" << esc(info.id) << "\" data-search=\"" << esc(search) << "\""
      << (differs ? " class=\"differs\"" : "") << "><td class=\"l\">";
    if (!info.thumb.empty()) {
      h << "<a href=\"" << url(info.full) << R"(" class="media" title=")" << esc(info.id)
        << R"("><img class="thumb" src=")" << url(info.thumb) << "\" alt=\"" << esc(info.id)
        << "\"></a>";
    }
    h << "</td><td class=\"l\">" << esc(info.id) << "</td><td class=\"l\">" << esc(tags) << "</td>";
    for (std::size_t k = 0; k < runs.size(); ++k) {
      const auto& r = runs[k];
      if (!score[k]) {
        const auto f = r.failed.find(info.id);
        if (f != r.failed.end()) {
          h << R"(<td class="failed" data-v="" title=")" << esc(f->second) << "\">failed</td>";
        } else {
          h << "<td data-v=\"\">&ndash;</td>";
        }
        continue;
      }
      // The metrics that cost points, as a tooltip.
      std::vector<std::string> lost;
      for (const auto& [m, v] : r.rows.at(info.id)->metrics) {
        if (!v) {
          lost.push_back(short_name(m) + " failed");
        } else if (*v < 1.0 - 1e-9) {
          lost.push_back(fmt::format("{} {:.2f}", short_name(m), *v));
        }
      }
      std::string cls;
      std::string style;
      if (differs && *score[k] >= best - 1e-9) cls = "best";
      if (*score[k] < best - o.highlight_gap) {
        cls = "worse";
        const double a = std::min(0.45, 0.08 + (best - *score[k]) / 100.0 * 0.5);
        style = fmt::format(" style=\"background:rgba(211,43,45,{:.2f})\"", a);
      }
      h << "<td class=\"" << cls << "\"" << style << " data-v=\""
        << fmt::format("{:.4f}", *score[k]) << "\" title=\""
        << esc(lost.empty() ? "every metric 1" : join(lost, ", ")) << "\">" << fmt_score(*score[k]);
      const auto m = r.media.find(info.id);
      if (m != r.media.end())
        h << R"(<a class="media" href=")" << url(m->second) << "\" title=\"" << esc(info.id)
          << " &middot; " << esc(r.label) << "\">&#9654;</a>";
      h << "</td>";
    }
    if (runs.size() > 1)
      h << R"(<td class="spread" data-v=")" << (any ? fmt::format("{:.4f}", spread) : "") << "\">"
        << (any ? fmt_score(spread) : "&ndash;") << "</td>";
    h << "</tr>\n";
  }
  h << "</tbody></table>\n";
}

void failures_and_notes(std::ostream& h, const std::vector<RunData>& runs,
                        const ReportResult& result) {
  bool any_failed = false;
  for (const auto& r : runs) any_failed = any_failed || !r.summary.failed.empty();
  if (any_failed) {
    h << "<h2>Failed scenarios</h2>\n<table id=\"failed\"><thead><tr><th class=\"l\">run</th><th "
         "class=\"l\">scenario</th><th class=\"l\">reason</th></tr></thead><tbody>\n";
    for (const auto& r : runs)
      for (const auto& f : r.summary.failed)
        h << "<tr><td class=\"l\">" << esc(r.label) << "</td><td class=\"l\">" << esc(f.id)
          << "</td><td class=\"l\">" << esc(f.reason) << "</td></tr>\n";
    h << "</tbody></table>\n";
  }
  if (!result.notes.empty()) {
    h << "<h2>Notes</h2>\n<ul class=\"muted\">\n";
    for (const auto& n : result.notes) h << "<li>" << esc(n) << "</li>\n";
    h << "</ul>\n";
  }
  h << "<p class=\"muted\">Thumbnails: the map at the first simulated step with each run's driven "
       "path (rear axle) in its colour and the logged ego future in "
       "<span class=\"swatch\" style=\"background:#6472ec\"></span>ground-truth blue.</p>\n";
  h << "</main>\n<div id=\"lightbox\"><div id=\"lightbox-media\"></div><div class=\"cap\" "
       "id=\"lightbox-cap\"></div></div>\n<script>"
    << kJs << "</script>\n</body></html>\n";
}

}  // namespace

ReportResult write_report(const ReportOptions& o) {
  o.validate();
  ReportResult result;
  std::vector<RunData> runs = load_runs(o);
  std::vector<ScenarioInfo> scenarios = collect_scenarios(runs);
  result.scenarios = scenarios.size();
  fs::create_directories(o.out);

  // Thumbnails and animations need the scenarios themselves.
  const fs::path store_path =
      (o.thumbnails || o.render_missing_gifs) ? resolve_store(o, runs, result.notes) : fs::path();
  std::optional<scenario::ScenarioStore> store;
  if (!store_path.empty()) {
    try {
      store = scenario::ScenarioStore::open(store_path);
    } catch (const DataError& e) {
      result.notes.push_back(std::string("store not readable: ") + e.what());
    }
  }
  ProgressLine progress("report", scenarios.size());
  progress.set_quiet(o.quiet);
  for (auto& info : scenarios) {
    add_media(info, runs, store, o, result);
    progress.advance(1, info.id);
  }
  progress.finish();

  std::ostringstream h;
  page_head(h, o, runs.size(), scenarios.size());
  runs_section(h, runs);
  overall_section(h, runs);
  by_type_section(h, runs, o);
  head_to_head_section(h, runs, o);
  per_scenario_section(h, runs, scenarios, o);
  failures_and_notes(h, runs, result);
  result.index = o.out / "index.html";
  write_file_atomic(result.index, h.str());
  return result;
}

}  // namespace dplan::viz
