#include "dplan/viz/animation.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <gif_lib.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <unordered_map>

#include "dplan/core/atomic_file.hpp"
#include "dplan/core/error.hpp"
#include "dplan/viz/run_dir.hpp"

namespace dplan::viz {

namespace fs = std::filesystem;

namespace {

std::uint32_t key(Rgb c) { return static_cast<std::uint32_t>(c.r) << 16 | c.g << 8 | c.b; }

// Perceptually weighted squared distance (the "redmean"-free 2-4-3 weights).
int distance2(Rgb a, Rgb b) {
  const int dr = a.r - b.r, dg = a.g - b.g, db = a.b - b.b;
  return 2 * dr * dr + 4 * dg * dg + 3 * db * db;
}

std::uint8_t nearest_index(Rgb c) {
  const auto& pal = gif_palette();
  int best = 0;
  int best_d = distance2(c, pal[0]);
  for (std::size_t i = 1; i < pal.size(); ++i) {
    const int d = distance2(c, pal[i]);
    if (d < best_d) {
      best_d = d;
      best = static_cast<int>(i);
    }
  }
  return static_cast<std::uint8_t>(best);
}

const std::unordered_map<std::uint32_t, std::uint8_t>& exact_indices() {
  static const auto m = [] {
    std::unordered_map<std::uint32_t, std::uint8_t> out;
    const auto& pal = gif_palette();
    for (std::size_t i = 0; i < pal.size(); ++i)
      out.emplace(key(pal[i]), static_cast<std::uint8_t>(i));
    return out;
  }();
  return m;
}

int append_output(GifFileType* gif, const GifByteType* data, int n) {
  static_cast<std::string*>(gif->UserData)->append(reinterpret_cast<const char*>(data), n);
  return n;
}

}  // namespace

const std::vector<Rgb>& gif_palette() {
  static const std::vector<Rgb> pal = [] {
    std::vector<Rgb> p;
    auto add = [&p](Rgb c) {
      for (const Rgb& q : p)
        if (q == c) return;
      if (p.size() < 256) p.push_back(c);
    };
    for (const Rgb& c : named_colors()) add(c);
    for (int r = 0; r < 6; ++r)
      for (int g = 0; g < 6; ++g)
        for (int b = 0; b < 6; ++b)
          add({static_cast<std::uint8_t>(51 * r), static_cast<std::uint8_t>(51 * g),
               static_cast<std::uint8_t>(51 * b)});
    for (int k = 1; p.size() < 256 && k < 64; ++k) {
      const auto v = static_cast<std::uint8_t>(4 * k + 2);
      add({v, v, v});
    }
    while (p.size() < 256) p.push_back(colors::kBackground);
    return p;
  }();
  return pal;
}

std::uint8_t gif_palette_index(Rgb c) {
  const auto& exact = exact_indices();
  const auto it = exact.find(key(c));
  return it != exact.end() ? it->second : nearest_index(c);
}

// ---- GIF ----------------------------------------------------------------------------------------

struct GifWriter::Impl {
  fs::path path;
  int width = 0;
  int height = 0;
  int delay_cs = 10;
  std::string bytes;
  GifFileType* gif = nullptr;
  // Palette index per 6-bit-per-channel colour, filled on demand (-1: not yet).
  std::vector<std::int16_t> lut = std::vector<std::int16_t>(1 << 18, -1);
  std::vector<GifByteType> row;

  std::uint8_t index(Rgb c) {
    const auto& exact = exact_indices();
    const auto it = exact.find(key(c));
    if (it != exact.end()) return it->second;
    const std::size_t k = static_cast<std::size_t>(c.r >> 2) << 12 |
                          static_cast<std::size_t>(c.g >> 2) << 6 | (c.b >> 2);
    if (lut[k] < 0) {
      lut[k] = nearest_index({static_cast<std::uint8_t>((c.r & 0xFC) | 2),
                              static_cast<std::uint8_t>((c.g & 0xFC) | 2),
                              static_cast<std::uint8_t>((c.b & 0xFC) | 2)});
    }
    return static_cast<std::uint8_t>(lut[k]);
  }

