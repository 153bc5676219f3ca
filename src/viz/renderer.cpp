#include "dplan/viz/renderer.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <unordered_map>
#include <unordered_set>

#include "dplan/core/atomic_file.hpp"
#include "dplan/core/error.hpp"
#include "viz/detail/canvas.hpp"

namespace dplan::viz {

namespace {

using detail::Align;
using detail::Canvas;
using geometry::Aabb;
using geometry::kPi;
using geometry::Vec2;

void extend(Aabb& b, const Vec2& p) {
  b.min.x = std::min(b.min.x, p.x);
  b.min.y = std::min(b.min.y, p.y);
  b.max.x = std::max(b.max.x, p.x);
  b.max.y = std::max(b.max.y, p.y);
}

Aabb empty_box() {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  return {{kInf, kInf}, {-kInf, -kInf}};
}

void extend(Aabb& b, const Aabb& o) {
  if (!o.valid()) return;
  extend(b, o.min);
  extend(b, o.max);
}

Aabb bounds_of(const std::vector<Vec2>& pts) {
  Aabb b = empty_box();
  for (const auto& p : pts) extend(b, p);
  return b;
}

bool overlaps(const Aabb& a, const Aabb& b) {
  return a.valid() && b.valid() && a.min.x <= b.max.x && b.min.x <= a.max.x && a.min.y <= b.max.y &&
         b.min.y <= a.max.y;
}

// Metres per scale bar: the largest 1, 2, 5 x 10^k not above `max_m`.
double nice_length(double max_m) {
  if (!(max_m > 0.0)) return 1.0;
  const double p = std::pow(10.0, std::floor(std::log10(max_m)));
  for (double f : {5.0, 2.0, 1.0}) {
    if (f * p <= max_m) return f * p;
  }
  return p;
}

std::string format_metres(double m) {
  return m >= 1.0 ? fmt::format("{:g} m", m) : fmt::format("{:g} cm", m * 100.0);
}

struct LegendEntry {
  std::string label;
  Rgb color;
  bool box = false;
};

class SceneDrawer {
 public:
  SceneDrawer(Canvas& c, const Scene& s, const RenderOptions& o)
      : c_(c), s_(s), o_(o), t_(view_transform(s, o)) {
    u_ = o.ui_scale > 0.0 ? o.ui_scale : std::min(o.width_px, o.height_px) / 800.0;
    visible_ = empty_box();
    for (Vec2 corner : {Vec2{0, 0}, Vec2{static_cast<double>(o.width_px), 0},
                        Vec2{0, static_cast<double>(o.height_px)},
                        Vec2{static_cast<double>(o.width_px), static_cast<double>(o.height_px)}})
      extend(visible_, t_.to_world(corner));
    for (const auto& l : s.lights) lights_[l.lane_connector_id] = l.state;
    route_.insert(s.route_lane_ids.begin(), s.route_lane_ids.end());
  }

  void draw() {
    c_.fill_rect(0, 0, o_.width_px, o_.height_px, colors::kBackground);
    if (s_.map != nullptr && !s_.map->empty()) draw_map();
    draw_goal();
    for (const auto& a : s_.agents) draw_agent(a);
    for (const auto& p : s_.overlay.candidates) path(p, colors::kCandidate, 1.6);
    path(s_.ground_truth, colors::kGroundTruth, 2.6);
    for (const auto& p : s_.overlay.predictions) {
      path(p, colors::kPrediction, 2.4);
      end_dot(p, colors::kPrediction, 2.6);
    }
    for (std::size_t k = 0; k < s_.extra_paths.size(); ++k)
      path(s_.extra_paths[k].path, series_color(k), 2.6);
    path(s_.ego_history, colors::kHistory, 3.2);
    path(s_.overlay.plan, colors::kPlan, 3.6);
    end_dot(s_.overlay.plan, colors::kPlan, 3.2);
    if (s_.ego) draw_box(*s_.ego, colors::kEgo, colors::kOutline, 1.4);
    if (o_.time_stamp) draw_time_stamp();
    if (o_.scale_bar) draw_scale_bar();
    if (o_.legend) draw_legend();
  }

 private:
  // Lines thin out with the picture, but not below half their width: thumbnails stay legible.
  double px(double line) const { return std::max(0.6, line * std::max(u_, 0.5)); }
  double font(double size) const { return std::max(8.0, size * u_); }

