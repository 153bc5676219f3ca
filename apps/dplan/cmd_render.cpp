// dplan render: a scene of a store as PNG/SVG/PDF, or an animation (GIF/MP4) of the log or of a
// closed-loop run written by `dplan simulate --out DIR`.
#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "dplan/core/error.hpp"
#include "dplan/scenario/store.hpp"
#include "dplan/viz/animation.hpp"
#include "dplan/viz/renderer.hpp"
#include "dplan/viz/run_dir.hpp"
#include "dplan/viz/scene.hpp"

namespace dplan::cli {

namespace {

namespace fs = std::filesystem;

struct RenderCliOptions {
  std::string store;
  std::string scenario;
  int step = -1;  // -1: the scenario's current step (or the run's first)
  std::string view = "ego";
  std::string run;
  int size = 800;
  double radius_m = 45.0;
  int every = 1;
  bool no_legend = false;
  std::string out;
  bool quiet = false;
  bool at_failure = false;
};

std::string lower_extension(const fs::path& p) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return e;
}

int run_render(RenderCliOptions opt) {
  const fs::path out(opt.out);
  const std::string ext = lower_extension(out);
  const bool animation = ext == ".gif" || ext == ".mp4";
  if (!animation) (void)viz::image_format_for(out);  // fail early on a bad extension
  viz::RenderOptions ro;
  ro.view = viz::parse_view_mode(opt.view);
  ro.width_px = ro.height_px = opt.size;
  ro.ego_view_radius_m = opt.radius_m;
  ro.legend = !opt.no_legend;
  ro.validate();
  if (opt.every < 1) throw ConfigError("command line", "--every", "must be >= 1");

  const auto store =
      scenario::ScenarioStore::open(opt.store, scenario::ScenarioStore::Mode::kReadOnly);
  const scenario::Scenario sc = store.load(opt.scenario);
  if (opt.step >= static_cast<int>(sc.num_steps()))
    throw ConfigError(
        "command line", "--step",
        fmt::format("{} is beyond the scenario's last step {}", opt.step, sc.num_steps() - 1));

  std::optional<viz::RunHistory> run;
  if (!opt.run.empty()) {
    run = viz::read_run_history(opt.run, opt.scenario, sc);
    if (!run->note.empty() && !opt.quiet) std::cerr << "render: note: " << run->note << '\n';
  }
  std::string failure_note;
  if (opt.at_failure) {
    // The iteration where the run's first failure began (scenarios/<id>.json failure_onsets).
    if (!run) throw ConfigError("command line", "--at-failure", "needs --run");
    const fs::path file = fs::path(opt.run) / "scenarios" / (opt.scenario + ".json");
    std::ifstream in(file);
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(in);
    } catch (const std::exception& e) {
      throw DataError(file.string(), "", std::string("malformed JSON: ") + e.what());
    }
    if (!j.contains("failure_onsets"))
      throw DataError(file.string(), "failure_onsets", "missing (a run of an older dplan)");
    std::optional<std::size_t> first;
    for (const auto& [kind, v] : j["failure_onsets"].items()) {
      if (v.is_null() || (first && v.get<std::size_t>() >= *first)) continue;
      first = v.get<std::size_t>();
      failure_note = kind;
    }
    if (!first) throw DataError(file.string(), "failure_onsets", "the run did not fail");
    opt.step = static_cast<int>(run->history.start_step + *first);
  }

