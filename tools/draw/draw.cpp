#include "draw.h"

#include <cairo.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <memory>
#include <numbers>
#include <stdexcept>

#if defined(__SANITIZE_ADDRESS__)
// Fontconfig (under cairo's toy text API) keeps its parsed configuration until the process ends,
// and LeakSanitizer reports that as a leak. The sanitizer runtime reads this hook at start-up.
extern "C" const char* __lsan_default_suppressions() {
  return "leak:libfontconfig.so\n";
}
#endif

namespace anymorph::draw {

namespace {

constexpr const char* kFont = "DejaVu Sans";

struct SurfaceDeleter {
  void operator()(cairo_surface_t* s) const { cairo_surface_destroy(s); }
};
struct ContextDeleter {
  void operator()(cairo_t* c) const { cairo_destroy(c); }
};

// One RGB image and its drawing context, white background.
class Canvas {
 public:
  Canvas(int w, int h) : w_(w), h_(h) {
    if (w < 16 || h < 16 || w > 20000 || h > 20000)
      throw std::invalid_argument("picture size " + std::to_string(w) + "x" + std::to_string(h) +
                                  " is out of range (16 to 20000 pixels a side)");
    surf_.reset(cairo_image_surface_create(CAIRO_FORMAT_RGB24, w, h));
    cr_.reset(cairo_create(surf_.get()));
    if (cairo_status(cr_.get()) != CAIRO_STATUS_SUCCESS)
      throw std::runtime_error("cairo: cannot create a " + std::to_string(w) + "x" +
                               std::to_string(h) + " image");
    cairo_set_source_rgb(cr_.get(), 1, 1, 1);
    cairo_paint(cr_.get());
  }
  cairo_t* cr() const { return cr_.get(); }
  int width() const { return w_; }
  int height() const { return h_; }
  // Pixel (x, y) as cairo stores RGB24: one native-endian 32-bit word, 0x00RRGGBB.
  uint32_t pixel(int x, int y) const {
    const unsigned char* row =
        cairo_image_surface_get_data(surf_.get()) + y * cairo_image_surface_get_stride(surf_.get());
    return reinterpret_cast<const uint32_t*>(row)[x];
  }
  void flush() const { cairo_surface_flush(surf_.get()); }
  void save(const std::string& path) const {
    cairo_surface_flush(surf_.get());
    const cairo_status_t st = cairo_surface_write_to_png(surf_.get(), path.c_str());
    if (st != CAIRO_STATUS_SUCCESS)
      throw std::runtime_error("cannot write " + path + ": " + cairo_status_to_string(st));
  }