  std::vector<Vec2> to_px(const std::vector<Vec2>& world) const {
    std::vector<Vec2> out;
    out.reserve(world.size());
    for (const auto& p : world) out.push_back(t_.to_pixel(p));
    return out;
  }

  void polygon(const geometry::Polygon& poly, Rgb fill, bool seal = true) {
    if (poly.empty() || !overlaps(poly.bounds(), visible_)) return;
    cairo_t* cr = c_.cr();
    c_.polygon_path(to_px(poly.outer));
    for (const auto& h : poly.holes) c_.polygon_path(to_px(h));
    cairo_set_fill_rule(cr, CAIRO_FILL_RULE_EVEN_ODD);
    c_.set_color(fill);
    if (seal) {
      // Stroking in the fill colour closes the anti-aliasing seams between adjacent lanes.
      cairo_fill_preserve(cr);
      cairo_set_line_width(cr, 1.0);
      cairo_stroke(cr);
    } else {
      cairo_fill(cr);
    }
  }

  void line(const geometry::Polyline& l, Rgb color, double width,
            const std::vector<double>& dashes = {}) {
    if (l.size() < 2 || !overlaps(bounds_of(l.points()), visible_)) return;
    std::vector<double> d;
    d.reserve(dashes.size());
    for (double v : dashes) d.push_back(v * u_);
    c_.polyline(to_px(l.points()), color, px(width), d);
  }

  void path(const std::vector<Vec2>& p, Rgb color, double width) {
    if (p.size() < 2) return;
    c_.polyline(to_px(p), color, px(width));
  }

  void end_dot(const std::vector<Vec2>& p, Rgb color, double radius) {
    if (p.size() < 2) return;
    const Vec2 q = t_.to_pixel(p.back());
    c_.set_color(color);
    cairo_arc(c_.cr(), q.x, q.y, px(radius), 0, 2 * kPi);
    cairo_fill(c_.cr());
  }

  void zebra(const geometry::Polygon& poly) {
    if (poly.outer.size() < 3 || !overlaps(poly.bounds(), visible_)) return;
    // Stripes run across the crossing's long edge, 0.5 m wide every 1 m.
    Vec2 u{1, 0};
    double longest = 0;
    for (std::size_t i = 0; i < poly.outer.size(); ++i) {
      const Vec2 e = poly.outer[(i + 1) % poly.outer.size()] - poly.outer[i];
      if (e.norm() > longest) {
        longest = e.norm();
        u = e.normalized();
      }
    }
    const Vec2 n = u.left_normal();
    double s0 = std::numeric_limits<double>::infinity(), s1 = -s0, r0 = s0, r1 = -s0;
    for (const auto& p : poly.outer) {
      s0 = std::min(s0, p.dot(u));
      s1 = std::max(s1, p.dot(u));
      r0 = std::min(r0, p.dot(n));
      r1 = std::max(r1, p.dot(n));
    }
    cairo_t* cr = c_.cr();
    cairo_save(cr);
    c_.polygon_path(to_px(poly.outer));
    cairo_clip(cr);
    const double width_px = 0.5 * t_.px_per_m;
    for (double s = s0 + 0.25; s < s1; s += 1.0) {
      const Vec2 a = t_.to_pixel(u * s + n * r0);
      const Vec2 b = t_.to_pixel(u * s + n * r1);
      c_.line(a, b, colors::kCrosswalk, width_px);
    }
    cairo_restore(cr);
    c_.polyline(to_px(poly.outer), colors::kLaneLine, px(0.8));
  }

