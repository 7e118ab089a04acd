// The library behind `rtctl camera locate`: files in, the fixed-point JSON out, annotated PNG.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/vision/locate_tool.h"
#include "core/vision/scene.h"
#include "tests/util/temp_dir.h"

namespace robotteam::vision {
namespace {

using ::testing::HasSubstr;

Scene SmallScene() {
  Scene s = Scene::DefaultWorkspace();
  s.robots.push_back({.id = 4, .x = 0.70, .y = 0.40, .heading_deg = 135});
  s.blocks.push_back({.id = 21, .x = 1.30, .y = 0.70, .level = 0, .heading_deg = 10});
  return s;
}

TEST(VisionLocateTool, PrintsTheFixedPointJson) {
  robotteam::testing::TempDir dir;
  const std::string png = dir.File("frame.png");
  ASSERT_TRUE(SaveImage(Renderer().Render(SmallScene(), RenderOptions{}), png).ok());
  ASSERT_TRUE(SaveCalibration(DefaultIntrinsics(), dir.File("cam.yaml")).ok());

  auto r = LocateImageFile(png, "", dir.File("cam.yaml"));
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  const std::string text = LocalizationToJson(r->localization);
  // The fixed point's shape, keys in its order, numbers short.
  EXPECT_THAT(text, ::testing::StartsWith(R"({"markers":[{"id":0,"x":0.06)"));
  EXPECT_THAT(text, ::testing::Not(HasSubstr("00000000")));
  const nlohmann::json doc = nlohmann::json::parse(text);
  ASSERT_TRUE(doc.contains("markers"));
  ASSERT_TRUE(doc["markers"].is_array());
  ASSERT_EQ(doc["markers"].size(), 6u);  // 0..3, 4, 21 in id order
  std::vector<int> ids;
  for (const auto& m : doc["markers"]) {
    ids.push_back(m["id"].get<int>());
    for (const char* key : {"id", "x", "y", "heading_deg"}) EXPECT_TRUE(m.contains(key)) << key;
  }
  EXPECT_THAT(ids, ::testing::ElementsAre(0, 1, 2, 3, 4, 21));
  const auto& robot = doc["markers"][4];
  EXPECT_NEAR(robot["x"].get<double>(), 0.70, 0.002);
  EXPECT_NEAR(robot["y"].get<double>(), 0.40, 0.002);
  EXPECT_NEAR(robot["heading_deg"].get<double>(), 135, 0.5);
  EXPECT_DOUBLE_EQ(robot["z"].get<double>(), 0.09);
  EXPECT_EQ(robot["reference"], false);
  EXPECT_EQ(robot["corners_px"].size(), 4u);
  const auto& ref2 = doc["markers"][2];
  EXPECT_NEAR(ref2["x"].get<double>(), 1.94, 0.001);
  EXPECT_NEAR(ref2["y"].get<double>(), 1.14, 0.001);
  EXPECT_NEAR(ref2["heading_deg"].get<double>(), 90, 0.3);
  EXPECT_EQ(doc["method"], "pnp");
  EXPECT_EQ(doc["distortion"]["source"], "calibration");
  EXPECT_EQ(doc["references_seen"], 4);
  EXPECT_NEAR(doc["camera"]["z"].get<double>(), 2.1, 0.01);
  // Pretty form parses to the same document.
  EXPECT_EQ(nlohmann::json::parse(LocalizationToJson(r->localization, 2)), doc);

  // Without a calibration: the homography, still the same keys.
  auto h = LocateImageFile(png);
  ASSERT_TRUE(h.ok()) << h.status().ToString();
  const nlohmann::json hd = nlohmann::json::parse(LocalizationToJson(h->localization));
  EXPECT_EQ(hd["method"], "homography");
  EXPECT_FALSE(hd.contains("camera"));
  // A distortion-free frame: estimated, and not applied.
  EXPECT_EQ(hd["distortion"]["source"], "estimated");
  EXPECT_EQ(hd["distortion"]["applied"], false);
  EXPECT_EQ(hd["distortion"]["k1"], 0.0);
  EXPECT_GE(hd["distortion"]["markers_used"].get<int>(), 4);
  EXPECT_NEAR(hd["markers"][0]["x"].get<double>(), 0.06, 0.001);
}

TEST(VisionLocateTool, UsesTheMarkersFile) {
  robotteam::testing::TempDir dir;
  Scene scene = SmallScene();
  scene.dictionary = "DICT_5X5_50";
  // References 20..23 at other places.
  scene.reference_markers = {{20, 0.10, 0.10, 0.10, 90}, {21, 1.90, 0.10, 0.10, 90},
                             {22, 1.90, 1.10, 0.10, 90}, {23, 0.10, 1.10, 0.10, 90}};
  scene.blocks.clear();
  const std::string png = dir.File("five.png");
  ASSERT_TRUE(SaveImage(Renderer().Render(scene, RenderOptions{}), png).ok());
  std::ofstream(dir.File("m.json")) << R"({
    "dictionary": "DICT_5X5_50",
    "reference_markers": [
      {"id": 20, "x": 0.10, "y": 0.10, "size": 0.10}, {"id": 21, "x": 1.90, "y": 0.10, "size": 0.10},
      {"id": 22, "x": 1.90, "y": 1.10, "size": 0.10}, {"id": 23, "x": 0.10, "y": 1.10, "size": 0.10}
    ],
    "marker_heights": [{"id": 4, "z": 0.09}]
  })";
  ASSERT_TRUE(SaveCalibration(DefaultIntrinsics(), dir.File("cam.yaml")).ok());
  auto r = LocateImageFile(png, dir.File("m.json"), dir.File("cam.yaml"));
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  const LocatedMarker* robot = r->localization.Find(4);
  ASSERT_NE(robot, nullptr);
  EXPECT_NEAR(robot->x, 0.70, 0.002);
  EXPECT_NEAR(robot->y, 0.40, 0.002);
  // With the default markers (DICT_4X4_100) nothing of this image is a reference.
  auto d = LocateImageFile(png, "", dir.File("cam.yaml"));
  ASSERT_FALSE(d.ok());
  EXPECT_EQ(d.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(d.status().message(), HasSubstr("five.png': only 0 of 4 reference markers seen"));
}

TEST(VisionLocateTool, ReadsTheReferenceHeadingsFromTheImage) {
  robotteam::testing::TempDir dir;
  Scene scene = SmallScene();
  const double headings[] = {0, 135, 270, 33};
  for (std::size_t i = 0; i < 4; ++i) scene.reference_markers[i].heading_deg = headings[i];
  const std::string png = dir.File("taped.png");
  ASSERT_TRUE(SaveImage(Renderer().Render(scene, RenderOptions{.noise_sigma = 2}), png).ok());
  // What the design's markers file gives: ids, centres, sizes; one check heading that is wrong.
  std::ofstream(dir.File("m.json")) << R"({
    "dictionary": "DICT_4X4_100",
    "reference_markers": [
      {"id": 0, "x": 0.06, "y": 0.06, "size": 0.08},
      {"id": 1, "x": 1.94, "y": 0.06, "size": 0.08, "heading_deg": 90},
      {"id": 2, "x": 1.94, "y": 1.14, "size": 0.08},
      {"id": 3, "x": 0.06, "y": 1.14, "size": 0.08, "heading_deg": 30}
    ],
    "marker_heights": [{"id": 4, "z": 0.09}, {"from": 10, "to": 99, "z": 0.05}]
  })";
  for (const std::string& cal : {std::string(), dir.File("cam.yaml")}) {
    SCOPED_TRACE(cal.empty() ? "homography" : "pnp");
    ASSERT_TRUE(SaveCalibration(DefaultIntrinsics(), dir.File("cam.yaml")).ok());
    auto r = LocateImageFile(png, dir.File("m.json"), cal);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    const nlohmann::json doc = nlohmann::json::parse(LocalizationToJson(r->localization));
    ASSERT_EQ(doc["markers"].size(), 6u);
    for (std::size_t i = 0; i < 4; ++i) {
      const double h = doc["markers"][i]["heading_deg"].get<double>();
      EXPECT_LT(std::abs(std::remainder(h - headings[i], 360.0)), 0.3) << i;
    }
    EXPECT_NEAR(doc["markers"][5]["x"].get<double>(), 1.30, cal.empty() ? 0.03 : 0.002);
    ASSERT_TRUE(doc.contains("warnings"));
    ASSERT_EQ(doc["warnings"].size(), 1u);  // id 3: 3 degrees off is no warning
    EXPECT_THAT(doc["warnings"][0].get<std::string>(),
                HasSubstr("reference id 1: the markers file gives heading_deg 90.0 but the image "
                          "shows 135."));
  }
  // Two references covered: FAILED_PRECONDITION naming the ids found.
  scene.reference_markers.erase(scene.reference_markers.begin() + 1,
                                scene.reference_markers.begin() + 3);
  ASSERT_TRUE(SaveImage(Renderer().Render(scene, RenderOptions{}), png).ok());
  auto two = LocateImageFile(png, dir.File("m.json"));
  ASSERT_FALSE(two.ok());
  EXPECT_EQ(two.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(two.status().message(),
              HasSubstr("taped.png': only 2 of 4 reference markers seen (ids 0, 3); need at least 3"));
}