 private:
  int w_, h_;
  std::unique_ptr<cairo_surface_t, SurfaceDeleter> surf_;
  std::unique_ptr<cairo_t, ContextDeleter> cr_;
};

// Solid for the first ten series, then dashed, then dotted: colours repeat after ten.
void set_dash(cairo_t* cr, int series) {
  static constexpr double dash[2] = {7, 4}, dot[2] = {2, 3};
  const int style = series / 10 % 3;
  if (style == 0)
    cairo_set_dash(cr, nullptr, 0, 0);
  else
    cairo_set_dash(cr, style == 1 ? dash : dot, 2, 0);
}

void set_color(cairo_t* cr, const Color& c) {
  cairo_set_source_rgba(cr, c.r, c.g, c.b, c.a);
}

void set_font(cairo_t* cr, double size, bool bold = false) {
  cairo_select_font_face(cr, kFont, CAIRO_FONT_SLANT_NORMAL,
                         bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, size);
}

double text_width(cairo_t* cr, const std::string& s) {
  cairo_text_extents_t e;
  cairo_text_extents(cr, s.c_str(), &e);
  return e.x_advance;
}

// Text anchored at (x, y): ha 0 left, 0.5 centre, 1 right; va likewise from the top (0) through
// the middle of the capital height (0.5) to the baseline (1); rotated by `angle` radians.
void text(cairo_t* cr, double x, double y, const std::string& s, double ha, double va,
          double angle = 0) {
  cairo_font_extents_t fe;
  cairo_font_extents(cr, &fe);
  const double w = text_width(cr, s);
  const double cap = fe.ascent * 0.72;  // capital height is about 0.72 of DejaVu's ascent
  cairo_save(cr);
  cairo_translate(cr, x, y);
  cairo_rotate(cr, angle);
  cairo_move_to(cr, -ha * w, cap * (1 - va));
  cairo_show_text(cr, s.c_str());
  cairo_restore(cr);
}

// Text with a white halo, legible over shapes.
void halo_text(cairo_t* cr, double x, double y, const std::string& s) {
  const double w = text_width(cr, s);
  cairo_move_to(cr, x - w / 2, y);
  cairo_text_path(cr, s.c_str());
  cairo_set_source_rgba(cr, 1, 1, 1, 0.9);
  cairo_set_line_width(cr, 3);
  cairo_stroke_preserve(cr);
  cairo_set_source_rgb(cr, 0.05, 0.05, 0.05);
  cairo_fill(cr);
}

struct Box {
  double x0, y0, x1, y1;  // device pixels, y down
  double w() const { return x1 - x0; }
  double h() const { return y1 - y0; }
};

struct Axis {
  double lo, hi;
  std::vector<double> ticks;
  double step;
};

Axis make_axis(double lo, double hi, bool snap) {
  if (!std::isfinite(lo) || !std::isfinite(hi))
    throw std::invalid_argument("plot data contain non-finite values");
  if (hi - lo < 1e-12 * std::max(1.0, std::abs(hi))) {
    const double pad = std::max(1.0, std::abs(hi) * 0.1);
    lo -= pad, hi += pad;
  }
  Axis a{lo, hi, nice_ticks(lo, hi), 0};
  a.step = a.ticks.size() > 1 ? a.ticks[1] - a.ticks[0] : 1;
  if (snap) {  // extend to whole ticks so the frame ends on a labelled value
    a.lo = std::floor(lo / a.step + 1e-9) * a.step;
    a.hi = std::ceil(hi / a.step - 1e-9) * a.step;
    a.ticks = nice_ticks(a.lo, a.hi);
  }
  return a;
}

// Frame, grid, ticks and labels; returns nothing, the caller maps data through the same axes.
void draw_axes(cairo_t* cr, const Box& b, const Axis& ax, const Axis& ay, const std::string& xl,
               const std::string& yl, bool x_ticks = true) {
  auto X = [&](double v) { return b.x0 + (v - ax.lo) / (ax.hi - ax.lo) * b.w(); };
  auto Y = [&](double v) { return b.y1 - (v - ay.lo) / (ay.hi - ay.lo) * b.h(); };
  cairo_set_line_width(cr, 1);
  cairo_set_source_rgb(cr, 0.88, 0.88, 0.88);
  for (double t : ay.ticks) {
    cairo_move_to(cr, b.x0, std::round(Y(t)) + 0.5);
    cairo_line_to(cr, b.x1, std::round(Y(t)) + 0.5);
  }
  if (x_ticks)
    for (double t : ax.ticks) {
      cairo_move_to(cr, std::round(X(t)) + 0.5, b.y0);
      cairo_line_to(cr, std::round(X(t)) + 0.5, b.y1);
    }
  cairo_stroke(cr);
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_set_line_width(cr, 1.2);
  cairo_rectangle(cr, b.x0, b.y0, b.w(), b.h());
  cairo_stroke(cr);
  set_font(cr, 13);
  for (double t : ay.ticks) {
    cairo_move_to(cr, b.x0 - 5, Y(t));
    cairo_line_to(cr, b.x0, Y(t));
    cairo_stroke(cr);
    text(cr, b.x0 - 8, Y(t), tick_label(t, ay.step), 1, 0.5);
  }
  if (x_ticks)
    for (double t : ax.ticks) {
      cairo_move_to(cr, X(t), b.y1);
      cairo_line_to(cr, X(t), b.y1 + 5);
      cairo_stroke(cr);
      text(cr, X(t), b.y1 + 9, tick_label(t, ax.step), 0.5, 0);
    }
  set_font(cr, 15);
  if (!xl.empty()) text(cr, (b.x0 + b.x1) / 2, b.y1 + 34, xl, 0.5, 0);
  if (!yl.empty()) {
    double wmax = 0;
    set_font(cr, 13);
    for (double t : ay.ticks) wmax = std::max(wmax, text_width(cr, tick_label(t, ay.step)));
    set_font(cr, 15);
    text(cr, b.x0 - wmax - 22, (b.y0 + b.y1) / 2, yl, 0.5, 1, -std::numbers::pi / 2);
  }
}

void draw_title(cairo_t* cr, int width, const std::string& title) {
  if (title.empty()) return;
  // Long titles shrink to fit rather than run off the picture.
  double size = 18;
  set_font(cr, size, true);
  while (size > 9 && text_width(cr, title) > width - 16) set_font(cr, size -= 1, true);
  cairo_set_source_rgb(cr, 0, 0, 0);
  text(cr, width / 2.0, 16, title, 0.5, 0);
}

double max_tick_width(cairo_t* cr, const Axis& a) {
  set_font(cr, 13);
  double w = 0;
  for (double t : a.ticks) w = std::max(w, text_width(cr, tick_label(t, a.step)));
  return w;
}

// Viridis, by linear interpolation between 9 of its samples.
Color viridis(double t) {
  static constexpr double k[9][3] = {
      {0.267, 0.005, 0.329}, {0.283, 0.141, 0.458}, {0.254, 0.265, 0.530},
      {0.207, 0.372, 0.553}, {0.164, 0.471, 0.558}, {0.128, 0.567, 0.551},
      {0.135, 0.659, 0.518}, {0.478, 0.821, 0.318}, {0.993, 0.906, 0.144}};
  t = std::clamp(std::isfinite(t) ? t : 0.0, 0.0, 1.0) * 8;
  const int i = std::min(7, int(t));
  const double f = t - i;
  return {k[i][0] + f * (k[i + 1][0] - k[i][0]), k[i][1] + f * (k[i + 1][1] - k[i][1]),
          k[i][2] + f * (k[i + 1][2] - k[i][2]), 1};
}

void stadium_path(cairo_t* cr, double ax, double ay, double bx, double by, double r) {
  const double th = std::atan2(by - ay, bx - ax);
  const double h = std::numbers::pi / 2;
  cairo_new_sub_path(cr);
  cairo_arc(cr, bx, by, r, th - h, th + h);
  cairo_arc(cr, ax, ay, r, th + h, th + 3 * h);
  cairo_close_path(cr);
}

struct Extent {
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, z0 = x0, z1 = -x0;
  void add(double x, double z, double r) {
    x0 = std::min(x0, x - r), x1 = std::max(x1, x + r);
    z0 = std::min(z0, z - r), z1 = std::max(z1, z + r);
  }
};

Extent scene_extent(const Scene& s) {
  Extent e;
  for (const Stadium& st : s.shapes) {
    e.add(st.a[0], st.a[1], st.radius);
    e.add(st.b[0], st.b[1], st.radius);
  }
  if (s.shapes.empty()) e.add(0, s.ground_z, 0.5);
  e.z0 = std::min(e.z0, s.ground_z);
  return e;
}

// Draws `s` into `frame` with `scale` pixels per metre, the robot centred horizontally at `cx`
// (metres) and the ground at `ground_px` pixels from the frame's top.
void draw_scene(cairo_t* cr, const Scene& s, const Box& frame, double scale, double cx,
                double ground_px) {
  auto X = [&](double x) { return (frame.x0 + frame.x1) / 2 + (x - cx) * scale; };
  auto Y = [&](double z) { return frame.y0 + ground_px - (z - s.ground_z) * scale; };
  cairo_save(cr);
  cairo_rectangle(cr, frame.x0, frame.y0, frame.w(), frame.h());
  cairo_clip(cr);
  // Ground: a line with a light fill beneath and hatching that moves with the world, so that a
  // strip of frames shows the robot travel.
  const double gy = Y(s.ground_z);
  cairo_set_source_rgb(cr, 0.93, 0.92, 0.89);
  cairo_rectangle(cr, frame.x0, gy, frame.w(), frame.y1 - gy);
  cairo_fill(cr);
  cairo_set_source_rgb(cr, 0.65, 0.63, 0.6);
  cairo_set_line_width(cr, 1);
  const double hatch = 0.25;  // metres between hatch marks
  const double xa = cx - frame.w() / 2 / scale, xb = cx + frame.w() / 2 / scale;
  for (double x = std::floor(xa / hatch) * hatch; x <= xb + hatch; x += hatch) {
    cairo_move_to(cr, X(x), gy);
    cairo_line_to(cr, X(x) - 10, gy + 10);
  }
  cairo_stroke(cr);
  cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
  cairo_set_line_width(cr, 2);
  cairo_move_to(cr, frame.x0, gy);
  cairo_line_to(cr, frame.x1, gy);
  cairo_stroke(cr);
  for (const Stadium& st : s.shapes) {
    stadium_path(cr, X(st.a[0]), Y(st.a[1]), X(st.b[0]), Y(st.b[1]), st.radius * scale);
    set_color(cr, st.fill);
    cairo_fill_preserve(cr);
    cairo_set_source_rgba(cr, 0.1, 0.1, 0.1, 0.9);
    cairo_set_line_width(cr, 1.2);
    cairo_stroke(cr);
  }
  set_font(cr, std::clamp(scale * 0.07, 10.0, 14.0));
  // Left and right limbs coincide in a side view: a label that would cover another one (or the
  // caption) moves a line down, then up, then two lines, ... until it is free.
  std::vector<Box> placed;
  if (!s.caption.empty())
    placed.push_back(
        {(frame.x0 + frame.x1) / 2 - 60, frame.y1 - 22, (frame.x0 + frame.x1) / 2 + 60, frame.y1});
  cairo_font_extents_t fe;
  cairo_font_extents(cr, &fe);
  const double lh = fe.ascent + 2;
  for (const Label& l : s.labels) {
    const double w = text_width(cr, l.text);
    const double x = X(l.at[0]), y0 = Y(l.at[1]) + fe.ascent * 0.36;
    auto box_at = [&](double y) { return Box{x - w / 2 - 1, y - fe.ascent, x + w / 2 + 1, y + 2}; };
    double y = y0;
    for (int k = 0; k < 13; ++k) {
      const int step = (k + 1) / 2 * (k % 2 ? 1 : -1);  // 0, +1, -1, +2, -2, ...
      y = y0 + step * lh;
      const Box bx = box_at(y);
      const bool hit = std::any_of(placed.begin(), placed.end(), [&](const Box& o) {
        return bx.x0 < o.x1 && o.x0 < bx.x1 && bx.y0 < o.y1 && o.y0 < bx.y1;
      });
      if (!hit) break;
    }
    placed.push_back(box_at(y));
    halo_text(cr, x, y, l.text);
  }
  cairo_restore(cr);
  if (!s.caption.empty()) {
    set_font(cr, 13);
    cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
    text(cr, (frame.x0 + frame.x1) / 2, frame.y1 - 6, s.caption, 0.5, 1);
  }
}

// Upper-left, upper-right, lower-left or lower-right: the corner whose legend box covers the
// fewest data points.
Box legend_box(const Box& plot, double w, double h, const std::vector<std::array<double, 2>>& pts) {
  const double m = 10;
  const Box corners[4] = {{plot.x0 + m, plot.y0 + m, plot.x0 + m + w, plot.y0 + m + h},
                          {plot.x1 - m - w, plot.y0 + m, plot.x1 - m, plot.y0 + m + h},
                          {plot.x0 + m, plot.y1 - m - h, plot.x0 + m + w, plot.y1 - m},
                          {plot.x1 - m - w, plot.y1 - m - h, plot.x1 - m, plot.y1 - m}};
  int best = 0;
  std::size_t best_n = std::numeric_limits<std::size_t>::max();
  for (int c = 0; c < 4; ++c) {
    std::size_t n = 0;
    for (const auto& p : pts)
      if (p[0] >= corners[c].x0 - 4 && p[0] <= corners[c].x1 + 4 && p[1] >= corners[c].y0 - 4 &&
          p[1] <= corners[c].y1 + 4)
        ++n;
    if (n < best_n) best_n = n, best = c;
  }
  return corners[best];
}

}  // namespace

Color palette(int i) {
  // matplotlib's tab10: ten hues that stay apart in print and on screen.
  static constexpr Color k[10] = {{0.122, 0.467, 0.706, 1}, {1.000, 0.498, 0.055, 1},
                                  {0.173, 0.627, 0.173, 1}, {0.839, 0.153, 0.157, 1},
                                  {0.580, 0.404, 0.741, 1}, {0.549, 0.337, 0.294, 1},
                                  {0.890, 0.467, 0.761, 1}, {0.498, 0.498, 0.498, 1},
                                  {0.737, 0.741, 0.133, 1}, {0.090, 0.745, 0.812, 1}};
  return k[((i % 10) + 10) % 10];
}

std::vector<double> nice_ticks(double lo, double hi, int target) {
  if (!(hi > lo) || !std::isfinite(lo) || !std::isfinite(hi)) return {lo};
  const double raw = (hi - lo) / std::max(1, target);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double f = raw / mag;
  const double step = (f < 1.5 ? 1 : f < 3 ? 2 : f < 7 ? 5 : 10) * mag;
  std::vector<double> t;
  for (double v = std::ceil(lo / step - 1e-9) * step; v <= hi + step * 1e-9; v += step)
    t.push_back(std::abs(v) < step * 1e-9 ? 0.0 : v);
  return t;
}

std::string tick_label(double v, double step) {
  if (std::abs(v) <= std::abs(step) * 1e-9) return "0";
  const double big = std::max(std::abs(v), std::abs(step));
  const char* suffix = "";
  double scale = 1;
  if (big >= 1e6)
    scale = 1e6, suffix = "M";
  else if (big >= 1e4)
    scale = 1e3, suffix = "k";
  const double s = step / scale;
  const int decimals = s > 0 ? std::clamp(int(-std::floor(std::log10(s) + 1e-9)), 0, 6) : 0;
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f%s", decimals, v / scale, suffix);
  std::string out = buf;
  if (out.rfind("-0", 0) == 0 && std::abs(v / scale) < 0.5 * std::pow(10.0, -decimals))
    out.erase(0, 1);  // no "-0"
  return out;
}

namespace {

// The data range of a line plot's series (bands included), after checking their sizes and values.
struct Range {
  double x0, x1, y0, y1;
};
Range line_plot_range(const LinePlot& p) {
  if (p.series.empty()) throw std::invalid_argument("line plot '" + p.title + "': no series");
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  for (const Series& s : p.series) {
    if (s.x.size() != s.y.size() || s.x.empty())
      throw std::invalid_argument("line plot '" + p.title + "', series '" + s.label +
                                  "': x and y must be non-empty and of the same length");
    if (!s.lo.empty() && (s.lo.size() != s.x.size() || s.hi.size() != s.x.size()))
      throw std::invalid_argument("line plot series '" + s.label + "': band size differs from x");
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      const bool band_ok = s.lo.empty() || (std::isfinite(s.lo[i]) && std::isfinite(s.hi[i]));
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i]) || !band_ok)
        throw std::invalid_argument("line plot '" + p.title + "', series '" + s.label +
                                    "': non-finite value at point " + std::to_string(i));
      x0 = std::min(x0, s.x[i]), x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, s.y[i]), y1 = std::max(y1, s.y[i]);
      if (!s.lo.empty()) y0 = std::min(y0, s.lo[i]), y1 = std::max(y1, s.hi[i]);
    }
  }
  if (p.x_from_zero) x0 = std::min(x0, 0.0);
  return {x0, x1, y0, y1};
}

