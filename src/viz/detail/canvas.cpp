#include "viz/detail/canvas.hpp"

#include <cairo-pdf.h>
#include <cairo-svg.h>

#include <cstddef>
#include <cstring>

#include "dplan/core/error.hpp"

namespace dplan::viz::detail {

namespace {

cairo_status_t append_bytes(void* closure, const unsigned char* data, unsigned int length) {
  static_cast<std::string*>(closure)->append(reinterpret_cast<const char*>(data), length);
  return CAIRO_STATUS_SUCCESS;
}

void check(cairo_status_t st, const char* what) {
  if (st != CAIRO_STATUS_SUCCESS)
    throw Error(std::string("cairo: ") + what + ": " + cairo_status_to_string(st));
}

constexpr const char* kFont = "DejaVu Sans";

}  // namespace

Canvas::Canvas(ImageFormat format, int width, int height)
    : format_(format), width_(width), height_(height) {
  if (width <= 0 || height <= 0 || width > 16384 || height > 16384)
    throw Error("Canvas: size must be within 1..16384 pixels");
  switch (format) {
    case ImageFormat::kPng:
      surface_ = cairo_image_surface_create(CAIRO_FORMAT_RGB24, width, height);
      break;
    case ImageFormat::kSvg:
      surface_ = cairo_svg_surface_create_for_stream(append_bytes, &bytes_, width, height);
      break;
    case ImageFormat::kPdf:
      surface_ = cairo_pdf_surface_create_for_stream(append_bytes, &bytes_, width, height);
      break;
  }
  check(cairo_surface_status(surface_), "creating the surface");
  cr_ = cairo_create(surface_);
  check(cairo_status(cr_), "creating the context");
  cairo_set_line_join(cr_, CAIRO_LINE_JOIN_ROUND);
  cairo_set_line_cap(cr_, CAIRO_LINE_CAP_ROUND);
}

Canvas::~Canvas() {
  if (cr_ != nullptr) cairo_destroy(cr_);
  if (surface_ != nullptr) cairo_surface_destroy(surface_);
}

void Canvas::set_color(Rgb c, double alpha) {
  if (alpha >= 1.0) {
    cairo_set_source_rgb(cr_, c.r / 255.0, c.g / 255.0, c.b / 255.0);
  } else {
    cairo_set_source_rgba(cr_, c.r / 255.0, c.g / 255.0, c.b / 255.0, alpha);
  }
}

void Canvas::fill_rect(double x, double y, double w, double h, Rgb c) {
  set_color(c);
  cairo_rectangle(cr_, x, y, w, h);
  cairo_fill(cr_);
}

void Canvas::stroke_rect(double x, double y, double w, double h, Rgb c, double line_px) {
  set_color(c);
  cairo_set_line_width(cr_, line_px);
  cairo_rectangle(cr_, x, y, w, h);
  cairo_stroke(cr_);
}

void Canvas::line(geometry::Vec2 a, geometry::Vec2 b, Rgb c, double line_px) {
  set_color(c);
  cairo_set_line_width(cr_, line_px);
  cairo_move_to(cr_, a.x, a.y);
  cairo_line_to(cr_, b.x, b.y);
  cairo_stroke(cr_);
}

void Canvas::polyline(const std::vector<geometry::Vec2>& pts, Rgb c, double line_px,
                      const std::vector<double>& dashes) {
  if (pts.size() < 2) return;
  set_color(c);
  cairo_set_line_width(cr_, line_px);
  if (!dashes.empty()) cairo_set_dash(cr_, dashes.data(), static_cast<int>(dashes.size()), 0.0);
  cairo_move_to(cr_, pts[0].x, pts[0].y);
  for (std::size_t i = 1; i < pts.size(); ++i) cairo_line_to(cr_, pts[i].x, pts[i].y);
  cairo_stroke(cr_);
  if (!dashes.empty()) cairo_set_dash(cr_, nullptr, 0, 0.0);
}

void Canvas::polygon_path(const std::vector<geometry::Vec2>& pts) {
  if (pts.empty()) return;
  cairo_move_to(cr_, pts[0].x, pts[0].y);
  for (std::size_t i = 1; i < pts.size(); ++i) cairo_line_to(cr_, pts[i].x, pts[i].y);
  cairo_close_path(cr_);
}

double Canvas::text_width(const std::string& s, double size_px, bool bold) {
  cairo_select_font_face(cr_, kFont, CAIRO_FONT_SLANT_NORMAL,
                         bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr_, size_px);
  cairo_text_extents_t ext;
  cairo_text_extents(cr_, s.c_str(), &ext);
  return ext.x_advance;
}

double Canvas::text(double x, double y, const std::string& s, double size_px, Rgb c, Align align,
                    bool bold) {
  const double w = text_width(s, size_px, bold);
  double x0 = x;
  if (align == Align::kCenter) x0 = x - 0.5 * w;
  if (align == Align::kRight) x0 = x - w;
  set_color(c);
  cairo_move_to(cr_, x0, y);
  cairo_show_text(cr_, s.c_str());
  cairo_new_path(cr_);
  return w;
}

void Canvas::vertical_text(double x, double y, const std::string& s, double size_px, Rgb c) {
  cairo_save(cr_);
  cairo_translate(cr_, x, y);
  cairo_rotate(cr_, -1.5707963267948966);
  text(0.0, 0.0, s, size_px, c, Align::kCenter);
  cairo_restore(cr_);
}

std::string Canvas::finish() {
  cairo_surface_flush(surface_);
  if (format_ == ImageFormat::kPng) {
    check(cairo_surface_write_to_png_stream(surface_, append_bytes, &bytes_), "writing PNG");
  } else {
    cairo_surface_finish(surface_);
    check(cairo_surface_status(surface_), "finishing the surface");
  }
  return std::move(bytes_);
}

Image Canvas::image() {
  if (format_ != ImageFormat::kPng) throw Error("Canvas::image: not an image surface");
  cairo_surface_flush(surface_);
  Image img;
  img.width = width_;
  img.height = height_;
  img.rgb.resize(3 * static_cast<std::size_t>(width_) * height_);
  const unsigned char* data = cairo_image_surface_get_data(surface_);
  const int stride = cairo_image_surface_get_stride(surface_);
  for (int y = 0; y < height_; ++y) {
    const unsigned char* row = data + static_cast<std::ptrdiff_t>(y) * stride;
    std::uint8_t* out = img.rgb.data() + 3 * static_cast<std::size_t>(y) * width_;
    for (int x = 0; x < width_; ++x) {
      std::uint32_t px = 0;
      std::memcpy(&px, row + 4 * static_cast<std::ptrdiff_t>(x), 4);  // native-endian 0x00RRGGBB
      out[3 * static_cast<std::ptrdiff_t>(x)] = static_cast<std::uint8_t>((px >> 16) & 0xFF);
      out[3 * x + 1] = static_cast<std::uint8_t>((px >> 8) & 0xFF);
      out[3 * x + 2] = static_cast<std::uint8_t>(px & 0xFF);
    }
  }
  return img;
}

}  // namespace dplan::viz::detail
