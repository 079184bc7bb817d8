// Pictures: valid PNG files of the size asked for, clear errors on bad data, robots drawn where
// the simulator puts them.
#include <unistd.h>
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "morphologies/library.h"
#include "tools/draw/draw.h"
#include "tools/draw/robot.h"

using namespace anymorph;
namespace fs = std::filesystem;

namespace {

struct PngSize {
  uint32_t width = 0, height = 0;
};

// Reads the signature and the IHDR chunk; fails the test on anything that is not a PNG.
PngSize png_size(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  REQUIRE(f.good());
  unsigned char h[24];
  f.read(reinterpret_cast<char*>(h), 24);
  REQUIRE(f.gcount() == 24);
  const unsigned char sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  REQUIRE(std::equal(sig, sig + 8, h));
  REQUIRE(std::string(reinterpret_cast<char*>(h + 12), 4) == "IHDR");
  auto be = [&](int o) {
    return uint32_t(h[o]) << 24 | uint32_t(h[o + 1]) << 16 | uint32_t(h[o + 2]) << 8 | h[o + 3];
  };
  REQUIRE(be(8) == 13u);  // IHDR length
  return {be(16), be(20)};
}

std::string tmp(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / ("anymorph_test_draw_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return (d / name).string();
}

}  // namespace

TEST_CASE("nice ticks are round, increasing and cover the range") {
  const auto t = draw::nice_ticks(0, 2'500'000, 6);
  REQUIRE(t.size() >= 4);
  CHECK(t.front() == 0);
  CHECK(t[1] - t[0] == Approx(500'000));
  CHECK(t.back() == Approx(2'500'000));
  const auto u = draw::nice_ticks(-0.37, 1.21, 5);
  CHECK(u.front() >= -0.37);
  CHECK(u.front() - (u[1] - u[0]) < -0.37);
  CHECK(draw::tick_label(1'500'000, 500'000) == "1.5M");
  CHECK(draw::tick_label(20'000, 10'000) == "20k");
  CHECK(draw::tick_label(0.25, 0.05) == "0.25");
  CHECK(draw::tick_label(-1e-17, 0.5) == "0");  // no "-0.0" from rounding
  CHECK(draw::tick_label(-0.5, 0.5) == "-0.5");
}

TEST_CASE("line plot, bar chart and heat map are PNGs of the size asked for") {
  draw::LinePlot p;
  p.title = "t";
  p.xlabel = "steps";
  p.ylabel = "return";
  p.series.push_back({"a", {0, 1000, 2000}, {1, 5, 3}, {0, 4, 2}, {2, 6, 4}, false});
  p.series.push_back({"b", {0, 1500}, {2, -1}, {}, {}, true});
  const std::string lp = tmp("line.png");
  draw::save_line_plot(p, lp, 640, 400);
  const PngSize s = png_size(lp);
  CHECK(s.width == 640u);
  CHECK(s.height == 400u);

  draw::BarChart c{"zero-shot",
                   "return",
                   {"cheetah_2_back", "cheetah_3_front", "mean"},
                   {{"anymorph", {3, -2, 0.5}, {1, 0.5, 0.2}, {}}, {"other", {1, 1, 1}, {}, {}}}};
  const std::string bp = tmp("bars.png");
  draw::save_bar_chart(c, bp, 700, 450);
  CHECK(png_size(bp).width == 700u);
  CHECK(png_size(bp).height == 450u);

  // A missing bar (NaN) leaves the range alone; the seeds' dots widen it.
  draw::BarChart seeds{
      "training",
      "return",
      {"cheetahs", "walkers"},
      {{"anymorph", {100, NAN}, {}, {{50, 150}, {}}}, {"zero", {-5, 200}, {1, 2}, {}}}};
  const auto range = draw::bar_chart_range(seeds);
  CHECK(range[0] == Approx(-6));
  CHECK(range[1] == Approx(202));
  seeds.series[0].points[0][1] = 900;
  CHECK(draw::bar_chart_range(seeds)[1] == Approx(900));
  draw::save_bar_chart(seeds, tmp("seeds.png"), 600, 400);
  CHECK(png_size(tmp("seeds.png")).width == 600u);
  seeds.series[0].points[0][0] = INFINITY;
  CHECK_THROWS_WITH(draw::bar_chart_range(seeds),
                    Catch::Contains("non-finite point in 'cheetahs'"));
  seeds.series[0].points.pop_back();
  CHECK_THROWS_WITH(draw::bar_chart_range(seeds), Catch::Contains("1 values for 2") ||
                                                      Catch::Contains("values for 2 categories"));

  draw::HeatMap h;
  h.rows = 2, h.cols = 3;
  h.values = {0.1, 0.5, 0.9, 0.2, 0.3, 0.4};
  h.row_labels = {"m0", "m1"};
  h.col_labels = {"s0", "s1", "s2"};
  const std::string hp = tmp("heat.png");
  draw::save_heat_map(h, hp, 500, 300);
  CHECK(png_size(hp).width == 500u);
  CHECK(png_size(hp).height == 300u);
}

TEST_CASE("pictures reject data that do not fit, and name the unwritable file") {
  draw::LinePlot p;
  CHECK_THROWS_WITH(draw::save_line_plot(p, tmp("x.png")), Catch::Contains("no series"));
  p.series.push_back({"a", {0, 1}, {1}, {}, {}, false});
  CHECK_THROWS_WITH(draw::save_line_plot(p, tmp("x.png")), Catch::Contains("same length"));
  p.series[0].y = {1, NAN};
  CHECK_THROWS_WITH(draw::save_line_plot(p, tmp("x.png")), Catch::Contains("non-finite"));
  draw::HeatMap h;
  h.rows = 2, h.cols = 2;
  h.values = {1, 2, 3};
  CHECK_THROWS_WITH(draw::save_heat_map(h, tmp("h.png"), 300, 300),
                    Catch::Contains("3 values for 2 x 2"));
  p.series[0].y = {1, 2};
  CHECK_THROWS_WITH(draw::save_line_plot(p, "/nonexistent_dir_for_anymorph/x.png"),
                    Catch::Contains("cannot write /nonexistent_dir_for_anymorph/x.png"));
  CHECK_THROWS_WITH(draw::save_line_plot(p, tmp("x.png"), 5, 5), Catch::Contains("out of range"));
}

TEST_CASE("a robot is drawn from the simulator's poses: one stadium per geom, true sizes") {
  const morph::Morphology m = morph::make_benchmark("cheetah_7_full");
  const auto kin = draw::model_pose(m);
  const draw::Scene s = draw::robot_scene(m, kin, true);
  std::size_t geoms = 0;
  for (const auto& b : m.bodies) geoms += b.geoms.size();
  REQUIRE(s.shapes.size() == geoms);
  CHECK(s.labels.size() == m.bodies.size());
  // The torso capsule lies along x in the model pose: its projection keeps the full length.
  const morph::Geom& g = m.bodies[0].geoms[0];
  const draw::Stadium& t = s.shapes[0];
  CHECK(t.radius == g.radius);
  CHECK(std::hypot(t.b[0] - t.a[0], t.b[1] - t.a[1]) == Approx(2 * g.half_length).margin(1e-9));
  CHECK(t.a[1] == Approx(kin[0].pos.z()).margin(1e-9));
  // Every part is above the floor in the model pose.
  for (const auto& st : s.shapes) CHECK(std::min(st.a[1], st.b[1]) - st.radius > -1e-6);
  const std::string path = tmp("cheetah.png");
  draw::save_scene(s, "cheetah", path, 400, 300);
  CHECK(png_size(path).width == 400u);
  std::vector<draw::Scene> frames(5, s);
  draw::save_strip(frames, "strip", tmp("strip.png"), 3, 200);
  CHECK(png_size(tmp("strip.png")).width == 600u);
  CHECK(png_size(tmp("strip.png")).height == 44u + 2 * 160u);
  CHECK_THROWS_WITH(draw::robot_scene(m, {kin.begin(), kin.begin() + 2}, false),
                    Catch::Contains("2 body poses for 7 bodies"));
}