// Every series' band, line and markers, clipped to the plot box; returns the points drawn (in
// pixels) so that the legend can avoid them.
std::vector<std::array<double, 2>> draw_series(cairo_t* cr, const LinePlot& p, const Box& b,
                                               const Axis& ax, const Axis& ay) {
  auto X = [&](double v) { return b.x0 + (v - ax.lo) / (ax.hi - ax.lo) * b.w(); };
  auto Y = [&](double v) { return b.y1 - (v - ay.lo) / (ay.hi - ay.lo) * b.h(); };
  cairo_save(cr);
  cairo_rectangle(cr, b.x0, b.y0, b.w(), b.h());
  cairo_clip(cr);
  std::vector<std::array<double, 2>> pts;
  for (std::size_t k = 0; k < p.series.size(); ++k) {
    const Series& s = p.series[k];
    Color c = palette(int(k));
    if (!s.lo.empty()) {
      for (std::size_t i = 0; i < s.x.size(); ++i) cairo_line_to(cr, X(s.x[i]), Y(s.hi[i]));
      for (std::size_t i = s.x.size(); i-- > 0;) cairo_line_to(cr, X(s.x[i]), Y(s.lo[i]));
      cairo_close_path(cr);
      c.a = 0.22;
      set_color(cr, c);
      cairo_fill(cr);
      c.a = 1;
    }
    set_color(cr, c);
    cairo_set_line_width(cr, 2.2);
    cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
    set_dash(cr, int(k));
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      cairo_line_to(cr, X(s.x[i]), Y(s.y[i]));
      pts.push_back({X(s.x[i]), Y(s.y[i])});
    }
    cairo_stroke(cr);
    cairo_set_dash(cr, nullptr, 0, 0);
    if (s.markers || s.x.size() == 1)
      for (std::size_t i = 0; i < s.x.size(); ++i) {
        cairo_arc(cr, X(s.x[i]), Y(s.y[i]), 3.5, 0, 2 * std::numbers::pi);
        cairo_fill(cr);
      }
  }
  cairo_restore(cr);
  return pts;
}

