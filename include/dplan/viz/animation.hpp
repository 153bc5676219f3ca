// Animations of closed-loop runs: an animated GIF (giflib, one fixed 256-colour palette that holds
// every colour the renderer uses exactly) and, when ffmpeg is on PATH, an H.264 MP4.
//
//   RunRenderOptions o;  o.every = 2;                          // every second iteration
//   RunRenderResult r = render_run(scenario, history, o, run_dir / "render" / "id.gif");
//   // r.gif, r.mp4 (empty when ffmpeg is missing; r.note says so), r.frames
//
//   GifWriter gif("a.gif", 512, 512, /*delay_cs=*/10);      // frame by frame
//   gif.add(render_image(scene, opts));  gif.finish();       // atomic: renamed on finish()
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "dplan/sim/simulator.hpp"
#include "dplan/viz/renderer.hpp"

namespace dplan::viz {

/// The GIF palette: named_colors() first, then a 6x6x6 colour cube and a grey ramp (256 in all).
const std::vector<Rgb>& gif_palette();
/// Palette index of the nearest colour (exact for every named colour).
std::uint8_t gif_palette_index(Rgb c);

/// Writes frames of one size to a looping GIF. The file appears at `path` only on finish();
/// a writer destroyed before that leaves nothing behind.
class GifWriter {
 public:
  GifWriter(std::filesystem::path path, int width, int height, int delay_cs);
  GifWriter(const GifWriter&) = delete;
  GifWriter& operator=(const GifWriter&) = delete;
  GifWriter(GifWriter&&) = delete;
  GifWriter& operator=(GifWriter&&) = delete;
  ~GifWriter();
  /// Throws dplan::Error when the image size differs from the writer's.
  void add(const Image& frame);
  void finish();
  std::size_t frames() const { return frames_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::size_t frames_ = 0;
};

/// The ffmpeg executable on PATH, if any.
std::optional<std::filesystem::path> find_ffmpeg();

/// Pipes frames to ffmpeg (libx264, yuv420p, even sizes). Like GifWriter, atomic on finish().
/// Throws dplan::Error when ffmpeg is not on PATH or fails.
class Mp4Writer {
 public:
  Mp4Writer(std::filesystem::path path, int width, int height, double fps);
  Mp4Writer(const Mp4Writer&) = delete;
  Mp4Writer& operator=(const Mp4Writer&) = delete;
  Mp4Writer(Mp4Writer&&) = delete;
  Mp4Writer& operator=(Mp4Writer&&) = delete;
  ~Mp4Writer();
  void add(const Image& frame);
  void finish();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

struct RunRenderOptions {
  RenderOptions render = default_render();
  SceneOptions scene;
  int every = 1;    ///< render every N-th iteration (the last one always)
  bool mp4 = true;  ///< also write <stem>.mp4 when ffmpeg is on PATH
  bool gif = true;
  std::string subtitle;  ///< e.g. "pdm-closed, reactive"; the default names the mode
  void validate() const;

  static RenderOptions default_render() {
    RenderOptions r;
    r.width_px = 512;
    r.height_px = 512;
    return r;
  }
};

struct RunRenderResult {
  std::size_t frames = 0;
  std::filesystem::path gif;  ///< empty when not written
  std::filesystem::path mp4;  ///< empty when not written
  std::string note;           ///< e.g. "ffmpeg not found: no MP4"
};

/// Renders a finished simulation frame by frame. `gif_path` names the GIF; the MP4 goes beside
/// it with the extension .mp4. Parent directories are created. Frames show real time
/// (delay = every x the scenario's step).
RunRenderResult render_run(const scenario::Scenario& scenario,
                           const sim::SimulationHistory& history, const RunRenderOptions& options,
                           const std::filesystem::path& gif_path);

/// What `dplan simulate --render [--render-every N]` does for each finished scenario: writes
/// run_gif_file(run_dir, id) (DIR/render/<id>.gif) and, with ffmpeg, the .mp4 beside it, at
/// 512 x 512, ego view, subtitled with `label` (e.g. "pdm-closed, reactive").
RunRenderResult render_simulation(const scenario::Scenario& scenario,
                                  const sim::SimulationHistory& history,
                                  const std::filesystem::path& run_dir, int every = 1,
                                  const std::string& label = {});

}  // namespace dplan::viz
