// The markers configuration (JSON) and the calibration file (OpenCV YAML).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>

#include "core/vision/camera.h"
#include "core/vision/default_workspace.h"
#include "core/vision/markers_config.h"
#include "tests/util/temp_dir.h"

namespace robotteam::vision {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

void Write(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

TEST(VisionMarkersConfig, DefaultIsTheWorld) {
  const MarkersConfig& c = MarkersConfig::Default();
  EXPECT_EQ(c.dictionary, "DICT_4X4_100");
  ASSERT_EQ(c.references.size(), 4u);
  EXPECT_EQ(c.references[2].id, 2);
  EXPECT_DOUBLE_EQ(c.references[2].x, 1.94);
  EXPECT_DOUBLE_EQ(c.references[2].y, 1.14);
  EXPECT_DOUBLE_EQ(c.references[2].side, 0.08);
  EXPECT_DOUBLE_EQ(c.HeightFor(0), 0.0);
  EXPECT_DOUBLE_EQ(c.HeightFor(4), 0.09);
  EXPECT_DOUBLE_EQ(c.HeightFor(5), 0.09);
  EXPECT_DOUBLE_EQ(c.HeightFor(10), 0.05);
  EXPECT_DOUBLE_EQ(c.HeightFor(99), 0.05);
  EXPECT_DOUBLE_EQ(c.HeightFor(7), 0.0);
  EXPECT_DOUBLE_EQ(world::BlockTopZ(2), 0.15);
}

TEST(VisionMarkersConfig, ParsesReferencesAndHeightRules) {
  auto c = ParseMarkersConfig(R"({
    "dictionary": "DICT_5X5_250",
    "reference_markers": [
      {"id": 1, "x": 0.1, "y": 0.1, "size": 0.1},
      {"id": 2, "x": 1.9, "y": 0.1, "side": 0.1, "heading_deg": 0},
      {"id": 3, "x": 1.0, "y": 1.0, "size": 0.05}
    ],
    "marker_heights": [
      {"from": 10, "to": 99, "z": 0.05},
      {"ids": [4, 5], "z": 0.09},
      {"id": 42, "z": 0.15}
    ],
    "default_z": 0.01
  })");
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_EQ(c->dictionary, "DICT_5X5_250");
  ASSERT_EQ(c->references.size(), 3u);
  EXPECT_DOUBLE_EQ(c->references[1].side, 0.1);
  ASSERT_TRUE(c->references[1].heading_deg.has_value());
  EXPECT_DOUBLE_EQ(*c->references[1].heading_deg, 0.0);
  // Not given: read from the image.
  EXPECT_FALSE(c->references[0].heading_deg.has_value());
  EXPECT_DOUBLE_EQ(c->HeightFor(42), 0.15);  // the later rule wins
  EXPECT_DOUBLE_EQ(c->HeightFor(41), 0.05);
  EXPECT_DOUBLE_EQ(c->HeightFor(5), 0.09);
  EXPECT_DOUBLE_EQ(c->HeightFor(7), 0.01);
  EXPECT_DOUBLE_EQ(c->HeightFor(3), 0.0);  // references lie on the table

  auto again = ParseMarkersConfig(MarkersConfigToJson(*c));
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_DOUBLE_EQ(again->HeightFor(42), 0.15);
  EXPECT_DOUBLE_EQ(again->HeightFor(4), 0.09);
  EXPECT_EQ(again->references.size(), 3u);
  EXPECT_EQ(again->references[1].heading_deg, std::optional<double>(0.0));
  EXPECT_FALSE(again->references[0].heading_deg.has_value());
}

TEST(VisionMarkersConfig, UnknownDictionaryListsTheValidNames) {
  auto c = ParseMarkersConfig(
      R"({"dictionary": "DICT_4X4_999", "reference_markers": []})", "m.json");
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(c.status().message(),
              AllOf(HasSubstr("m.json: unknown dictionary \"DICT_4X4_999\""),
                    HasSubstr("DICT_4X4_50"), HasSubstr("DICT_4X4_100"),
                    HasSubstr("DICT_ARUCO_ORIGINAL"), HasSubstr("DICT_APRILTAG_36h11")));
  EXPECT_EQ(DictionaryNames().size(), 21u);
  EXPECT_EQ(DictionaryIdByName("DICT_4X4_100"), 1);
  EXPECT_EQ(DictionaryMarkerCount(*DictionaryIdByName("DICT_APRILTAG_36h11")), 587);
}

struct BadCase {
  std::string json;
  const char* message;
};

TEST(VisionMarkersConfig, BadFilesNameTheFieldAndTheProblem) {
  const std::string refs3 =
      R"([{"id":0,"x":0,"y":0,"size":0.08},{"id":1,"x":1,"y":0,"size":0.08},)"
      R"({"id":2,"x":1,"y":1,"size":0.08}])";
  const BadCase cases[] = {
      {"{nope", "f.json: not valid JSON"},
      {R"({"default_z": 1e999})", "f.json: not valid JSON: number overflow parsing '1e999'"},
      {"[1, 2]", "f.json: must be a JSON object"},
      {R"({"reference_markers": []})", "f.json: dictionary is missing"},
      {R"({"dictionary": 7, "reference_markers": []})", "f.json: dictionary must be a string"},
      {R"({"dictionary": "DICT_4X4_50"})", "f.json: reference_markers is missing"},
      {R"({"dictionary": "DICT_4X4_50", "reference_markers": [{"id": 0, "x": 0, "y": 0}]})",
       "f.json: reference_markers[0]: size (the marker's side in m) is missing"},
      {R"({"dictionary": "DICT_4X4_50", "reference_markers": [{"id": 0, "x": 0, "y": 0, "size": -1}]})",
       "f.json: reference_markers[0]: size must be positive"},
      {R"({"dictionary": "DICT_4X4_50", "reference_markers": [{"id": 0, "x": 0, "y": 0, "size": 0}]})",
       "f.json: reference_markers[0]: size must be positive (m), got 0"},
      {R"({"dictionary": "DICT_4X4_50", "reference_markers": [{"id": 0, "x": 0, "y": 0, "size": 1,)"
       R"( "heading_deg": "up"}]})",
       "f.json: reference_markers[0]: heading_deg must be a number"},
      {R"({"dictionary": "DICT_4X4_50", "reference_markers": [{"id": 50, "x": 0, "y": 0, "size": 1}]})",
       "f.json: reference_markers[0]: id 50 is outside the dictionary's ids 0..49"},
      {R"({"dictionary": "DICT_4X4_50", "reference_markers": [{"id": 1, "x": "a", "y": 0, "size": 1}]})",
       "f.json: reference_markers[0]: x must be a number"},
      {R"({"dictionary": "DICT_4X4_50", "reference_markers": [{"id": 1, "x": 0, "y": 0, "size": 1},)"
       R"({"id": 1, "x": 1, "y": 0, "size": 1}]})",
       "f.json: reference_markers[1]: id 1 appears twice"},
      {R"({"dictionary": "DICT_4X4_50", "reference_markers": [{"id": 1, "x": 0, "y": 0, "size": 1},)"
       R"({"id": 2, "x": 1, "y": 0, "size": 1}]})",
       "f.json: reference_markers: need at least 3, got 2"},
      {std::string(R"({"dictionary": "DICT_4X4_50", "reference_markers": )") + refs3 +
        R"(, "marker_heights": [{"id": 4, "from": 3, "z": 0.1}]})",
       "f.json: marker_heights[0]: give exactly one of id, ids, or from+to"},
      {std::string(R"({"dictionary": "DICT_4X4_50", "reference_markers": )") + refs3 +
        R"(, "marker_heights": [{"from": 9, "to": 3, "z": 0.1}]})",
       "f.json: marker_heights[0]: to (3) is below from (9)"},
      {std::string(R"({"dictionary": "DICT_4X4_50", "reference_markers": )") + refs3 +
        R"(, "marker_heights": [{"id": 4}]})",
       "f.json: marker_heights[0]: z is missing"},
      {std::string(R"({"dictionary": "DICT_4X4_50", "reference_markers": )") + refs3 +
        R"(, "refs": 1})",
       "f.json: unknown field \"refs\""},
  };
  for (const BadCase& c : cases) {
    SCOPED_TRACE(c.json);
    auto r = ParseMarkersConfig(c.json, "f.json");
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    EXPECT_THAT(r.status().message(), HasSubstr(c.message));
  }
}

TEST(VisionMarkersConfig, LoadsFilesAndNamesMissingOnes) {
  robotteam::testing::TempDir dir;
  auto missing = LoadMarkersConfig(dir.File("none.json"));
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(missing.status().message(), HasSubstr("none.json' does not exist"));

  Write(dir.File("m.json"), MarkersConfigToJson(MarkersConfig::Default()));
  auto c = LoadMarkersConfig(dir.File("m.json"));
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_EQ(c->references.size(), 4u);
  EXPECT_DOUBLE_EQ(c->HeightFor(4), 0.09);

  Write(dir.File("bad.json"), R"({"dictionary": "DICT_9X9_1"})");
  auto bad = LoadMarkersConfig(dir.File("bad.json"));
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(bad.status().message(),
              AllOf(HasSubstr("markers file '"), HasSubstr("bad.json': unknown dictionary")));
}

// The format OpenCV's calibration sample writes.
constexpr const char* kCalibrationYaml = R"(%YAML:1.0
---
calibration_time: "Mon Jan  1 00:00:00 2024"
image_width: 1280
image_height: 720
flags: 0
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1.0005e+03, 0., 6.4012e+02, 0., 9.9910e+02, 3.5933e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -2.1e-01, 7.5e-02, 1.0e-03, -5.0e-04, -1.2e-02 ]
avg_reprojection_error: 0.21
)";