  if (animation) {
    if (run) {
      const viz::RunSummary summary = viz::read_run_summary(opt.run);
      viz::RunRenderOptions o;
      o.render = ro;
      o.every = opt.every;
      o.gif = ext == ".gif";
      o.subtitle = summary.label();
      fs::path gif = out;
      gif.replace_extension(".gif");
      if (!viz::find_ffmpeg() && ext == ".mp4")
        throw Error("ffmpeg is not on PATH: cannot write " + out.string());
      o.mp4 = ext == ".mp4";
      const auto r = viz::render_run(sc, run->history, o, gif);
      if (!r.note.empty() && !opt.quiet) std::cerr << "render: note: " << r.note << '\n';
      if (!opt.quiet) std::cout << fmt::format("render: {} ({} frames)\n", out.string(), r.frames);
      return kOk;
    }
    // The log itself, from --step (default: the current step) to the last step.
    const std::size_t first = opt.step >= 0
                                  ? static_cast<std::size_t>(opt.step)
                                  : static_cast<std::size_t>(std::max(0, sc.current_step));
    const int delay_cs = static_cast<int>(std::lround(100.0 * opt.every * sc.dt_s));
    std::unique_ptr<viz::GifWriter> gif;
    std::unique_ptr<viz::Mp4Writer> mp4;
    if (ext == ".gif")
      gif = std::make_unique<viz::GifWriter>(out, ro.width_px, ro.height_px, delay_cs);
    if (ext == ".mp4")
      mp4 = std::make_unique<viz::Mp4Writer>(out, ro.width_px, ro.height_px,
                                             1.0 / (opt.every * sc.dt_s));
    std::size_t frames = 0;
    for (std::size_t k = first; k < sc.num_steps(); k += static_cast<std::size_t>(opt.every)) {
      const viz::Image img = viz::render_image(viz::scene_at_step(sc, k), ro);
      if (gif) gif->add(img);
      if (mp4) mp4->add(img);
      ++frames;
    }
    if (gif) gif->finish();
    if (mp4) mp4->finish();
    if (!opt.quiet) std::cout << fmt::format("render: {} ({} frames)\n", out.string(), frames);
    return kOk;
  }

  viz::Scene scene;
  if (run) {
    const auto& h = run->history;
    const std::size_t it = opt.step < 0 ? 0
                           : static_cast<std::size_t>(opt.step) >= h.start_step
                               ? static_cast<std::size_t>(opt.step) - h.start_step
                               : h.ego.size();
    if (it >= h.ego.size())
      throw ConfigError("command line", "--step",
                        fmt::format("the run simulated steps {} to {}", h.start_step,
                                    h.start_step + h.ego.size() - 1));
    scene = viz::scene_at_iteration(sc, h, it);
    scene.subtitle = fmt::format("{}, iteration {} of {}", viz::read_run_summary(opt.run).label(),
                                 it, h.ego.size() - 1);
    if (!failure_note.empty()) scene.subtitle += ": " + failure_note + " begins";
  } else {
    const std::size_t k = opt.step >= 0 ? static_cast<std::size_t>(opt.step)
                                        : static_cast<std::size_t>(std::max(0, sc.current_step));
    scene = viz::scene_at_step(sc, k);
  }
  viz::render_file(scene, ro, out);
  if (!opt.quiet) std::cout << "render: " << out.string() << '\n';
  return kOk;
}

void register_render(CLI::App& app, Action& action) {
  auto opt = std::make_shared<RenderCliOptions>();
  auto* cmd = app.add_subcommand(
      "render",
      "Draw a scenario at a step (PNG, SVG, PDF) or animate it (GIF, MP4), from the log or "
      "from a dplan simulate run");
  cmd->add_option("--store", opt->store, "Scenario store")->required();
  cmd->add_option("--scenario", opt->scenario, "Scenario id")->required();
  cmd->add_option("--step", opt->step,
                  "Scenario step (default: the current step, or the run's first)");
  cmd->add_option("--view", opt->view, "ego: centred on the ego, heading up; map: fitted, north up")
      ->check(CLI::IsMember({"ego", "map"}))
      ->default_val("ego");
  cmd->add_option("--run", opt->run,
                  "A dplan simulate --out directory: draw the simulated ego (and its plans when "
                  "recorded with --record-plans)");
  cmd->add_option("--size", opt->size, "Image width and height in pixels")->default_val(800);
  cmd->add_option("--radius", opt->radius_m, "Ego view: metres from the ego to the image edge")
      ->default_val(45.0);
  cmd->add_option("--every", opt->every, "Animations: every N-th step")->default_val(1);
  cmd->add_flag("--no-legend", opt->no_legend, "Leave out the legend");
  cmd->add_flag("--at-failure", opt->at_failure,
                "With --run: the iteration where the run's first failure began (an at-fault "
                "collision, leaving the drivable area or the route)");
  cmd->add_option("--out", opt->out, "Output file: .png, .svg, .pdf, .gif or .mp4 (needs ffmpeg)")
      ->required();
  cmd->add_flag("-q,--quiet", opt->quiet, "Print nothing");
  cmd->callback([opt, &action] { action = [opt] { return run_render(*opt); }; });
}

const CommandRegistrar kRegisterRender(80, register_render);

}  // namespace

}  // namespace dplan::cli