  void check(int rc, const char* what) const {
    if (rc != GIF_OK)
      throw Error(fmt::format("{}: GIF {}: {}", path.string(), what,
                              GifErrorString(gif != nullptr ? gif->Error : 0)));
  }
};

GifWriter::GifWriter(fs::path path, int width, int height, int delay_cs)
    : impl_(std::make_unique<Impl>()) {
  if (width <= 0 || height <= 0 || width > 65535 || height > 65535)
    throw Error("GifWriter: size must be within 1..65535");
  impl_->path = std::move(path);
  impl_->width = width;
  impl_->height = height;
  impl_->delay_cs = std::max(2, delay_cs);
  impl_->row.resize(static_cast<std::size_t>(width));
  int err = 0;
  impl_->gif = EGifOpen(&impl_->bytes, append_output, &err);
  if (impl_->gif == nullptr) throw Error("GifWriter: " + std::string(GifErrorString(err)));
  EGifSetGifVersion(impl_->gif, true);
  const auto& pal = gif_palette();
  ColorMapObject* map = GifMakeMapObject(256, nullptr);
  for (int i = 0; i < 256; ++i) map->Colors[i] = {pal[i].r, pal[i].g, pal[i].b};
  const int rc = EGifPutScreenDesc(impl_->gif, width, height, 8, 0, map);
  GifFreeMapObject(map);
  impl_->check(rc, "screen descriptor");
  // Loop forever (the NETSCAPE2.0 application extension).
  impl_->check(EGifPutExtensionLeader(impl_->gif, APPLICATION_EXT_FUNC_CODE), "loop extension");
  impl_->check(EGifPutExtensionBlock(impl_->gif, 11, "NETSCAPE2.0"), "loop extension");
  const unsigned char loop[3] = {1, 0, 0};
  impl_->check(EGifPutExtensionBlock(impl_->gif, 3, loop), "loop extension");
  impl_->check(EGifPutExtensionTrailer(impl_->gif), "loop extension");
}

GifWriter::~GifWriter() {
  if (impl_ && impl_->gif != nullptr) {
    int err = 0;
    EGifCloseFile(impl_->gif, &err);
  }
}

void GifWriter::add(const Image& frame) {
  Impl& m = *impl_;
  if (m.gif == nullptr) throw Error("GifWriter::add after finish()");
  if (frame.width != m.width || frame.height != m.height)
    throw Error(fmt::format("GifWriter: frame is {}x{}, the animation {}x{}", frame.width,
                            frame.height, m.width, m.height));
  GraphicsControlBlock gcb;
  gcb.DisposalMode = DISPOSAL_UNSPECIFIED;
  gcb.UserInputFlag = false;
  gcb.DelayTime = m.delay_cs;
  gcb.TransparentColor = NO_TRANSPARENT_COLOR;
  GifByteType ext[4];
  EGifGCBToExtension(&gcb, ext);
  m.check(EGifPutExtension(m.gif, GRAPHICS_EXT_FUNC_CODE, 4, ext), "graphics control");
  m.check(EGifPutImageDesc(m.gif, 0, 0, m.width, m.height, false, nullptr), "image descriptor");
  for (int y = 0; y < m.height; ++y) {
    for (int x = 0; x < m.width; ++x) m.row[x] = m.index(frame.at(x, y));
    m.check(EGifPutLine(m.gif, m.row.data(), m.width), "image data");
  }
  ++frames_;
}

void GifWriter::finish() {
  Impl& m = *impl_;
  if (m.gif == nullptr) return;
  int err = 0;
  const int rc = EGifCloseFile(m.gif, &err);
  m.gif = nullptr;
  if (rc != GIF_OK) throw Error(m.path.string() + ": GIF: " + GifErrorString(err));
  if (m.path.has_parent_path()) fs::create_directories(m.path.parent_path());
  write_file_atomic(m.path, m.bytes);
  m.bytes.clear();
}

// ---- MP4 (ffmpeg) -------------------------------------------------------------------------------

std::optional<fs::path> find_ffmpeg() {
  const char* path = std::getenv("PATH");
  if (path == nullptr) return std::nullopt;
  std::stringstream ss(path);
  std::string dir;
  while (std::getline(ss, dir, ':')) {
    if (dir.empty()) continue;
    const fs::path p = fs::path(dir) / "ffmpeg";
    if (::access(p.c_str(), X_OK) == 0) return p;
  }
  return std::nullopt;
}

struct Mp4Writer::Impl {
  fs::path path;
  fs::path tmp;
  fs::path log;
  int width = 0;
  int height = 0;
  pid_t pid = -1;
  int fd = -1;
  bool broken = false;