TEST(VisionCalibration, LoadsOpenCvCalibrationYaml) {
  robotteam::testing::TempDir dir;
  Write(dir.File("cam.yaml"), kCalibrationYaml);
  auto k = LoadCalibration(dir.File("cam.yaml"));
  ASSERT_TRUE(k.ok()) << k.status().ToString();
  EXPECT_EQ(k->width, 1280);
  EXPECT_EQ(k->height, 720);
  EXPECT_DOUBLE_EQ(k->fx, 1000.5);
  EXPECT_DOUBLE_EQ(k->fy, 999.1);
  EXPECT_DOUBLE_EQ(k->cx, 640.12);
  EXPECT_DOUBLE_EQ(k->cy, 359.33);
  ASSERT_EQ(k->distortion.size(), 5u);
  EXPECT_DOUBLE_EQ(k->distortion[0], -0.21);
  EXPECT_DOUBLE_EQ(k->distortion[4], -0.012);

  ASSERT_TRUE(SaveCalibration(*k, dir.File("copy.yml")).ok());
  auto again = LoadCalibration(dir.File("copy.yml"));
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_DOUBLE_EQ(again->fx, k->fx);
  EXPECT_EQ(again->distortion, k->distortion);
}

TEST(VisionCalibration, BadFilesNameTheFileAndTheField) {
  robotteam::testing::TempDir dir;
  auto missing = LoadCalibration(dir.File("no.yaml"));
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(missing.status().message(), HasSubstr("calibration file '"));
  EXPECT_THAT(missing.status().message(), HasSubstr("no.yaml' does not exist"));

  const std::string yaml = kCalibrationYaml;
  auto replace = [&](const std::string& from, const std::string& to) {
    std::string s = yaml;
    s.replace(s.find(from), from.size(), to);
    return s;
  };
  struct Case {
    std::string text;
    std::string message;
  };
  const Case cases[] = {
      {"this: is: not: yaml: [", "not a valid OpenCV YAML/XML/JSON file"},
      {replace("camera_matrix:", "camera_matrx:"), "camera_matrix is missing"},
      {replace("rows: 3\n   cols: 3\n   dt: d\n   data: [ 1.0005e+03, 0., 6.4012e+02, 0., "
               "9.9910e+02, 3.5933e+02, 0., 0., 1. ]",
               "rows: 2\n   cols: 3\n   dt: d\n   data: [ 1, 0, 2, 0, 1, 3 ]"),
       "camera_matrix must be 3x3, got 2x3"},
      {replace("camera_matrix: !!opencv-matrix", "camera_matrix: \"f = 1000\"\nold_matrix: !!opencv-matrix"),
       "camera_matrix is not a matrix"},
      {replace("image_width: 1280\n", ""), "image_width is missing"},
      {replace("image_height: 720", "image_height: -5"), "image_height must be a positive integer"},
      {replace("cols: 5\n   dt: d\n   data: [ -2.1e-01, 7.5e-02, 1.0e-03, -5.0e-04, -1.2e-02 ]",
               "cols: 3\n   dt: d\n   data: [ -2.1e-01, 7.5e-02, 1.0e-03 ]"),
       "distortion_coefficients: need 4, 5 or 8 values"},
      {replace("data: [ 1.0005e+03,", "data: [ -1.0005e+03,"), "fx and fy must be positive"},
  };
  int i = 0;
  for (const Case& c : cases) {
    SCOPED_TRACE(c.message);
    const std::string path = dir.File("bad" + std::to_string(i++) + ".yaml");
    Write(path, c.text);
    auto k = LoadCalibration(path);
    ASSERT_FALSE(k.ok());
    EXPECT_EQ(k.status().code(), StatusCode::kInvalidArgument);
    EXPECT_THAT(k.status().message(), HasSubstr("calibration file '" + path + "': "));
    EXPECT_THAT(k.status().message(), HasSubstr(c.message));
  }
}

