// The overhead camera's figures: localization accuracy over random layouts and camera poses,
// detection rate under noise and blur, and time per 1280x720 frame (one thread).
//
//   vision_benchmark [--frames N] [--grid-frames N] [--timing-frames N] [--level-frames N]
//                    [--seed S] [--levels-only] [--timing-only] [--write-frame PATH]
//
// --write-frame renders the timing section's first frame (seed S) to PATH (PNG or JPEG) and exits:
// a real 1280x720 image for timing `rtctl camera locate` as a whole process.
//
// Prints Markdown tables (docs/benchmarks.md holds a run). Errors are against the scene's
// ground truth; only markers the scene shows (not covered by a block above) count.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <map>
#include <optional>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/vision/default_workspace.h"
#include "core/vision/locator.h"
#include "core/vision/scene.h"

namespace rv = robotteam::vision;

namespace {

struct Stats {
  std::vector<double> v;
  void Add(double x) { v.push_back(x); }
  double Mean() const {
    double s = 0;
    for (double x : v) s += x;
    return v.empty() ? 0 : s / v.size();
  }
  double Pct(double p) const {
    if (v.empty()) return 0;
    std::vector<double> s = v;
    std::sort(s.begin(), s.end());
    const std::size_t i = std::min(s.size() - 1, static_cast<std::size_t>(std::ceil(p * s.size())) - 1);
    return s[i];
  }
  double Max() const { return v.empty() ? 0 : *std::max_element(v.begin(), v.end()); }
};

struct Instant {
  std::chrono::steady_clock::time_point wall;
  double cpu_ms;
};
Instant Now() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return {std::chrono::steady_clock::now(), t.tv_sec * 1e3 + t.tv_nsec / 1e6};
}
struct Timing {
  Stats wall, cpu;
  void Add(const Instant& a, const Instant& b) {
    wall.Add(std::chrono::duration<double, std::milli>(b.wall - a.wall).count());
    cpu.Add(b.cpu_ms - a.cpu_ms);
  }
};

struct Tally {
  Stats pos_mm, head_deg;
  int expected = 0, found = 0, frames = 0, rejected = 0;
  // Markers reported that the scene does not show, or reported more than 2 cm from where their
  // id is (a misread id).
  int false_markers = 0;
};

double AngleDiff(double a, double b) {
  double d = std::fmod(std::abs(a - b), 360.0);
  return d > 180 ? 360 - d : d;
}

std::string Kind(const rv::Scene& s, int id) {
  for (const auto& r : s.reference_markers) {
    if (r.id == id) return "reference";
  }
  for (const auto& r : s.robots) {
    if (r.id == id) return "robot";
  }
  for (const auto& b : s.blocks) {
    if (b.id == id) return b.shape == rv::BlockShape::kCube ? "cube" : "cylinder";
  }
  for (const auto& m : s.reference_markers) {
    if (m.id == id) return "flat";
  }
  return "other";
}