  // Writes everything, or marks the pipe broken (ffmpeg exited) without dying of SIGPIPE.
  void write_all(const std::uint8_t* data, std::size_t n) {
    sigset_t pipe_set, old;
    sigemptyset(&pipe_set);
    sigaddset(&pipe_set, SIGPIPE);
    pthread_sigmask(SIG_BLOCK, &pipe_set, &old);
    while (n > 0 && !broken) {
      const ssize_t w = ::write(fd, data, n);
      if (w < 0) {
        if (errno == EINTR) continue;
        broken = true;
        if (errno == EPIPE) {
          const timespec zero{0, 0};
          sigtimedwait(&pipe_set, nullptr, &zero);
        }
        break;
      }
      data += w;
      n -= static_cast<std::size_t>(w);
    }
    pthread_sigmask(SIG_SETMASK, &old, nullptr);
  }

  int wait() {
    if (fd >= 0) ::close(fd);
    fd = -1;
    int status = 0;
    if (pid > 0) {
      while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
      }
    }
    pid = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128;
  }

  std::string log_text() const {
    std::ifstream in(log);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }
};

Mp4Writer::Mp4Writer(fs::path path, int width, int height, double fps)
    : impl_(std::make_unique<Impl>()) {
  const auto ffmpeg = find_ffmpeg();
  if (!ffmpeg) throw Error("ffmpeg is not on PATH");
  if (!(fps > 0.0)) throw Error("Mp4Writer: fps must be positive");
  Impl& m = *impl_;
  m.path = std::move(path);
  m.width = width;
  m.height = height;
  if (m.path.has_parent_path()) fs::create_directories(m.path.parent_path());
  const std::string stem = m.path.string() + fmt::format(".tmp-{}", ::getpid());
  m.tmp = stem + ".mp4";
  m.log = stem + ".log";
  const std::vector<std::string> args = {ffmpeg->string(),
                                         "-hide_banner",
                                         "-loglevel",
                                         "error",
                                         "-nostdin",
                                         "-y",
                                         "-f",
                                         "rawvideo",
                                         "-pix_fmt",
                                         "rgb24",
                                         "-s",
                                         fmt::format("{}x{}", width, height),
                                         "-r",
                                         fmt::format("{:g}", fps),
                                         "-i",
                                         "pipe:0",
                                         "-vf",
                                         "pad=ceil(iw/2)*2:ceil(ih/2)*2",
                                         "-c:v",
                                         "libx264",
                                         "-preset",
                                         "veryfast",
                                         "-crf",
                                         "23",
                                         "-pix_fmt",
                                         "yuv420p",
                                         "-movflags",
                                         "+faststart",
                                         "-f",
                                         "mp4",
                                         m.tmp.string()};
  std::vector<char*> argv;
  argv.reserve(args.size() + 1);
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) throw Error("Mp4Writer: pipe: " + std::string(strerror(errno)));
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, fds[0], 0);
  posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 2, m.log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  const int rc = posix_spawn(&m.pid, argv[0], &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  ::close(fds[0]);
  if (rc != 0) {
    ::close(fds[1]);
    m.pid = -1;
    throw Error("Mp4Writer: cannot start ffmpeg: " + std::string(strerror(rc)));
  }
  m.fd = fds[1];
}

