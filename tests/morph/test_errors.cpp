// Bad MJCF gives one morph::Error naming the file, the line and the element; never a crash.
#include <catch2/catch.hpp>

#include <fstream>
#include <sstream>

#include "morphologies/library.h"

using namespace anymorph::morph;

namespace {

// Line 1 is "<mujoco>"; the torso is on line 4, its joints on 5-7, the leg on 9-11.
std::string model(const std::string& leg_extra = "", const std::string& leg_geom_size = "0.04",
                  const std::string& motor = "<motor joint=\"hip\"/>",
                  const std::string& hip_type = "hinge", const std::string& geom_type = "capsule",
                  const std::string& torso_pos = "0 0 1") {
  return "<mujoco>\n"
         "<compiler angle=\"radian\"/>\n"
         "<worldbody>\n"
         "<body name=\"torso\" pos=\"" +
         torso_pos +
         "\">\n"
         "<joint type=\"slide\" axis=\"1 0 0\"/>\n"
         "<joint type=\"slide\" axis=\"0 0 1\"/>\n"
         "<joint type=\"hinge\" axis=\"0 1 0\"/>\n"
         "<geom type=\"capsule\" fromto=\"-0.5 0 0 0.5 0 0\" size=\"0.05\"/>\n"
         "<body name=\"leg\" pos=\"0.5 0 0\">\n"
         "<joint name=\"hip\" type=\"" +
         hip_type + "\" axis=\"0 1 0\"/>\n" + leg_extra + "<geom name=\"shin\" type=\"" +
         geom_type + "\" fromto=\"0 0 0 0 0 -0.5\" size=\"" + leg_geom_size +
         "\"/>\n"
         "</body>\n"
         "</body>\n"
         "</worldbody>\n"
         "<actuator>\n" +
         motor +
         "\n</actuator>\n"
         "</mujoco>\n";
}

std::string error_of(const std::string& xml) {
  try {
    parse_mjcf(xml, "robot.xml", "");
  } catch (const Error& e) {
    return e.what();
  }
  FAIL("expected morph::Error for:\n" << xml);
  return "";
}

}  // namespace

TEST_CASE("the valid base model parses", "[errors]") {
  const Morphology m = parse_mjcf(model(), "robot.xml", "");
  CHECK(m.bodies.size() == 2);
}

TEST_CASE("malformed XML names the line", "[errors]") {
  std::string xml = model();
  xml.replace(xml.find("</body>"), 7, "</bod>");
  const std::string e = error_of(xml);
  // tinyxml2 reports the element whose closing tag does not match (the leg, line 9)
  CHECK_THAT(e, Catch::StartsWith("robot.xml:9: malformed XML: mismatched element"));
}

TEST_CASE("unknown geom type", "[errors]") {
  const std::string e = error_of(model("", "0.04", "<motor joint=\"hip\"/>", "hinge", "box"));
  CHECK_THAT(e, Catch::StartsWith("robot.xml:11: <geom name=\"shin\">: unknown geom type 'box'"));
}

TEST_CASE("unknown joint type", "[errors]") {
  const std::string e = error_of(model("", "0.04", "<motor joint=\"hip\"/>", "ball"));
  CHECK_THAT(e, Catch::StartsWith("robot.xml:10: <joint name=\"hip\">: unknown joint type 'ball'"));
}

TEST_CASE("a motor naming a missing joint", "[errors]") {
  const std::string e = error_of(model("", "0.04", "<motor name=\"m\" joint=\"knee\"/>"));
  CHECK_THAT(e, Catch::StartsWith("robot.xml:16: <motor name=\"m\">"));
  CHECK_THAT(e, Catch::Contains("missing joint 'knee'"));
}

TEST_CASE("a non-root body with two joints", "[errors]") {
  const std::string e = error_of(model("<joint name=\"hip2\" type=\"hinge\" axis=\"0 1 0\"/>\n"));
  CHECK_THAT(e, Catch::StartsWith("robot.xml:11: <joint name=\"hip2\">"));
  CHECK_THAT(e, Catch::Contains("more than one joint"));
}

TEST_CASE("unparsable and non-finite numbers", "[errors]") {
  std::string e = error_of(model("", "0.05 abc"));
  CHECK_THAT(e, Catch::StartsWith("robot.xml:11: <geom name=\"shin\">"));
  CHECK_THAT(e, Catch::Contains("'abc' is not a number"));
  e = error_of(model("", "0.04", "<motor joint=\"hip\"/>", "hinge", "capsule", "nan 0 0"));
  CHECK_THAT(e, Catch::StartsWith("robot.xml:4: <body name=\"torso\">"));
  CHECK_THAT(e, Catch::Contains("not finite"));
  e = error_of(model("", "0.04", "<motor joint=\"hip\"/>", "hinge", "capsule", "0 0"));
  CHECK_THAT(e, Catch::Contains("expected 3 number(s), got 2"));
  e = error_of(model("", "1e999"));
  CHECK_THAT(e, Catch::StartsWith("robot.xml:11:"));
}