// The line plot's legend in box lb: a swatch (band and line style) and the label per series.
void draw_line_legend(cairo_t* cr, const LinePlot& p, const Box& lb, double row) {
  cairo_set_source_rgba(cr, 1, 1, 1, 0.88);
  cairo_rectangle(cr, lb.x0, lb.y0, lb.w(), lb.h());
  cairo_fill_preserve(cr);
  cairo_set_source_rgb(cr, 0.7, 0.7, 0.7);
  cairo_set_line_width(cr, 1);
  cairo_stroke(cr);
  for (std::size_t k = 0; k < p.series.size(); ++k) {
    const double y = lb.y0 + 5 + row * (double(k) + 0.5);
    Color c = palette(int(k));
    if (!p.series[k].lo.empty()) {
      c.a = 0.22;
      set_color(cr, c);
      cairo_rectangle(cr, lb.x0 + 8, y - 6, 26, 12);
      cairo_fill(cr);
      c.a = 1;
    }
    set_color(cr, c);
    cairo_set_line_width(cr, 2.2);
    set_dash(cr, int(k));
    cairo_move_to(cr, lb.x0 + 8, y);
    cairo_line_to(cr, lb.x0 + 34, y);
    cairo_stroke(cr);
    cairo_set_dash(cr, nullptr, 0, 0);
    cairo_set_source_rgb(cr, 0, 0, 0);
    text(cr, lb.x0 + 40, y, p.series[k].label, 0, 0.5);
  }
}