Mp4Writer::~Mp4Writer() {
  if (!impl_) return;
  if (impl_->pid > 0) impl_->wait();
  std::error_code ec;
  fs::remove(impl_->tmp, ec);
  fs::remove(impl_->log, ec);
}

void Mp4Writer::add(const Image& frame) {
  Impl& m = *impl_;
  if (m.fd < 0) throw Error("Mp4Writer::add after finish()");
  if (frame.width != m.width || frame.height != m.height)
    throw Error("Mp4Writer: frame size differs from the video's");
  m.write_all(frame.rgb.data(), frame.rgb.size());
}

void Mp4Writer::finish() {
  Impl& m = *impl_;
  if (m.pid < 0) return;
  const int code = m.wait();
  if (code != 0 || m.broken) {
    std::string log = m.log_text();
    while (!log.empty() && (log.back() == '\n' || log.back() == '\r')) log.pop_back();
    throw Error(fmt::format("{}: ffmpeg failed (exit {}){}", m.path.string(), code,
                            log.empty() ? "" : ": " + log));
  }
  fs::rename(m.tmp, m.path);
}

// ---- runs ---------------------------------------------------------------------------------------

void RunRenderOptions::validate() const {
  render.validate();
  scene.validate();
  if (every < 1) throw ConfigError("command line", "--render-every", "must be >= 1");
}

RunRenderResult render_run(const scenario::Scenario& sc, const sim::SimulationHistory& h,
                           const RunRenderOptions& o, const fs::path& gif_path) {
  o.validate();
  if (h.ego.empty()) throw Error("render_run: the history of '" + sc.id + "' is empty");
  RunRenderResult result;
  std::vector<std::size_t> iterations;
  for (std::size_t i = 0; i < h.ego.size(); i += static_cast<std::size_t>(o.every))
    iterations.push_back(i);
  if (iterations.back() != h.ego.size() - 1) iterations.push_back(h.ego.size() - 1);
  const double frame_s = o.every * (sc.dt_s > 0 ? sc.dt_s : 0.1);
  std::unique_ptr<GifWriter> gif;
  std::unique_ptr<Mp4Writer> mp4;
  fs::path mp4_path = gif_path;
  mp4_path.replace_extension(".mp4");
  if (o.gif)
    gif = std::make_unique<GifWriter>(gif_path, o.render.width_px, o.render.height_px,
                                      static_cast<int>(std::lround(100.0 * frame_s)));
  if (o.mp4) {
    if (find_ffmpeg()) {
      mp4 = std::make_unique<Mp4Writer>(mp4_path, o.render.width_px, o.render.height_px,
                                        1.0 / frame_s);
    } else {
      result.note = "ffmpeg not found on PATH: no MP4";
    }
  }
  for (std::size_t i : iterations) {
    Scene s = scene_at_iteration(sc, h, i, o.scene);
    if (!o.subtitle.empty()) s.subtitle = fmt::format("{}, iteration {}", o.subtitle, i);
    const Image img = render_image(s, o.render);
    if (gif) gif->add(img);
    if (mp4) mp4->add(img);
    ++result.frames;
  }
  if (gif) {
    gif->finish();
    result.gif = gif_path;
  }
  if (mp4) {
    try {
      mp4->finish();
      result.mp4 = mp4_path;
    } catch (const Error& e) {
      result.note = e.what();
    }
  }
  return result;
}

RunRenderResult render_simulation(const scenario::Scenario& sc, const sim::SimulationHistory& h,
                                  const fs::path& run_dir, int every, const std::string& label) {
  RunRenderOptions o;
  o.every = every;
  o.subtitle = label;
  return render_run(sc, h, o, run_gif_file(run_dir, sc.id));
}

}  // namespace dplan::viz