  void draw_map() {
    const scenario::MapData& d = s_.map->data();
    for (const auto& a : d.drivable_areas) polygon(a.polygon, colors::kDrivable);
    for (const auto& l : d.lanes) polygon(l.polygon, colors::kDrivable);
    for (const auto& l : d.lane_connectors) polygon(l.polygon, colors::kDrivable);
    for (const auto& x : d.intersections) polygon(x.polygon, colors::kIntersection);
    for (const auto& l : d.lanes)
      if (route_.count(l.id) > 0) polygon(l.polygon, colors::kRoute);
    for (const auto& l : d.lane_connectors)
      if (route_.count(l.id) > 0) polygon(l.polygon, colors::kRoute);
    for (const auto& cw : d.crosswalks) zebra(cw.polygon);
    for (const auto& l : d.lanes) {
      line(l.left_boundary, colors::kLaneLine, 1.0);
      line(l.right_boundary, colors::kLaneLine, 1.0);
    }
    for (const auto& r : d.road_lines) {
      using scenario::RoadLineType;
      switch (r.type) {
        case RoadLineType::kRoadEdge:
        case RoadLineType::kMedian:
          line(r.line, colors::kRoadEdge, 1.6);
          break;
        case RoadLineType::kSolidYellow:
        case RoadLineType::kDoubleYellow:
          line(r.line, colors::kPaintYellow, 1.4);
          break;
        case RoadLineType::kBrokenYellow:
          line(r.line, colors::kPaintYellow, 1.4, {8, 8});
          break;
        case RoadLineType::kSolidWhite:
          line(r.line, colors::kBackground, 1.6);
          break;
        case RoadLineType::kBrokenWhite:
          line(r.line, colors::kBackground, 1.6, {8, 8});
          break;
        case RoadLineType::kUnknown:
          line(r.line, colors::kLaneLine, 1.0);
          break;
      }
    }
    for (const auto& l : d.lanes) line(l.centerline, colors::kLaneLine, 0.9, {5, 5});
    for (const auto& l : d.lane_connectors) {
      const auto it = lights_.find(l.id);
      const auto state = it == lights_.end() ? scenario::TrafficLightState::kUnknown : it->second;
      if (state == scenario::TrafficLightState::kUnknown) {
        line(l.centerline, colors::kLaneLine, 0.9, {5, 5});
      } else {
        line(l.centerline, light_color(state), 2.2);
        seen_lights_.insert(state);
      }
    }
    for (const auto& sl : d.stop_lines) polygon(sl.polygon, colors::kStopLine, false);
  }

  void draw_goal() {
    if (!s_.goal) return;
    const Vec2 g = t_.to_pixel(s_.goal->position());
    const double r = std::max(px(5.0), 1.2 * t_.px_per_m);
    c_.set_color(colors::kGoal);
    cairo_set_line_width(c_.cr(), px(1.6));
    cairo_arc(c_.cr(), g.x, g.y, r, 0, 2 * kPi);
    cairo_stroke(c_.cr());
    c_.line({g.x - r, g.y}, {g.x + r, g.y}, colors::kGoal, px(1.2));
    c_.line({g.x, g.y - r}, {g.x, g.y + r}, colors::kGoal, px(1.2));
  }

  void draw_box(const geometry::OrientedBox& box, Rgb fill, Rgb mark, double outline) {
    geometry::OrientedBox b = box;
    // Keep tiny objects (pedestrians far out in a map view) visible.
    const double min_m = 3.0 / t_.px_per_m;
    b.length = std::max(b.length, min_m);
    b.width = std::max(b.width, min_m);
    const auto corners = b.corners();
    std::vector<Vec2> pts;
    pts.reserve(corners.size());
    for (const auto& p : corners) pts.push_back(t_.to_pixel(p));
    if (!overlaps(bounds_of({corners.begin(), corners.end()}), visible_)) return;
    c_.polygon_path(pts);
    c_.set_color(fill);
    cairo_fill_preserve(c_.cr());
    c_.set_color(colors::kOutline);
    cairo_set_line_width(c_.cr(), px(outline) * 0.7);
    cairo_stroke(c_.cr());
    // Heading mark: centre to the middle of the front edge.
    const Vec2 front =
        (corners[geometry::OrientedBox::kFrontLeft] + corners[geometry::OrientedBox::kFrontRight]) *
        0.5;
    c_.line(t_.to_pixel(b.center.position()), t_.to_pixel(front), mark, px(1.3));
  }

  void draw_agent(const SceneAgent& a) {
    draw_box(a.box, category_color(a.category), colors::kBackground, 1.0);
    seen_categories_.insert(static_cast<int>(category_color(a.category).r) << 16 |
                            category_color(a.category).g << 8 | category_color(a.category).b);
  }

  void panel(double x, double y, double w, double h) {
    c_.fill_rect(x, y, w, h, colors::kPanel);
    c_.stroke_rect(x, y, w, h, colors::kGrid, 1.0);
  }