// One category's group of bars (one per series, with error bars) and its label under the axis.
void draw_bar_group(cairo_t* cr, const BarChart& c, std::size_t i, const Box& b, const Axis& ay,
                    double slot, bool tilt) {
  auto Y = [&](double v) { return b.y1 - (v - ay.lo) / (ay.hi - ay.lo) * b.h(); };
  const std::size_t ns = c.series.size();
  const double group = slot * 0.8, bw = group / double(ns);
  const double gx = b.x0 + slot * double(i) + (slot - group) / 2;
  for (std::size_t k = 0; k < ns; ++k) {
    const double v = c.series[k].value[i];
    const double x = gx + bw * double(k);
    if (std::isnan(v)) continue;  // nothing measured: no bar
    set_color(cr, palette(int(k)));
    cairo_rectangle(cr, x + 1, std::min(Y(v), Y(0)), bw - 2, std::abs(Y(v) - Y(0)));
    cairo_fill(cr);
    if (!c.series[k].points.empty()) {  // the single values, as dots over the bar
      cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
      for (double p : c.series[k].points[i]) {
        cairo_arc(cr, x + bw / 2, Y(p), std::min(3.5, bw / 4), 0, 2 * std::numbers::pi);
        cairo_fill(cr);
      }
    }
    if (!c.series[k].error.empty() && c.series[k].error[i] > 0) {
      const double e = c.series[k].error[i], xm = x + bw / 2, cap = std::min(6.0, bw / 4);
      cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
      cairo_set_line_width(cr, 1.4);
      cairo_move_to(cr, xm, Y(v - e));
      cairo_line_to(cr, xm, Y(v + e));
      cairo_move_to(cr, xm - cap, Y(v - e));
      cairo_line_to(cr, xm + cap, Y(v - e));
      cairo_move_to(cr, xm - cap, Y(v + e));
      cairo_line_to(cr, xm + cap, Y(v + e));
      cairo_stroke(cr);
    }
  }
  cairo_set_source_rgb(cr, 0, 0, 0);
  set_font(cr, 13);
  const double cx = b.x0 + slot * (double(i) + 0.5);
  if (tilt)
    text(cr, cx + 4, b.y1 + 8, c.categories[i], 1, 0.5, -std::numbers::pi / 6);
  else
    text(cr, cx, b.y1 + 8, c.categories[i], 0.5, 0);
}

// One row of legend entries, centred at height y.
void draw_bar_legend(cairo_t* cr, const BarChart& c, int width, double y) {
  set_font(cr, 13);
  double total = 0;
  for (const auto& s : c.series) total += 22 + text_width(cr, s.label) + 18;
  double x = (width - total) / 2;
  for (std::size_t k = 0; k < c.series.size(); ++k) {
    set_color(cr, palette(int(k)));
    cairo_rectangle(cr, x, y - 6, 16, 12);
    cairo_fill(cr);
    cairo_set_source_rgb(cr, 0, 0, 0);
    text(cr, x + 22, y, c.series[k].label, 0, 0.5);
    x += 22 + text_width(cr, c.series[k].label) + 18;
  }
}

