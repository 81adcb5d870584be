// util/json_fields.h and util/enum_names.h: one Fields walk writes and reads a report.
#include <gtest/gtest.h>

#include <array>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "tests/synthetic_store.h"
#include "util/enum_names.h"
#include "util/error.h"
#include "util/json_fields.h"

namespace vlaf {
namespace {

enum class Colour { kRed, kBlue };

struct Point {
  double x = 0, y = 0;
};
template <typename Visit>
void Fields(Point& p, Visit&& v) {
  v("x", p.x);
  v("y", p.y);
}

struct Shape {
  std::string name;
  Colour colour = Colour::kRed;
  std::vector<Point> points;
  std::optional<double> area;
  std::optional<Point> centre;
  std::vector<bool> visible;
  nlohmann::json extra;
};
template <typename Visit>
void Fields(Shape& s, Visit&& v) {
  v("name", s.name);
  v("colour", s.colour);
  v("points", s.points);
  v("area", s.area);
  v("centre", s.centre);
  v("visible", s.visible);
  v("extra", s.extra);
}

using testing::ErrorOf;

}  // namespace

template <>
struct EnumNames<Colour> {
  static constexpr const char* kWhat = "colour";
  static constexpr std::array<std::pair<Colour, const char*>, 2> kTable{
      {{Colour::kRed, "red"}, {Colour::kBlue, "blue"}}};
};

namespace {

TEST(EnumNames, ParsesWritesAndListsEveryName) {
  EXPECT_EQ(FromName<Colour>("blue"), Colour::kBlue);
  EXPECT_STREQ(NameOf(Colour::kRed), "red");
  EXPECT_EQ(AllNames<Colour>(), (std::vector<std::string>{"red", "blue"}));
  EXPECT_EQ(ErrorOf([] { FromName<Colour>("Blue"); }), "unknown colour \"Blue\" (red, blue)");
}

TEST(JsonFields, TheSameWalkWritesAndReads) {
  Shape s{"tri", Colour::kBlue, {{0, 0}, {1, 0}, {0, 2}}, 1.0, std::nullopt, {true, false}, {{"k", 1}}};
  const nlohmann::json j = ToJson(s);
  EXPECT_EQ(j["colour"], "blue");
  EXPECT_EQ(j["points"][2]["y"], 2.0);
  EXPECT_EQ(j["area"], 1.0);
  EXPECT_FALSE(j.contains("centre"));  // an unset optional is left out
  EXPECT_EQ(j["visible"], nlohmann::json::array({true, false}));
  Shape back;
  FromJson(j, "shape.json", &back);
  EXPECT_EQ(back.name, "tri");
  EXPECT_EQ(back.colour, Colour::kBlue);
  ASSERT_EQ(back.points.size(), 3u);
  EXPECT_EQ(back.points[2].y, 2.0);
  EXPECT_EQ(back.area, std::optional<double>(1.0));
  EXPECT_FALSE(back.centre.has_value());
  EXPECT_EQ(back.visible, (std::vector<bool>{true, false}));
  EXPECT_EQ(back.extra["k"], 1);
  EXPECT_EQ(ToJson(back), j);
  // null reads as unset, as older writers wrote a missing number.
  nlohmann::json with_null = j;
  with_null["area"] = nullptr;
  FromJson(with_null, "shape.json", &back);
  EXPECT_FALSE(back.area.has_value());
}

TEST(JsonFields, ErrorsNameTheFileAndTheField) {
  const nlohmann::json good = ToJson(Shape{"sq", Colour::kRed, {{1, 1}}, {}, Point{0.5, 0.5}, {}, nullptr});
  Shape out;
  nlohmann::json missing = good;
  missing.erase("points");
  EXPECT_EQ(ErrorOf([&] { FromJson(missing, "a.json", &out); }), "a.json: missing \"points\"");
  nlohmann::json nested = good;
  nested["points"][0].erase("y");
  EXPECT_EQ(ErrorOf([&] { FromJson(nested, "a.json", &out); }), "a.json: points[0]: missing \"y\"");
  nlohmann::json colour = good;
  colour["colour"] = "green";
  EXPECT_EQ(ErrorOf([&] { FromJson(colour, "a.json", &out); }), "a.json: colour: unknown colour \"green\" (red, blue)");
  nlohmann::json type = good;
  type["name"] = 3;
  EXPECT_NE(ErrorOf([&] { FromJson(type, "a.json", &out); }).find("a.json: name: wrong type (number)"),
            std::string::npos);
  nlohmann::json not_array = good;
  not_array["points"] = 1;
  EXPECT_EQ(ErrorOf([&] { FromJson(not_array, "a.json", &out); }), "a.json: points: expected an array, got number");
  EXPECT_EQ(ErrorOf([&] { FromJson(nlohmann::json::array(), "a.json", &out); }),
            "a.json: expected an object, got array");
}

struct Labels {
  std::map<std::string, Point> by_name;
};
template <typename Visit>
void Fields(Labels& l, Visit&& v) {
  v("by_name", l.by_name);
}

TEST(JsonFields, StringMapsAreObjectsAndFilesAreNamed) {
  Labels l;
  l.by_name["a"] = {1, 2};
  l.by_name["b"] = {3, 4};
  const nlohmann::json j = ToJson(l);
  EXPECT_EQ(j["by_name"]["b"]["x"], 3.0);
  Labels back;
  FromJson(j, "l.json", &back);
  ASSERT_EQ(back.by_name.size(), 2u);
  EXPECT_EQ(back.by_name.at("a").y, 2.0);
  nlohmann::json bad = j;
  bad["by_name"]["a"].erase("y");
  EXPECT_EQ(ErrorOf([&] { FromJson(bad, "l.json", &back); }), "l.json: by_name: a: missing \"y\"");
  bad["by_name"] = nlohmann::json::array();
  EXPECT_EQ(ErrorOf([&] { FromJson(bad, "l.json", &back); }), "l.json: by_name: expected an object, got array");

  testing::TempDir tmp;
  const std::filesystem::path file = tmp.path() / "labels.json";
  EXPECT_NE(ErrorOf([&] { ReadJsonFileAs<Labels>(file); }).find("labels.json: cannot open"), std::string::npos);
  std::ofstream(file) << j.dump();
  EXPECT_EQ(ReadJsonFileAs<Labels>(file).by_name.at("b").y, 4.0);
  std::ofstream(file) << "{\"by_name\": 1}";
  EXPECT_NE(ErrorOf([&] { ReadJsonFileAs<Labels>(file); }).find("labels.json: by_name: expected an object"),
            std::string::npos);
}

}  // namespace
}  // namespace vlaf
