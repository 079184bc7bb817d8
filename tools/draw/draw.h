// Paper-style pictures as PNG through cairo: line plots with confidence bands, grouped bar charts
// with error bars, labelled heat maps, and side views of planar robots (stadiums and circles).
// Everything is plain data in, a PNG file out; the data structs know nothing of the simulator.
#pragma once

#include <array>
#include <string>
#include <vector>

namespace anymorph::draw {

struct Color {
  double r = 0, g = 0, b = 0, a = 1;
};
// A colour-blind-safe categorical palette (Okabe-Ito), cycled.
Color palette(int i);

// ---- line plot ----
struct Series {
  std::string label;
  std::vector<double> x, y;    // (n)
  std::vector<double> lo, hi;  // (n) shaded band (e.g. 95% CI); empty for none
  bool markers = false;
};
struct LinePlot {
  std::string title, xlabel, ylabel;
  std::vector<Series> series;
  bool x_from_zero = false;  // start the x axis at 0 rather than at the data
};

// ---- grouped bar chart ----
struct BarSeries {
  std::string label;
  std::vector<double> value;  // (categories); NaN: no bar in that category (nothing measured)
  std::vector<double> error;  // (categories) half-width of the error bar; empty for none
  // (categories) the single values behind a bar (one per seed), drawn as dots over it; empty
  // for none. Seeds show more than a t interval over two or three of them.
  std::vector<std::vector<double>> points;
};
struct BarChart {
  std::string title, ylabel;
  std::vector<std::string> categories;
  std::vector<BarSeries> series;
};

// ---- heat map ----
struct HeatMap {
  std::string title, xlabel, ylabel, value_label;
  int rows = 0, cols = 0;
  std::vector<double> values;  // (rows * cols) row-major
  std::vector<std::string> row_labels, col_labels;
  double vmin = 0, vmax = 1;  // colour scale
  int col_group = 0;          // > 0: a separator every col_group columns (19 sensors per body)
};

// ---- robot side view (x-z plane, metres) ----
struct Stadium {  // a projected capsule: segment a-b swept by a disc; a == b draws a circle
  std::array<double, 2> a{}, b{};
  double radius = 0;
  Color fill;
};
struct Label {
  std::array<double, 2> at{};
  std::string text;
};
struct Scene {
  std::vector<Stadium> shapes;  // drawn in order
  std::vector<Label> labels;    // body names, drawn on top
  double ground_z = 0;
  std::string caption;  // under the frame ("t = 0.40 s")
};

// Each save_* writes `path` as a PNG of exactly width x height pixels and throws
// std::runtime_error naming the file when it cannot be written, or std::invalid_argument when the
// data do not fit together (sizes, empty input).
void save_line_plot(const LinePlot& p, const std::string& path, int width = 960, int height = 600);
void save_bar_chart(const BarChart& c, const std::string& path, int width = 960, int height = 600);
// The chart's value range: every bar, error bar and point, and 0. Throws std::invalid_argument on
// series of the wrong length or non-finite errors and points.
std::array<double, 2> bar_chart_range(const BarChart& c);
void save_heat_map(const HeatMap& h, const std::string& path, int width, int height);
// One scene, framed on its own bounding box.
void save_scene(const Scene& s, const std::string& title, const std::string& path, int width = 800,
                int height = 600);
// Scenes side by side with a shared scale (one episode's frames), `cols` per row.
void save_strip(const std::vector<Scene>& frames, const std::string& title, const std::string& path,
                int cols, int frame_px = 320);

// One PNG per scene (frame_0000.png, ...) in `dir`, all at one scale, each centred on its robot.
// Returns the file paths.
std::vector<std::string> save_frames(const std::vector<Scene>& frames, const std::string& title,
                                     const std::string& dir, int width = 640, int height = 420);

// A fixed camera for frames drawn into memory: pixels per metre, and the pixel row of the ground.
struct Camera {
  double scale = 0;
  double ground_px = 0;
};
// The camera under which every scene of `frames` fits a width x height frame, as save_frames
// scales an episode (the robot's size stays the same from frame to frame).
Camera fit_camera(const std::vector<Scene>& frames, int width, int height);
// `s` through `cam`, centred horizontally on its robot, into `rgb` (height, width, 3): 8-bit
// R, G, B, rows top to bottom (an environment's rgb_array frame).
void render_rgb(const Scene& s, const Camera& cam, int width, int height, unsigned char* rgb);

// Axis ticks: "nice" round values covering [lo, hi], about `target` of them.
std::vector<double> nice_ticks(double lo, double hi, int target = 6);
std::string tick_label(double v, double step);

}  // namespace anymorph::draw