  void draw_time_stamp() {
    const double f1 = font(15), f2 = font(12.5), pad = 8 * u_ + 2;
    const std::string l1 = s_.title.empty() ? "scene" : s_.title;
    const std::string l2 =
        fmt::format("t = {:.1f} s", s_.time_s) + (s_.subtitle.empty() ? "" : "   " + s_.subtitle);
    const double w = std::max(c_.text_width(l1, f1, true), c_.text_width(l2, f2)) + 2 * pad;
    const double h = f1 + f2 + 2.6 * pad;
    panel(pad, pad, w, h);
    c_.text(2 * pad, pad + pad + f1 * 0.85, l1, f1, colors::kText, Align::kLeft, true);
    c_.text(2 * pad, pad + 1.8 * pad + f1 + f2 * 0.8, l2, f2, colors::kTextMuted);
  }

  void draw_scale_bar() {
    const double m = nice_length(0.22 * o_.width_px / t_.px_per_m);
    const double len = m * t_.px_per_m;
    const double pad = 10 * u_ + 4;
    const double y = o_.height_px - pad - font(12) * 0.3;
    const double x0 = pad + 4 * u_;
    const double f = font(12);
    panel(x0 - 4 * u_ - 2, y - f - 10 * u_, len + 8 * u_ + 4, f + 14 * u_);
    c_.line({x0, y}, {x0 + len, y}, colors::kText, px(2.0));
    c_.line({x0, y - 4 * u_}, {x0, y + 1}, colors::kText, px(1.5));
    c_.line({x0 + len, y - 4 * u_}, {x0 + len, y + 1}, colors::kText, px(1.5));
    c_.text(x0 + 0.5 * len, y - 6 * u_, format_metres(m), f, colors::kText, Align::kCenter);
  }

  void draw_legend() {
    std::vector<LegendEntry> e;
    if (s_.ego) e.push_back({"ego", colors::kEgo, true});
    auto has_cat = [&](Rgb c) { return seen_categories_.count(c.r << 16 | c.g << 8 | c.b) > 0; };
    if (has_cat(colors::kVehicle)) e.push_back({"vehicle", colors::kVehicle, true});
    if (has_cat(colors::kPedestrian)) e.push_back({"pedestrian", colors::kPedestrian, true});
    if (has_cat(colors::kBicycle)) e.push_back({"bicycle", colors::kBicycle, true});
    if (has_cat(colors::kStaticObject)) e.push_back({"static object", colors::kStaticObject, true});
    if (s_.ego_history.size() >= 2) e.push_back({"history", colors::kHistory});
    if (s_.overlay.plan.size() >= 2) e.push_back({"plan", colors::kPlan});
    if (!s_.overlay.predictions.empty()) e.push_back({"predictions", colors::kPrediction});
    if (s_.ground_truth.size() >= 2) e.push_back({"ground truth", colors::kGroundTruth});
    if (!s_.overlay.candidates.empty())
      e.push_back({fmt::format("{} samples", s_.overlay.candidates.size()), colors::kCandidate});
    for (std::size_t k = 0; k < s_.extra_paths.size(); ++k)
      e.push_back({s_.extra_paths[k].label, series_color(k)});
    for (auto st : {scenario::TrafficLightState::kGreen, scenario::TrafficLightState::kYellow,
                    scenario::TrafficLightState::kRed}) {
      if (seen_lights_.count(st) > 0)
        e.push_back({std::string("light ") + scenario::to_string(st), light_color(st)});
    }
    if (e.empty()) return;
    const double f = font(12.5), row = f * 1.55, pad = 8 * u_ + 2, sw = 22 * u_ + 4;
    double tw = 0;
    for (const auto& x : e) tw = std::max(tw, c_.text_width(x.label, f));
    const double w = sw + tw + 3 * pad, h = row * static_cast<double>(e.size()) + 1.2 * pad;
    const double x0 = o_.width_px - w - pad, y0 = pad;
    panel(x0, y0, w, h);
    for (std::size_t i = 0; i < e.size(); ++i) {
      const double yc = y0 + 0.6 * pad + row * (static_cast<double>(i) + 0.5);
      const double xs = x0 + pad;
      if (e[i].box) {
        c_.fill_rect(xs + 0.15 * sw, yc - 0.3 * f, 0.7 * sw, 0.6 * f, e[i].color);
        c_.stroke_rect(xs + 0.15 * sw, yc - 0.3 * f, 0.7 * sw, 0.6 * f, colors::kOutline, 0.8);
      } else {
        c_.line({xs, yc}, {xs + sw, yc}, e[i].color, px(3.2));
      }
      c_.text(xs + sw + pad, yc + 0.35 * f, e[i].label, f, colors::kText);
    }
  }