TEST(VisionLocateTool, NamesUnreadableFiles) {
  robotteam::testing::TempDir dir;
  auto missing = LocateImageFile(dir.File("nope.png"));
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(missing.status().message(), HasSubstr("nope.png' does not exist"));

  std::ofstream(dir.File("text.png")) << "not a picture";
  auto garbage = LocateImageFile(dir.File("text.png"));
  ASSERT_FALSE(garbage.ok());
  EXPECT_EQ(garbage.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(garbage.status().message(), HasSubstr("text.png' cannot be decoded"));

  ASSERT_TRUE(SaveImage(Renderer().Render(SmallScene(), RenderOptions{}), dir.File("ok.png")).ok());
  auto no_markers = LocateImageFile(dir.File("ok.png"), dir.File("m.json"));
  ASSERT_FALSE(no_markers.ok());
  EXPECT_THAT(no_markers.status().message(), HasSubstr("markers file '"));
  auto no_cal = LocateImageFile(dir.File("ok.png"), "", dir.File("c.yaml"));
  ASSERT_FALSE(no_cal.ok());
  EXPECT_THAT(no_cal.status().message(), HasSubstr("calibration file '"));
}

TEST(VisionLocateTool, WritesAnAnnotatedPng) {
  robotteam::testing::TempDir dir;
  const std::string png = dir.File("frame.png");
  ASSERT_TRUE(SaveImage(Renderer().Render(SmallScene(), RenderOptions{}), png).ok());
  ASSERT_TRUE(SaveCalibration(DefaultIntrinsics(), dir.File("cam.yaml")).ok());
  for (const std::string& cal : {std::string(), dir.File("cam.yaml")}) {
    auto r = LocateImageFile(png, "", cal);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    const std::string out = dir.File("annotated.png");
    ASSERT_TRUE(WriteAnnotatedImage(r->image, r->localization, out).ok());
    auto back = LoadImage(out);
    ASSERT_TRUE(back.ok()) << back.status().ToString();
    EXPECT_EQ(back->width(), 1280);
    EXPECT_EQ(back->height(), 720);
    std::size_t changed = 0;
    for (std::size_t i = 0; i < back->size_bytes(); ++i) {
      changed += back->data()[i] != r->image.data()[i];
    }
    EXPECT_GT(changed, 5000u);  // outlines, labels, axes
  }
  EXPECT_FALSE(WriteAnnotatedImage(Image(), Localization(), dir.File("x.png")).ok());
}

}  // namespace
}  // namespace robotteam::vision