// The heat map's cells in box b, the column-group separators and the frame.
void draw_cells(cairo_t* cr, const HeatMap& h, const Box& b, double cell_w, double cell_h) {
  const double span = h.vmax > h.vmin ? h.vmax - h.vmin : 1;
  for (int r = 0; r < h.rows; ++r)
    for (int c = 0; c < h.cols; ++c) {
      set_color(cr, viridis((h.values[std::size_t(r) * h.cols + c] - h.vmin) / span));
      // Cells overlap by a fraction of a pixel so that antialiasing leaves no seams.
      cairo_rectangle(cr, b.x0 + c * cell_w, b.y0 + r * cell_h, cell_w + 0.6, cell_h + 0.6);
      cairo_fill(cr);
    }
  if (h.col_group > 0) {
    cairo_set_source_rgb(cr, 1, 1, 1);
    cairo_set_line_width(cr, 1.5);
    for (int c = h.col_group; c < h.cols; c += h.col_group) {
      cairo_move_to(cr, b.x0 + c * cell_w, b.y0);
      cairo_line_to(cr, b.x0 + c * cell_w, b.y1);
    }
    cairo_stroke(cr);
  }
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_set_line_width(cr, 1);
  cairo_rectangle(cr, b.x0, b.y0, b.w(), b.h());
  cairo_stroke(cr);
}

// The colour bar right of the heat map's box b, with its ticks and the value label.
void draw_color_bar(cairo_t* cr, const HeatMap& h, const Box& b) {
  const double span = h.vmax > h.vmin ? h.vmax - h.vmin : 1;
  const Box cb{b.x1 + 22, b.y0, b.x1 + 40, b.y1};
  const int steps = 128;
  for (int i = 0; i < steps; ++i) {
    set_color(cr, viridis((i + 0.5) / steps));
    cairo_rectangle(cr, cb.x0, cb.y1 - (i + 1) * cb.h() / steps, cb.w(), cb.h() / steps + 0.6);
    cairo_fill(cr);
  }
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_rectangle(cr, cb.x0, cb.y0, cb.w(), cb.h());
  cairo_stroke(cr);
  const std::vector<double> ticks = nice_ticks(h.vmin, h.vmin + span, 5);
  const double step = ticks.size() > 1 ? ticks[1] - ticks[0] : span;
  set_font(cr, 12);
  for (double t : ticks) {
    const double y = cb.y1 - (t - h.vmin) / span * cb.h();
    cairo_move_to(cr, cb.x1, y);
    cairo_line_to(cr, cb.x1 + 4, y);
    cairo_stroke(cr);
    text(cr, cb.x1 + 7, y, tick_label(t, step), 0, 0.5);
  }
  if (!h.value_label.empty()) {
    set_font(cr, 13);
    text(cr, cb.x1 + 58, (cb.y0 + cb.y1) / 2, h.value_label, 0.5, 1, -std::numbers::pi / 2);
  }
}

}  // namespace

void save_line_plot(const LinePlot& p, const std::string& path, int width, int height) {
  const Range r = line_plot_range(p);
  Canvas cv(width, height);
  cairo_t* cr = cv.cr();
  const Axis ax = make_axis(r.x0, r.x1, false);
  const double pad = (r.y1 - r.y0) * 0.05;
  const Axis ay = make_axis(r.y0 - pad, r.y1 + pad, true);
  // More than five series: the legend gets its own column right of the plot, since inside it
  // would cover the data.
  set_font(cr, 13);
  double lw = 0;
  for (const Series& s : p.series) lw = std::max(lw, text_width(cr, s.label));
  const bool outside = p.series.size() > 5;
  const double right = outside ? lw + 70 : 24.0;
  const Box b{28 + max_tick_width(cr, ay) + 24, p.title.empty() ? 20.0 : 50.0, width - right,
              height - 62.0};
  draw_title(cr, width, p.title);
  draw_axes(cr, b, ax, ay, p.xlabel, p.ylabel);
  const std::vector<std::array<double, 2>> pts = draw_series(cr, p, b, ax, ay);
  set_font(cr, 13);
  const double row = 20, lh = row * double(p.series.size()) + 10;
  const Box lb = outside ? Box{b.x1 + 12, b.y0, b.x1 + 12 + lw + 46, b.y0 + lh}
                         : legend_box(b, lw + 46, lh, pts);
  draw_line_legend(cr, p, lb, row);
  cv.save(path);
}

std::array<double, 2> bar_chart_range(const BarChart& c) {
  const std::size_t nc = c.categories.size();
  if (nc == 0 || c.series.empty())
    throw std::invalid_argument("bar chart '" + c.title + "': no data");
  double y0 = 0, y1 = 0;
  for (const BarSeries& s : c.series) {
    if (s.value.size() != nc || (!s.error.empty() && s.error.size() != nc) ||
        (!s.points.empty() && s.points.size() != nc))
      throw std::invalid_argument("bar chart series '" + s.label + "' has " +
                                  std::to_string(s.value.size()) + " values for " +
                                  std::to_string(nc) + " categories");
    for (std::size_t i = 0; i < nc; ++i) {
      for (double p : s.points.empty() ? std::vector<double>{} : s.points[i]) {
        if (!std::isfinite(p))
          throw std::invalid_argument("bar chart series '" + s.label + "': non-finite point in '" +
                                      c.categories[i] + "'");
        y0 = std::min(y0, p), y1 = std::max(y1, p);
      }
      if (std::isnan(s.value[i])) continue;  // no bar
      const double e = s.error.empty() ? 0 : s.error[i];
      if (!std::isfinite(s.value[i]) || !std::isfinite(e))
        throw std::invalid_argument("bar chart series '" + s.label + "': non-finite value in '" +
                                    c.categories[i] + "'");
      y0 = std::min(y0, s.value[i] - e), y1 = std::max(y1, s.value[i] + e);
    }
  }
  return {y0, y1};
}

