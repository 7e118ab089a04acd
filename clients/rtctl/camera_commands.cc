// rtctl's camera commands: `camera frame` (the gateway's latest frame) and `camera locate` (the
// markers of an image file, with no service: core/vision/locate_tool.h).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <fstream>

#include "clients/rtctl/rtctl.h"
#include "core/vision/locate_tool.h"

namespace robotteam::rtctl {
namespace {

struct FrameFlags {
  std::string out;
  bool annotate = false;
};

struct LocateFlags {
  std::string image, markers, calibration, annotate;
};

Result CameraFrame(const Client& client, const std::string& out, bool annotate) {
  v1::GetCameraFrameRequest request;
  request.set_annotate(annotate);
  v1::CameraFrame frame;
  if (Result r = client.Call(&v1::RobotGateway::Stub::GetCameraFrame, request, &frame, "camera frame")) {
    return r;
  }
  std::ofstream file(out, std::ios::binary | std::ios::trunc);
  file.write(frame.png().data(), static_cast<std::streamsize>(frame.png().size()));
  if (!file) return Failure{kInvalid, "cannot write " + out};
  fprintf(stderr, "camera frame %dx%d written to %s\n", frame.width(), frame.height(), out.c_str());
  return std::nullopt;
}

// Localises the markers of an image file (no service needed): a fixed point of docs/design.md.
Result Locate(const Client& client, const std::string& image, const std::string& markers,
              const std::string& calibration, const std::string& annotate) {
  StatusOr<vision::LocateFileResult> r = vision::LocateImageFile(image, markers, calibration);
  if (!r.ok()) return Fail(r.status(), image);
  if (!annotate.empty()) {
    if (Status s = vision::WriteAnnotatedImage(r->image, r->localization, annotate); !s.ok()) {
      return Fail(s, "--annotate");
    }
    fprintf(stderr, "annotated image written to %s\n", annotate.c_str());
  }
  if (client.globals().json) {
    printf("%s\n", vision::LocalizationToJson(r->localization).c_str());
    return std::nullopt;
  }
  printf("%s: %d reference markers seen, %s\n", image.c_str(), r->localization.references_seen,
         r->localization.method.c_str());
  for (const auto& m : r->localization.markers) {
    printf("  id %-3d %s x %.4f m  y %.4f m  heading %7.2f deg  (z %.3f m)\n", m.id,
           m.reference ? "ref " : "    ", m.x, m.y, m.heading_deg, m.z);
  }
  return std::nullopt;
}

}  // namespace

void AddCameraCommands(CLI::App& app, Runner& run) {
  FrameFlags& ff = run.KeepFlags<FrameFlags>();
  auto* camera = app.add_subcommand("camera", "The overhead camera");
  camera->require_subcommand(1);
  auto* frame = camera->add_subcommand("frame", "Save the camera's latest frame as PNG");
  frame->add_option("--out", ff.out, "PNG file")->required();
  frame->add_flag("--annotate", ff.annotate, "Draw the detected markers and the map");
  run.Bind(frame, [&run, &ff] { return CameraFrame(run.client, ff.out, ff.annotate); });
  LocateFlags& lf = run.KeepFlags<LocateFlags>();
  auto* locate = camera->add_subcommand("locate", "Find the markers of an image and their table positions");
  locate->add_option("image", lf.image, "Image file (PNG or JPEG)")->required();
  locate->add_option("--markers", lf.markers,
                     "Markers file (JSON: dictionary, reference markers); default: the default workspace");
  locate->add_option("--calibration", lf.calibration,
                     "OpenCV YAML camera calibration (without it: a homography on the table plane)");
  locate->add_option("--annotate", lf.annotate, "Also write the image with what was found drawn on it");
  run.Bind(locate, [&run, &lf] {
    return Locate(run.client, lf.image, lf.markers, lf.calibration, lf.annotate);
  });
}

}  // namespace robotteam::rtctl