TEST(VisionCamera, ProjectsTheDefaultViewAsDocumented) {
  const CameraIntrinsics k = DefaultIntrinsics();
  const CameraPose pose = DefaultCameraPose();
  auto c = ProjectPoint(k, pose, 1.0, 0.6, 0.0);
  ASSERT_TRUE(c.has_value());
  EXPECT_NEAR(c->x, 639.5, 1e-9);
  EXPECT_NEAR(c->y, 359.5, 1e-9);
  // Table +x is image right, table +y is image up; 2.1 m away: 1000/2.1 px per m.
  auto px = ProjectPoint(k, pose, 1.1, 0.6, 0.0);
  auto py = ProjectPoint(k, pose, 1.0, 0.7, 0.0);
  EXPECT_NEAR(px->x - c->x, 100 / 2.1, 1e-9);
  EXPECT_NEAR(py->y - c->y, -100 / 2.1, 1e-9);
  // Yaw 180 turns the image around.
  CameraPose turned = pose;
  turned.yaw_deg = 180;
  auto t = ProjectPoint(k, turned, 1.1, 0.6, 0.0);
  EXPECT_NEAR(t->x - c->x, -100 / 2.1, 1e-9);
  // Behind the camera.
  EXPECT_FALSE(ProjectPoint(k, pose, 1.0, 0.6, 3.0).has_value());
}

}  // namespace
}  // namespace robotteam::vision