// Renders and localizes one frame; adds to `all` and to `by_kind`. `only` (when not empty) are
// the ids scored.
void RunFrame(rv::Renderer& renderer, const rv::Scene& scene, const rv::RenderOptions& opt,
              const rv::Locator& locator, Tally* all, std::map<std::string, Tally>* by_kind,
              bool pass_heights, const std::vector<int>& only = {}) {
  rv::Image frame = renderer.Render(scene, opt);
  rv::LocateOptions lo;
  std::vector<rv::TruthMarker> truth = rv::SceneMarkers(scene);
  if (!only.empty()) {
    std::erase_if(truth, [&](const rv::TruthMarker& t) {
      return std::find(only.begin(), only.end(), t.id) == only.end();
    });
  }
  if (pass_heights) {
    for (const rv::TruthMarker& t : truth) lo.height_by_id[t.id] = t.z;
  }
  all->frames++;
  auto r = locator.Locate(frame, lo);
  for (const rv::TruthMarker& t : truth) {
    all->expected++;
    Tally* k = by_kind ? &(*by_kind)[Kind(scene, t.id)] : nullptr;
    if (k) k->expected++;
    if (!r.ok()) continue;
    const rv::LocatedMarker* m = r->Find(t.id);
    if (m == nullptr) continue;
    const double e = std::hypot(m->x - t.x, m->y - t.y) * 1000;
    const double h = AngleDiff(m->heading_deg, t.heading_deg);
    all->found++;
    all->pos_mm.Add(e);
    all->head_deg.Add(h);
    if (k) {
      k->found++;
      k->pos_mm.Add(e);
      k->head_deg.Add(h);
    }
  }
  if (!r.ok()) {
    all->rejected++;
    return;
  }
  const std::vector<rv::TruthMarker> every = rv::SceneMarkers(scene);
  for (const rv::LocatedMarker& m : r->markers) {
    bool shown = false, scored = only.empty();
    for (const rv::TruthMarker& t : every) {
      if (t.id != m.id) continue;
      // An unscored marker (the homography's raised ones) only has to exist.
      shown = shown || std::hypot(m.x - t.x, m.y - t.y) < 0.02 ||
              std::find(only.begin(), only.end(), t.id) == only.end();
      scored = true;
    }
    if (!shown || !scored) {
      all->false_markers++;
      if (std::getenv("VISION_BENCHMARK_VERBOSE") != nullptr) {
        std::fprintf(stderr, "false marker: id %d at (%.4f, %.4f) z %.3f, seed %llu;", m.id, m.x,
                     m.y, m.z, static_cast<unsigned long long>(opt.seed));
        for (const rv::TruthMarker& t : every) {
          if (t.id == m.id) std::fprintf(stderr, " truth (%.4f, %.4f) z %.3f", t.x, t.y, t.z);
        }
        for (const rv::SceneBlock& b : scene.blocks) {
          if (b.id == m.id) std::fprintf(stderr, " block level %d at (%.4f, %.4f)", b.level, b.x, b.y);
        }
        std::fprintf(stderr, "\n");
      }
    }
  }
}

// The markers file a user would write for `scene`: dictionary, and each reference's id, centre
// and size, no heading.
rv::MarkersConfig ConfigFor(const rv::Scene& scene) {
  rv::MarkersConfig c = rv::MarkersConfig::Default();
  c.dictionary = scene.dictionary;
  for (rv::ReferenceMarker& r : c.references) {
    for (const rv::SceneMarker& m : scene.reference_markers) {
      if (m.id == r.id) r.side = m.side;
    }
    r.heading_deg.reset();
  }
  return c;
}