void save_bar_chart(const BarChart& c, const std::string& path, int width, int height) {
  const auto [y0, y1] = bar_chart_range(c);
  const std::size_t nc = c.categories.size();
  Canvas cv(width, height);
  cairo_t* cr = cv.cr();
  const double pad = (y1 - y0) * 0.06;
  const Axis ay = make_axis(y0 < 0 ? y0 - pad : 0.0, y1 > 0 ? y1 + pad : 0.0, true);
  // Category labels turn 30 degrees when they do not fit under their group.
  set_font(cr, 13);
  double lmax = 0;
  for (const auto& n : c.categories) lmax = std::max(lmax, text_width(cr, n));
  double left = 28 + max_tick_width(cr, ay) + 24;
  double slot = (width - 24 - left) / double(nc);
  const bool tilt = lmax > slot * 0.95;
  if (tilt) {  // the first tilted label reaches left of its slot: keep it on the picture
    const double need = lmax * std::cos(std::numbers::pi / 6) + 8 - slot / 2;
    if (need > left) left = need, slot = (width - 24 - left) / double(nc);
  }
  const double below = tilt ? lmax * 0.5 + 22 : 26;
  const double legend_h = 26;
  const Box b{left, (c.title.empty() ? 20.0 : 50.0) + legend_h, width - 24.0, height - below - 12};
  if (b.h() < 60) throw std::invalid_argument("bar chart '" + c.title + "': picture too small");
  draw_title(cr, width, c.title);
  const Axis ax{0, double(nc), {}, 1};
  draw_axes(cr, b, ax, ay, "", c.ylabel, false);
  for (std::size_t i = 0; i < nc; ++i) draw_bar_group(cr, c, i, b, ay, slot, tilt);
  // Zero line.
  const double y_zero = b.y1 - (0 - ay.lo) / (ay.hi - ay.lo) * b.h();
  cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
  cairo_set_line_width(cr, 1);
  cairo_move_to(cr, b.x0, y_zero);
  cairo_line_to(cr, b.x1, y_zero);
  cairo_stroke(cr);
  draw_bar_legend(cr, c, width, b.y0 - legend_h / 2 - 2);
  cv.save(path);
}

void save_heat_map(const HeatMap& h, const std::string& path, int width, int height) {
  if (h.rows < 1 || h.cols < 1 || h.values.size() != std::size_t(h.rows) * h.cols)
    throw std::invalid_argument("heat map '" + h.title + "': " + std::to_string(h.values.size()) +
                                " values for " + std::to_string(h.rows) + " x " +
                                std::to_string(h.cols) + " cells");
  if (h.row_labels.size() != std::size_t(h.rows) || h.col_labels.size() != std::size_t(h.cols))
    throw std::invalid_argument("heat map '" + h.title + "': one label per row and column needed");
  Canvas cv(width, height);
  cairo_t* cr = cv.cr();
  draw_title(cr, width, h.title);
  // Label sizes follow the cell sizes so that every sensor keeps its name however many there are.
  const double colorbar = 110;
  set_font(cr, 12);
  double rmax = 0;
  for (const auto& s : h.row_labels) rmax = std::max(rmax, text_width(cr, s));
  const double left = rmax + 44;
  const double cell_w = (width - left - colorbar - 10) / h.cols;
  const double col_font = std::clamp(cell_w * 0.8, 5.0, 12.0);
  set_font(cr, col_font);
  double cmax = 0;
  for (const auto& s : h.col_labels) cmax = std::max(cmax, text_width(cr, s));
  const Box b{left, h.title.empty() ? 16.0 : 46.0, width - colorbar - 10, height - cmax - 44};
  if (cell_w < 2 || b.h() < h.rows * 2)
    throw std::invalid_argument("heat map '" + h.title + "': " + std::to_string(width) + "x" +
                                std::to_string(height) + " is too small for " +
                                std::to_string(h.rows) + " x " + std::to_string(h.cols) + " cells");
  const double cell_h = b.h() / h.rows;
  draw_cells(cr, h, b, cell_w, cell_h);
  set_font(cr, 12);
  for (int r = 0; r < h.rows; ++r)
    text(cr, b.x0 - 6, b.y0 + (r + 0.5) * cell_h, h.row_labels[r], 1, 0.5);
  set_font(cr, col_font);
  for (int c = 0; c < h.cols; ++c)
    text(cr, b.x0 + (c + 0.5) * cell_w, b.y1 + 5, h.col_labels[c], 1, 0.5, -std::numbers::pi / 2);
  set_font(cr, 15);
  if (!h.ylabel.empty()) text(cr, 16, (b.y0 + b.y1) / 2, h.ylabel, 0.5, 1, -std::numbers::pi / 2);
  if (!h.xlabel.empty()) text(cr, (b.x0 + b.x1) / 2, height - 10.0, h.xlabel, 0.5, 1);
  draw_color_bar(cr, h, b);
  cv.save(path);
}