  Canvas& c_;
  const Scene& s_;
  const RenderOptions& o_;
  ViewTransform t_;
  double u_ = 1.0;
  Aabb visible_;
  std::unordered_map<scenario::ElementId, scenario::TrafficLightState> lights_;
  std::unordered_set<scenario::ElementId> route_;
  std::unordered_set<int> seen_categories_;
  std::unordered_set<scenario::TrafficLightState> seen_lights_;
};

void draw_scene(Canvas& c, const Scene& s, const RenderOptions& o) {
  o.validate();
  SceneDrawer(c, s, o).draw();
}

}  // namespace

const char* to_string(ViewMode m) { return m == ViewMode::kEgo ? "ego" : "map"; }

ViewMode parse_view_mode(const std::string& name) {
  if (name == "ego") return ViewMode::kEgo;
  if (name == "map") return ViewMode::kMap;
  throw ConfigError("command line", "--view", "'" + name + "' is not one of ego, map");
}

void RenderOptions::validate() const {
  if (width_px < 16 || height_px < 16 || width_px > 16384 || height_px > 16384)
    throw Error("RenderOptions: width_px and height_px must be within 16..16384");
  if (!(ego_view_radius_m > 0.0) || !(map_max_extent_m > 0.0) || !(map_margin_m >= 0.0))
    throw Error("RenderOptions: view sizes must be positive");
  if (!(ui_scale >= 0.0)) throw Error("RenderOptions: ui_scale must be >= 0");
}

ImageFormat image_format_for(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char ch) { return static_cast<char>(std::tolower(ch)); });
  if (ext == ".png") return ImageFormat::kPng;
  if (ext == ".svg") return ImageFormat::kSvg;
  if (ext == ".pdf") return ImageFormat::kPdf;
  throw ConfigError(path.string(), "", "unknown image type '" + ext + "' (use .png, .svg or .pdf)");
}

Vec2 ViewTransform::to_pixel(const Vec2& world) const {
  const Vec2 r = (world - center).rotated(0.5 * kPi - rotation);
  return {0.5 * width_px + r.x * px_per_m, 0.5 * height_px - r.y * px_per_m};
}

Vec2 ViewTransform::to_world(const Vec2& pixel) const {
  const Vec2 r{(pixel.x - 0.5 * width_px) / px_per_m, -(pixel.y - 0.5 * height_px) / px_per_m};
  return center + r.rotated(rotation - 0.5 * kPi);
}

ViewTransform view_transform(const Scene& s, const RenderOptions& o) {
  ViewTransform t;
  t.width_px = o.width_px;
  t.height_px = o.height_px;
  t.rotation = 0.5 * kPi;
  // What the picture is about: the ego and its lines.
  Aabb focus = empty_box();
  if (s.ego) {
    for (const auto& p : s.ego->corners()) extend(focus, p);
  }
  for (const auto* p : {&s.ego_history, &s.ground_truth, &s.overlay.plan})
    extend(focus, bounds_of(*p));
  for (const auto& p : s.overlay.candidates) extend(focus, bounds_of(p));
  for (const auto& p : s.extra_paths) extend(focus, bounds_of(p.path));
  if (!focus.valid()) {
    for (const auto& a : s.agents) extend(focus, a.box.center.position());
  }
  Aabb map = empty_box();
  if (s.map != nullptr) {
    const auto& d = s.map->data();
    for (const auto& l : d.lanes) extend(map, l.polygon.bounds());
    for (const auto& l : d.lane_connectors) extend(map, l.polygon.bounds());
    for (const auto& a : d.drivable_areas) extend(map, a.polygon.bounds());
  }
  const double shorter = std::min(o.width_px, o.height_px);
  if (o.view == ViewMode::kEgo) {
    if (s.ego) {
      t.center = s.ego->center.position();
      if (o.ego_heading_up) t.rotation = s.ego->center.heading;
    } else if (focus.valid()) {
      t.center = (focus.min + focus.max) * 0.5;
    } else if (map.valid()) {
      t.center = (map.min + map.max) * 0.5;
    }
    t.px_per_m = 0.5 * shorter / o.ego_view_radius_m;
    return t;
  }
  Aabb content = map.valid() ? map : focus;
  if (!content.valid()) content = {{-50, -50}, {50, 50}};
  if (focus.valid()) {
    const Vec2 c = (focus.min + focus.max) * 0.5;
    const double h = 0.5 * o.map_max_extent_m;
    content.min.x = std::max(content.min.x, c.x - h);
    content.min.y = std::max(content.min.y, c.y - h);
    content.max.x = std::min(content.max.x, c.x + h);
    content.max.y = std::min(content.max.y, c.y + h);
    extend(content, focus);
  }
  content.min -= Vec2{o.map_margin_m, o.map_margin_m};
  content.max += Vec2{o.map_margin_m, o.map_margin_m};
  const double dx = std::max(1.0, content.max.x - content.min.x);
  const double dy = std::max(1.0, content.max.y - content.min.y);
  t.center = (content.min + content.max) * 0.5;
  t.px_per_m = std::min(o.width_px / dx, o.height_px / dy);
  return t;
}