TEST_CASE("a missing include and a missing file", "[errors]") {
  const std::string xml = "<mujoco>\n<include file=\"nowhere/parts.xml\"/>\n</mujoco>\n";
  const std::string e = error_of(xml);
  CHECK_THAT(e, Catch::StartsWith("robot.xml:2: <include>: cannot open included file"));
  CHECK_THAT(e, Catch::Contains("nowhere/parts.xml"));
  try {
    load_mjcf("/nonexistent/robot.xml");
    FAIL("no error");
  } catch (const Error& err) {
    CHECK_THAT(std::string(err.what()), Catch::Contains("/nonexistent/robot.xml: cannot open"));
  }
}

TEST_CASE("an empty worldbody", "[errors]") {
  const std::string e = error_of("<mujoco>\n<worldbody>\n</worldbody>\n</mujoco>\n");
  CHECK_THAT(e, Catch::StartsWith("robot.xml:2: <worldbody>: empty worldbody"));
}

TEST_CASE("a base text without data names its line", "[errors]") {
  std::string xml = model();
  xml.replace(xml.find("</mujoco>"), 9,
              "<custom>\n<text name=\"anymorph_base\"/>\n</custom>\n</mujoco>");
  // The actuator block ends on line 17, so the text element is on line 19.
  CHECK_THAT(error_of(xml), Catch::StartsWith("robot.xml:19: <text name=\"anymorph_base\">: <text "
                                              "name=\"anymorph_base\"> without data"));
  // Other custom texts are MuJoCo's business and are ignored.
  xml = model();
  xml.replace(xml.find("</mujoco>"), 9,
              "<custom>\n<text name=\"note\" data=\"x\"/>\n</custom>\n</mujoco>");
  CHECK(parse_mjcf(xml, "robot.xml", "").base.empty());
}

TEST_CASE("other structural errors name their element", "[errors]") {
  // root with the wrong joints
  std::string xml = model();
  xml.replace(xml.find("<joint type=\"hinge\" axis=\"0 1 0\"/>"), 34, "");
  CHECK_THAT(error_of(xml), Catch::StartsWith("robot.xml:4: <body name=\"torso\">: the root body"));
  // capsule without fromto needs a half-length
  xml = model();
  xml.replace(xml.find("fromto=\"0 0 0 0 0 -0.5\" "), 24, "");
  CHECK_THAT(error_of(xml), Catch::Contains("needs a positive half-length"));
  // a slide joint on a limb
  CHECK_THAT(error_of(model("", "0.04", "<motor joint=\"hip\"/>", "slide")),
             Catch::Contains("must be a hinge"));
  // two motors on one body
  CHECK_THAT(error_of(model("", "0.04", "<motor joint=\"hip\"/><motor joint=\"hip\"/>")),
             Catch::Contains("already has a motor"));
  // a bad keyword
  xml = model();
  xml.replace(xml.find("angle=\"radian\""), 14, "angle=\"grad\"");
  CHECK_THAT(error_of(xml), Catch::StartsWith("robot.xml:2: <compiler>: angle=\"grad\""));
  // a bad value in a default is reported where it was written
  xml = model();
  xml.replace(xml.find("<worldbody>"), 11,
              "<default><geom density=\"heavy\"/></default><worldbody>");
  CHECK_THAT(error_of(xml), Catch::StartsWith("robot.xml:3: <geom>: density=\"heavy\""));
  // unknown class
  xml = model();
  xml.replace(xml.find("<geom name=\"shin\""), 17, "<geom name=\"shin\" class=\"nope\"");
  CHECK_THAT(error_of(xml), Catch::Contains("unknown default class 'nope'"));
  // not MJCF at all
  CHECK_THAT(error_of("<robot/>"), Catch::StartsWith("robot.xml:1: <robot>"));
  CHECK_THAT(error_of(""), Catch::StartsWith("robot.xml:"));
}

TEST_CASE("fuzz: truncated and garbled templates parse or throw morph::Error", "[errors][fuzz]") {
  uint64_t state = 12345;
  const auto next = [&]() {
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return state >> 33;
  };
  int parsed = 0, rejected = 0;
  for (const std::string& t : template_names()) {
    const std::string& xml = template_xml(t);
    for (int trial = 0; trial < 150; ++trial) {
      std::string s = xml;
      const int kind = trial % 3;
      if (kind == 0) {
        s = s.substr(0, next() % s.size());
      } else if (kind == 1) {
        for (int k = 0; k < 4; ++k) s[next() % s.size()] = "<>\"/= x09.-e\n"[next() % 13];
      } else {
        // delete a random span
        const size_t a = next() % s.size();
        s.erase(a, next() % 200);
      }
      try {
        parse_mjcf(s, "fuzz.xml", "");
        ++parsed;
      } catch (const Error& e) {
        CHECK_THAT(std::string(e.what()), Catch::StartsWith("fuzz.xml:"));
        ++rejected;
      }
    }
  }
  CHECK(parsed + rejected == 600);
  CHECK(rejected > 0);
}