// The harder levels: references taped at random headings (and a markers file without them),
// stronger blur, smaller markers, bigger references, another dictionary, lens distortion.
void RunLevels(long frames, std::uint64_t seed) {
  const rv::CameraIntrinsics k = rv::DefaultIntrinsics();
  rv::CameraIntrinsics kd = k;
  kd.distortion = {-0.25, 0.08, 0.0008, -0.0005, 0.0};
  struct Level {
    const char* name;
    rv::RandomSceneOptions scene;
    double blur;
    const rv::CameraIntrinsics* render_k;
    bool calibrated;
    bool flat_only;  // score only the markers on the table (the homography's plane)
  };
  rv::RandomSceneOptions random_refs;
  random_refs.random_reference_headings = true;
  random_refs.flat_markers = 4;
  rv::RandomSceneOptions small = random_refs;
  small.marker_scale = 0.75;
  rv::RandomSceneOptions big_refs = random_refs;
  big_refs.reference_side = 0.10;
  big_refs.dictionary = "DICT_5X5_100";
  const Level levels[] = {
      {"pnp, blur 0.6", random_refs, 0.6, &k, true, false},
      {"pnp, blur 1.0", random_refs, 1.0, &k, true, false},
      {"pnp, blur 1.5", random_refs, 1.5, &k, true, false},
      {"pnp, blur 2.0", random_refs, 2.0, &k, true, false},
      {"pnp, markers 0.75x, blur 1.0", small, 1.0, &k, true, false},
      {"pnp, 10 cm references, DICT_5X5_100, blur 1.0", big_refs, 1.0, &k, true, false},
      {"pnp, lens k1 = -0.25 + calibration, blur 1.0", random_refs, 1.0, &kd, true, false},
      {"homography, markers on the table, blur 1.0", random_refs, 1.0, &k, false, true},
      {"homography, lens k1 = -0.25, no calibration, markers on the table", random_refs, 1.0,
       &kd, false, true},
  };
  std::printf("## Harder levels: references at random headings, %ld frames per level\n\n", frames);
  std::printf(
      "Each frame: a random layout (2 robots, 12 blocks in stacks of 1-3, 4 loose 5 cm markers "
      "flat on the table), every reference marker at its own random heading, a markers file "
      "without headings; camera pose, noise (sigma 2) and lighting as above. pnp levels are "
      "given the blocks' true heights. False: markers reported that the scene does not show (or "
      "2 cm and more from their id's place).\n\n");
  std::printf(
      "| level | frames rejected | markers shown | found | blocks found | false | pos p95 mm | "
      "pos max mm | heading p95 deg |\n|---|---|---|---|---|---|---|---|---|\n");
  rv::Renderer renderer, renderer_d;
  for (const Level& level : levels) {
    Tally all;
    std::map<std::string, Tally> by_kind;
    std::optional<rv::Locator> locator;
    for (long f = 0; f < frames; ++f) {
      const std::uint64_t s = seed * 424243ULL + static_cast<std::uint64_t>(f);
      rv::Scene scene = rv::RandomScene(s, level.scene);
      if (!locator) {
        auto l = level.calibrated ? rv::Locator::Create(ConfigFor(scene), *level.render_k)
                                  : rv::Locator::Create(ConfigFor(scene));
        if (!l.ok()) {
          std::fprintf(stderr, "%s: %s\n", level.name, l.status().ToString().c_str());
          return;
        }
        locator.emplace(std::move(*l));
      }
      rv::RenderOptions opt;
      opt.intrinsics = *level.render_k;
      rv::RandomPoseOptions po;
      po.reference_side = level.scene.reference_side;
      po.rotated_references = true;
      opt.pose = rv::RandomCameraPose(s, po, *level.render_k);
      opt.noise_sigma = 2;
      opt.blur_sigma = level.blur;
      opt.contrast = 0.85 + 0.3 * ((s * 7919) % 100) / 100.0;
      opt.brightness = -15 + 30 * ((s * 104729) % 100) / 100.0;
      opt.gradient = 0.3 * ((s * 31) % 100) / 100.0;
      opt.gradient_angle_deg = static_cast<double>((s * 37) % 360);
      opt.seed = s;
      std::vector<int> only;
      if (level.flat_only) {
        for (const rv::SceneMarker& m : scene.reference_markers) only.push_back(m.id);
      }
      RunFrame(level.render_k->distortion.empty() ? renderer : renderer_d, scene, opt, *locator,
               &all, &by_kind, level.calibrated, only);
    }
    const Tally& cube = by_kind["cube"];
    const Tally& cyl = by_kind["cylinder"];
    const int blocks_shown = cube.expected + cyl.expected;
    char blocks[32] = "-";  // not scored
    if (blocks_shown > 0) {
      std::snprintf(blocks, sizeof blocks, "%.2f %%", 100.0 * (cube.found + cyl.found) / blocks_shown);
    }
    std::printf("| %s | %d of %d | %d | %.2f %% | %s | %d | %.2f | %.2f | %.3f |\n", level.name,
                all.rejected, all.frames, all.expected, 100.0 * all.found / std::max(1, all.expected),
                blocks, all.false_markers, all.pos_mm.Pct(0.95), all.pos_mm.Max(),
                all.head_deg.Pct(0.95));
    std::fflush(stdout);
  }
  std::printf("\n");
}