Image render_image(const Scene& scene, const RenderOptions& options) {
  Canvas c(ImageFormat::kPng, options.width_px, options.height_px);
  draw_scene(c, scene, options);
  return c.image();
}

std::string render_bytes(const Scene& scene, const RenderOptions& options, ImageFormat format) {
  Canvas c(format, options.width_px, options.height_px);
  draw_scene(c, scene, options);
  return c.finish();
}

void render_file(const Scene& scene, const RenderOptions& options,
                 const std::filesystem::path& path) {
  const ImageFormat f = image_format_for(path);
  if (path.has_parent_path()) std::filesystem::create_directories(path.parent_path());
  write_file_atomic(path, render_bytes(scene, options, f));
}

std::string encode_png(const Image& image) {
  Canvas c(ImageFormat::kPng, image.width, image.height);
  cairo_surface_t* s = cairo_get_target(c.cr());
  cairo_surface_flush(s);
  unsigned char* data = cairo_image_surface_get_data(s);
  const int stride = cairo_image_surface_get_stride(s);
  for (int y = 0; y < image.height; ++y) {
    auto* row = reinterpret_cast<std::uint32_t*>(data + static_cast<std::ptrdiff_t>(y) * stride);
    for (int x = 0; x < image.width; ++x) {
      const Rgb p = image.at(x, y);
      row[x] = static_cast<std::uint32_t>(p.r) << 16 | static_cast<std::uint32_t>(p.g) << 8 | p.b;
    }
  }
  cairo_surface_mark_dirty(s);
  return c.finish();
}

Image read_png(const std::filesystem::path& path) {
  cairo_surface_t* s = cairo_image_surface_create_from_png(path.c_str());
  if (cairo_surface_status(s) != CAIRO_STATUS_SUCCESS) {
    const std::string why = cairo_status_to_string(cairo_surface_status(s));
    cairo_surface_destroy(s);
    throw DataError(path.string(), "", "not a readable PNG: " + why);
  }
  cairo_surface_flush(s);
  Image img;
  img.width = cairo_image_surface_get_width(s);
  img.height = cairo_image_surface_get_height(s);
  img.rgb.resize(3 * static_cast<std::size_t>(img.width) * img.height);
  const cairo_format_t format = cairo_image_surface_get_format(s);
  const unsigned char* data = cairo_image_surface_get_data(s);
  const int stride = cairo_image_surface_get_stride(s);
  for (int y = 0; y < img.height; ++y) {
    const auto* row =
        reinterpret_cast<const std::uint32_t*>(data + static_cast<std::ptrdiff_t>(y) * stride);
    for (int x = 0; x < img.width; ++x) {
      const std::uint32_t p = row[x];
      // ARGB32 is premultiplied: over white, c' = c + (255 - a).
      const int a = format == CAIRO_FORMAT_ARGB32 ? static_cast<int>(p >> 24) : 255;
      std::uint8_t* o = img.rgb.data() + 3 * (static_cast<std::size_t>(y) * img.width + x);
      o[0] = static_cast<std::uint8_t>(std::min(255, static_cast<int>((p >> 16) & 0xFF) + 255 - a));
      o[1] = static_cast<std::uint8_t>(std::min(255, static_cast<int>((p >> 8) & 0xFF) + 255 - a));
      o[2] = static_cast<std::uint8_t>(std::min(255, static_cast<int>(p & 0xFF) + 255 - a));
    }
  }
  cairo_surface_destroy(s);
  return img;
}

}  // namespace dplan::viz