void save_scene(const Scene& s, const std::string& title, const std::string& path, int width,
                int height) {
  Canvas cv(width, height);
  cairo_t* cr = cv.cr();
  draw_title(cr, width, title);
  const Extent e = scene_extent(s);
  const Box frame{0, title.empty() ? 0.0 : 40.0, double(width), double(height)};
  const double mx = 0.08 * frame.w(), mz = 0.1 * frame.h();
  const double scale = std::min((frame.w() - 2 * mx) / std::max(e.x1 - e.x0, 1e-3),
                                (frame.h() - 2 * mz) / std::max(e.z1 - e.z0, 1e-3));
  // Ground placed so that the robot's box is centred vertically.
  const double ground_px = frame.h() / 2 + ((e.z1 + e.z0) / 2 - s.ground_z) * scale;
  draw_scene(cr, s, frame, scale, (e.x0 + e.x1) / 2, ground_px);
  // Scale bar: one round length in metres, bottom left.
  double len = std::pow(10.0, std::floor(std::log10(frame.w() * 0.2 / scale)));
  if (len * scale < frame.w() * 0.08) len *= 5;
  const double y = frame.y1 - 14, x = frame.x0 + 16;
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_set_line_width(cr, 2);
  cairo_move_to(cr, x, y);
  cairo_line_to(cr, x + len * scale, y);
  cairo_move_to(cr, x, y - 4);
  cairo_line_to(cr, x, y + 4);
  cairo_move_to(cr, x + len * scale, y - 4);
  cairo_line_to(cr, x + len * scale, y + 4);
  cairo_stroke(cr);
  set_font(cr, 12);
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g m", len);
  text(cr, x + len * scale / 2, y - 6, buf, 0.5, 1);
  cv.save(path);
}

namespace {

// One scale for every frame: the largest robot extent (relative to its own centre) fits a frame
// of fw x fh pixels; the ground sits at the same height in every frame.
struct SharedScale {
  double scale, ground_px;
};
SharedScale shared_scale(const std::vector<Scene>& frames, double fw, double fh) {
  double half_w = 0, above = 0, below = 0;
  for (const Scene& s : frames) {
    const Extent e = scene_extent(s);
    half_w = std::max(half_w, (e.x1 - e.x0) / 2);
    above = std::max(above, e.z1 - s.ground_z);
    below = std::max(below, s.ground_z - e.z0);
  }
  const double scale =
      std::min((fw * 0.84) / (2 * half_w + 1e-3), (fh - 44) / (above + below + 0.15 + 1e-3));
  return {scale, 14 + above * scale};
}

}  // namespace

void save_strip(const std::vector<Scene>& frames, const std::string& title, const std::string& path,
                int cols, int frame_px) {
  if (frames.empty()) throw std::invalid_argument("no frames to draw for " + path);
  cols = std::clamp(cols, 1, int(frames.size()));
  const int rows = (int(frames.size()) + cols - 1) / cols;
  const double fw = frame_px, fh = frame_px * 0.8, top = title.empty() ? 8.0 : 44.0;
  const SharedScale sc = shared_scale(frames, fw, fh);
  Canvas cv(int(fw * cols), int(top + fh * rows));
  cairo_t* cr = cv.cr();
  draw_title(cr, cv.width(), title);
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const int r = int(i) / cols, c = int(i) % cols;
    const Box f{c * fw + 3, top + r * fh + 3, (c + 1) * fw - 3, top + (r + 1) * fh - 3};
    const Extent e = scene_extent(frames[i]);
    draw_scene(cr, frames[i], f, sc.scale, (e.x0 + e.x1) / 2, sc.ground_px);
    cairo_set_source_rgb(cr, 0.6, 0.6, 0.6);
    cairo_set_line_width(cr, 1);
    cairo_rectangle(cr, f.x0, f.y0, f.w(), f.h());
    cairo_stroke(cr);
  }
  cv.save(path);
}

std::vector<std::string> save_frames(const std::vector<Scene>& frames, const std::string& title,
                                     const std::string& dir, int width, int height) {
  if (frames.empty()) throw std::invalid_argument("no frames to draw into " + dir);
  const double top = title.empty() ? 0.0 : 36.0;
  const SharedScale sc = shared_scale(frames, width, height - top);
  std::vector<std::string> paths;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    Canvas cv(width, height);
    cairo_t* cr = cv.cr();
    draw_title(cr, width, title);
    const Box f{0, top, double(width), double(height)};
    const Extent e = scene_extent(frames[i]);
    draw_scene(cr, frames[i], f, sc.scale, (e.x0 + e.x1) / 2, sc.ground_px);
    char name[32];
    std::snprintf(name, sizeof name, "/frame_%04zu.png", i);
    paths.push_back(dir + name);
    cv.save(paths.back());
  }
  return paths;
}

Camera fit_camera(const std::vector<Scene>& frames, int width, int height) {
  if (frames.empty()) throw std::invalid_argument("fit_camera: no scenes");
  const SharedScale sc = shared_scale(frames, width, height);
  return {sc.scale, sc.ground_px};
}

void render_rgb(const Scene& s, const Camera& cam, int width, int height, unsigned char* rgb) {
  Canvas cv(width, height);
  const Extent e = scene_extent(s);
  draw_scene(cv.cr(), s, {0, 0, double(width), double(height)}, cam.scale, (e.x0 + e.x1) / 2,
             cam.ground_px);
  cv.flush();
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const uint32_t p = cv.pixel(x, y);
      unsigned char* o = rgb + (std::size_t(y) * width + x) * 3;
      o[0] = (p >> 16) & 0xff;
      o[1] = (p >> 8) & 0xff;
      o[2] = p & 0xff;
    }
}

}  // namespace anymorph::draw