void PrintAccuracyRow(const char* name, const Tally& t) {
  std::printf("| %s | %d | %.2f %% | %.2f | %.2f | %.2f | %.3f | %.3f | %.3f |\n", name,
              t.expected, 100.0 * t.found / std::max(1, t.expected), t.pos_mm.Mean(),
              t.pos_mm.Pct(0.95), t.pos_mm.Max(), t.head_deg.Mean(), t.head_deg.Pct(0.95),
              t.head_deg.Max());
}

void AccuracyHeader() {
  std::printf(
      "| markers | seen in truth | detected | pos mean mm | pos p95 mm | pos max mm | heading "
      "mean deg | heading p95 deg | heading max deg |\n|---|---|---|---|---|---|---|---|---|\n");
}

long Arg(int argc, char** argv, const char* name, long def) {
  for (int i = 1; i + 1 < argc; ++i) {
    if (std::strcmp(argv[i], name) == 0) return std::atol(argv[i + 1]);
  }
  return def;
}

}  // namespace

int main(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--help") == 0) {
      std::printf(
          "vision_benchmark [--frames N=200] [--grid-frames N=20] [--timing-frames N=100] "
          "[--level-frames N=100] [--seed S=1] [--levels-only] [--timing-only] "
          "[--write-frame PATH]\n");
      return 0;
    }
  }
  const long frames = Arg(argc, argv, "--frames", 200);
  const long grid_frames = Arg(argc, argv, "--grid-frames", 20);
  const long timing_frames = Arg(argc, argv, "--timing-frames", 100);
  const std::uint64_t seed = static_cast<std::uint64_t>(Arg(argc, argv, "--seed", 1));
  const long level_frames = Arg(argc, argv, "--level-frames", 100);
  cv::setNumThreads(1);
  bool levels_only = false, timing_only = false;
  std::string write_frame;
  for (int i = 1; i < argc; ++i) {
    levels_only = levels_only || std::strcmp(argv[i], "--levels-only") == 0;
    timing_only = timing_only || std::strcmp(argv[i], "--timing-only") == 0;
    if (std::strcmp(argv[i], "--write-frame") == 0 && i + 1 < argc) write_frame = argv[i + 1];
  }
  if (!write_frame.empty()) {
    const std::uint64_t s = seed * 55555ULL;
    rv::RenderOptions opt;
    opt.pose = rv::RandomCameraPose(s);
    opt.noise_sigma = 2;
    opt.blur_sigma = 0.6;
    opt.seed = s;
    robotteam::Status w = rv::SaveImage(rv::Renderer().Render(rv::RandomScene(s), opt), write_frame);
    if (!w.ok()) {
      std::fprintf(stderr, "%s\n", w.ToString().c_str());
      return 1;
    }
    return 0;
  }
  if (levels_only) {
    RunLevels(level_frames, seed);
    return 0;
  }

  rv::Renderer renderer;
  const rv::CameraIntrinsics k = rv::DefaultIntrinsics();
  rv::CameraIntrinsics kd = k;  // a moderately distorted lens
  kd.distortion = {-0.25, 0.08, 0.0008, -0.0005, 0.0};
  auto pnp = rv::Locator::Create(rv::MarkersConfig::Default(), k);
  auto pnp_d = rv::Locator::Create(rv::MarkersConfig::Default(), kd);
  auto homo = rv::Locator::Create(rv::MarkersConfig::Default(), std::nullopt);
  if (!pnp.ok() || !pnp_d.ok() || !homo.ok()) {
    std::fprintf(stderr, "cannot create the locators\n");
    return 1;
  }

  if (!timing_only) {
    std::printf("## Accuracy: %ld random layouts and camera poses (seed %llu)\n\n", frames,
                static_cast<unsigned long long>(seed));
    std::printf(
        "Each frame: a random layout (2 robots, 12 blocks in stacks of 1-3, cubes and cylinders), "
        "a random camera pose (2.1 +- 0.05 m high, +-3 cm, pitch/roll +-2 deg, yaw +-2 deg or "
        "reversed), noise sigma 2, blur sigma 0.6, random brightness/contrast/gradient. Heights: "
        "the block's true level is given per frame (LocateOptions), as the gateway does.\n\n");
    struct Case {
      const char* name;
      const rv::Locator* locator;
      const rv::CameraIntrinsics* k;
      bool heights;
    };
    const Case cases[] = {{"pnp, no distortion", &*pnp, &k, true},
                          {"pnp, distorted lens (k1 = -0.25) + calibration", &*pnp_d, &kd, true},
                          {"pnp, block heights from the default config (level 0)", &*pnp, &k, false},
                          {"homography (no intrinsics, plane z = 0)", &*homo, &k, false}};
    for (const Case& c : cases) {
      Tally all;
      std::map<std::string, Tally> by_kind;
      for (long f = 0; f < frames; ++f) {
        const std::uint64_t s = seed * 1000003ULL + static_cast<std::uint64_t>(f);
        rv::Scene scene = rv::RandomScene(s);
        rv::RenderOptions opt;
        opt.intrinsics = *c.k;
        opt.pose = rv::RandomCameraPose(s, {}, *c.k);
        opt.noise_sigma = 2;
        opt.blur_sigma = 0.6;
        opt.contrast = 0.85 + 0.3 * ((s * 7919) % 100) / 100.0;
        opt.brightness = -15 + 30 * ((s * 104729) % 100) / 100.0;
        opt.gradient = 0.3 * ((s * 31) % 100) / 100.0;
        opt.gradient_angle_deg = static_cast<double>((s * 37) % 360);
        opt.seed = s;
        RunFrame(renderer, scene, opt, *c.locator, &all, &by_kind, c.heights);
      }
      std::printf("### %s (%d frames rejected)\n\n", c.name, all.rejected);
      AccuracyHeader();
      PrintAccuracyRow("all", all);
      for (const char* kind : {"reference", "robot", "cube", "cylinder"}) {
        PrintAccuracyRow(kind, by_kind[kind]);
      }
      std::printf("\n");
    }

    RunLevels(level_frames, seed);

    std::printf("## Detection rate under noise and blur (pnp, %ld frames per cell)\n\n", grid_frames);
    std::printf(
        "Cell: detected / shown markers (all kinds), then p95 position error (mm) of the detected "
        "ones; rejected frames (fewer than 3 references) count as nothing detected.\n\n");
    const double noises[] = {0, 3, 6, 10, 16};
    const double blurs[] = {0, 0.8, 1.2, 1.6, 2.0};
    std::printf("| noise sigma \\ blur sigma |");
    for (double b : blurs) std::printf(" %.1f px |", b);
    std::printf("\n|---|");
    for (std::size_t i = 0; i < std::size(blurs); ++i) std::printf("---|");
    std::printf("\n");
    for (double n : noises) {
      std::printf("| %.0f |", n);
      for (double b : blurs) {
        Tally t;
        for (long f = 0; f < grid_frames; ++f) {
          const std::uint64_t s = seed * 7777777ULL + static_cast<std::uint64_t>(f);
          rv::Scene scene = rv::RandomScene(s);
          rv::RenderOptions opt;
          opt.pose = rv::RandomCameraPose(s);
          opt.noise_sigma = n;
          opt.blur_sigma = b;
          opt.seed = s;
          RunFrame(renderer, scene, opt, *pnp, &t, nullptr, true);
        }
        std::printf(" %.1f %% / %.2f mm |", 100.0 * t.found / std::max(1, t.expected),
                    t.pos_mm.Pct(0.95));
      }
      std::printf("\n");
    }

  }  // !timing_only

  std::printf("\n## Time per 1280x720 frame, one thread (cv::setNumThreads(1)), %ld frames\n\n",
              timing_frames);
  Timing render_ms, locate_ms, locate_d_ms, locate_h_ms, render_d_ms, locate_b_ms;
  rv::Renderer renderer_d;  // its own lens maps
  rv::Image frame, frame_d, frame_b;
  for (long f = 0; f < timing_frames; ++f) {
    const std::uint64_t s = seed * 55555ULL + static_cast<std::uint64_t>(f);
    rv::Scene scene = rv::RandomScene(s);
    rv::RenderOptions opt;
    opt.pose = rv::RandomCameraPose(s);
    opt.noise_sigma = 2;
    opt.blur_sigma = 0.6;
    opt.seed = s;
    auto t0 = Now();
    renderer.RenderInto(scene, opt, &frame);
    auto t1 = Now();
    auto r = pnp->Locate(frame);
    auto t2 = Now();
    auto rh = homo->Locate(frame);
    auto t3 = Now();
    opt.intrinsics = kd;
    renderer_d.RenderInto(scene, opt, &frame_d);
    auto t4 = Now();
    auto rd = pnp_d->Locate(frame_d);
    auto t5 = Now();
    opt.intrinsics = k;
    opt.blur_sigma = 1.5;
    renderer.RenderInto(scene, opt, &frame_b);
    auto t6 = Now();
    auto rb = pnp->Locate(frame_b);
    auto t7 = Now();
    (void)rb;
    locate_b_ms.Add(t6, t7);
    (void)r;
    (void)rh;
    (void)rd;
    render_ms.Add(t0, t1);
    render_d_ms.Add(t3, t4);
    locate_ms.Add(t1, t2);
    locate_h_ms.Add(t2, t3);
    locate_d_ms.Add(t4, t5);
  }
  // CPU time (this thread's) beside wall time: on a shared machine the wall time also counts the
  // waits for a core, the CPU time does not.
  std::printf(
      "| step | median ms | p95 ms | median CPU ms | p95 CPU ms | frames/s at the median CPU "
      "|\n|---|---|---|---|---|---|\n");
  auto row = [](const char* name, const Timing& t) {
    std::printf("| %s | %.2f | %.2f | %.2f | %.2f | %.1f |\n", name, t.wall.Pct(0.5),
                t.wall.Pct(0.95), t.cpu.Pct(0.5), t.cpu.Pct(0.95), 1000.0 / t.cpu.Pct(0.5));
  };
  row("render (noise 2, blur 0.6)", render_ms);
  row("render with lens distortion (maps cached)", render_d_ms);
  row("locate, pnp", locate_ms);
  row("locate, pnp with lens distortion", locate_d_ms);
  row("locate, homography (with the lens estimate)", locate_h_ms);
  row("locate, pnp, blur 1.5 (the sharpened passes run)", locate_b_ms);
  // The image files `rtctl camera locate` reads (libpng / libjpeg-turbo), on the last frame.
  Timing png_dec, jpeg_dec, png_enc;
  robotteam::StatusOr<std::string> png = rv::EncodePng(frame), jpeg = rv::EncodeJpeg(frame);
  for (long f = 0; f < timing_frames && png.ok() && jpeg.ok(); ++f) {
    auto t0 = Now();
    auto a = rv::DecodeImage(*png, "png");
    auto t1 = Now();
    auto b = rv::DecodeImage(*jpeg, "jpeg");
    auto t2 = Now();
    auto c = rv::EncodePng(frame);
    auto t3 = Now();
    (void)a;
    (void)b;
    (void)c;
    png_dec.Add(t0, t1);
    jpeg_dec.Add(t1, t2);
    png_enc.Add(t2, t3);
  }
  row("decode PNG (DecodeImage)", png_dec);
  row("decode JPEG, quality 95", jpeg_dec);
  row("encode PNG (EncodePng)", png_enc);
  return 0;
}
