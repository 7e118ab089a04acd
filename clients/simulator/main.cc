// simulator: the data-collection GUI. A person builds a target structure block by block in a
// window showing the workspace's levels side by side; the finished order goes to the store.
//
//   simulator --structures structures.jsonl --demonstrator alice --store 127.0.0.1:50051
//   simulator --grid 'xxxxx/x...x/xxxxx|o...o/...../o...o' --material 12,4 --demonstrator bob
//   simulator --design --demonstrator carol            # paint the target first
//   simulator --grid 'xo.../...../.....' --input-script demo.script --screenshot shot.png
//
// Exit codes: 0 quit (q, Esc, closing the window, or a script's quit); 1 no display, or the
// window or a screenshot failed; 2 bad flags or input files; 3 an input script's expect failed
// or its click could not be resolved. Every notice shown on screen is also printed on standard
// output ("simulator: Refused: ...") so a script or a person at a terminal can follow along.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/highgui.hpp>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "clients/simulator/simulator_app.h"
#include "clients/simulator/simulator_model.h"
#include "clients/simulator/simulator_view.h"
#include "clients/simulator/store_submitter.h"

namespace {

using namespace robotteam;
using namespace robotteam::simulator;
using Clock = std::chrono::steady_clock;

constexpr int kExitWindow = 1;
constexpr int kExitUsage = 2;
constexpr int kExitScript = 3;

void OnMouse(int event, int x, int y, int /*flags*/, void* data) {
  if (event == cv::EVENT_LBUTTONDOWN) static_cast<Controller*>(data)->Click(Point{x, y});
}

void PrintLayout(const Layout& layout, const WorkspaceSpec& spec) {
  printf("window %d %d\n", layout.width(), layout.height());
  for (int ci = 0; ci < spec.cell_count(); ++ci) {
    const Cell c = spec.CellAt(ci);
    const Point p = layout.CellRect(c).center();
    printf("cell %d %d %d %d %d\n", c.level, c.row, c.col, p.x, p.y);
  }
  for (const Button& b : layout.buttons()) {
    const Point p = b.rect.center();
    if (b.block >= 0) {
      printf("button %s %s %d %d\n", std::string(ControlName(b.control)).c_str(),
             spec.BlockName(b.block).c_str(), p.x, p.y);
    } else {
      printf("button %s %d %d\n", std::string(ControlName(b.control)).c_str(), p.x, p.y);
    }
  }
}

bool WriteImage(const std::string& path, const cv::Mat& image) {
  bool ok = false;
  try {
    // Best PNG compression: screenshots end up in the repository's docs.
    ok = cv::imwrite(path, image, {cv::IMWRITE_PNG_COMPRESSION, 9});
  } catch (const cv::Exception& e) {
    fprintf(stderr, "simulator: %s\n", e.what());
  }
  if (!ok) fprintf(stderr, "simulator: cannot write the screenshot %s\n", path.c_str());
  return ok;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"simulator: build structures block by block; the orders become demonstrations"};
  std::string grid;
  std::string structures_path;
  std::string material_text;
  std::string demonstrator;
  std::string script_path;
  std::string screenshot_path;
  bool design = false;
  bool print_layout = false;
  int step_ms = 80;
  StoreOptions store;
  double timeout_s = 5;

  auto* grid_opt = app.add_option("--grid", grid, "The target structure in the text form");
  app.add_option("--structures", structures_path,
                 "Targets to choose from (n / p): one grid a line, or JSONL with \"grid\"")
      ->excludes(grid_opt);
  app.add_flag("--design", design, "Start in design mode (paint the target, then b)");
  app.add_option(
      "--material", material_text,
      "Blocks in the material area per type, e.g. 10,6 (default: what the target needs)");
  app.add_option("--demonstrator", demonstrator,
                 "The person's name the demonstrations are stored under")
      ->envname("ROBOTTEAM_DEMONSTRATOR");
  app.add_option("--store", store.address, "The demonstration store's address")
      ->envname("ROBOTTEAM_STORE")
      ->capture_default_str();
  app.add_option("--token", store.token, "Bearer token")->envname("ROBOTTEAM_TOKEN");
  app.add_option("--tls-ca", store.tls_ca, "PEM CA bundle: use TLS and verify the store against it")
      ->envname("ROBOTTEAM_TLS_CA");
  app.add_option("--timeout", timeout_s, "Deadline of a submission, in seconds")
      ->capture_default_str();
  app.add_option(
      "--input-script", script_path,
      "Replay clicks and keys from FILE through the window's handlers (see docs/simulator.md)");
  app.add_option("--step-ms", step_ms, "Pause between input-script events, in ms")
      ->capture_default_str();
  app.add_option("--screenshot", screenshot_path, "Write the window's last image to FILE on exit");
  app.add_flag("--print-layout", print_layout,
               "Print the window size and the pixel centre of every cell and button, then exit");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help is a "parse error" with exit code 0; every real one is a usage error (exit 2).
    return app.exit(e) == 0 ? 0 : kExitUsage;
  }
  store.timeout = std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1000));

  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  std::vector<Target> targets;
  if (!grid.empty()) {
    StatusOr<Structure> s = Structure::ParseValid(spec, grid);
    if (!s.ok()) {
      fprintf(stderr, "simulator: --grid: %s\n", s.status().message().c_str());
      return kExitUsage;
    }
    targets.push_back(Target{"", std::move(*s)});
  } else if (!structures_path.empty()) {
    StatusOr<std::vector<Target>> read = ReadTargetsFile(structures_path, spec);
    if (!read.ok()) {
      fprintf(stderr, "simulator: --structures: %s\n", read.status().message().c_str());
      return kExitUsage;
    }
    targets = std::move(*read);
  }
  std::optional<std::vector<int>> material;
  if (!material_text.empty()) {
    StatusOr<std::vector<int>> m = ParseMaterial(spec, material_text);
    if (!m.ok()) {
      fprintf(stderr, "simulator: --material: %s\n", m.status().message().c_str());
      return kExitUsage;
    }
    material = *m;
  }
  std::vector<ScriptEvent> script;
  if (!script_path.empty()) {
    std::ifstream in(script_path);
    if (!in) {
      fprintf(stderr, "simulator: --input-script: cannot read %s\n", script_path.c_str());
      return kExitUsage;
    }
    StatusOr<std::vector<ScriptEvent>> parsed = ParseInputScript(in, script_path);
    if (!parsed.ok()) {
      fprintf(stderr, "simulator: --input-script: %s\n", parsed.status().message().c_str());
      return kExitUsage;
    }
    script = std::move(*parsed);
  }

  Session session(spec, std::move(targets), material);
  if (design) session.EnterDesign();
  Layout layout(spec);
  if (print_layout) {
    PrintLayout(layout, spec);
    return 0;
  }
  Controller controller(std::move(session), layout,
                        Screen{.demonstrator = demonstrator, .store = store.address},
                        MakeStoreSubmitter(store));

  // Without a display Qt aborts the process; say what to do instead.
  auto set = [](const char* name) { return getenv(name) != nullptr && *getenv(name) != '\0'; };
  if (!set("DISPLAY") && !set("WAYLAND_DISPLAY") && !set("QT_QPA_PLATFORM")) {
    fprintf(stderr,
            "simulator: no display: set DISPLAY, run it under xvfb-run -a, or set "
            "QT_QPA_PLATFORM=offscreen\n");
    return kExitWindow;
  }
  try {
    cv::namedWindow(kWindowTitle, cv::WINDOW_AUTOSIZE | cv::WINDOW_GUI_NORMAL);
  } catch (const cv::Exception& e) {
    fprintf(stderr, "simulator: cannot open a window (is DISPLAY set?): %s\n", e.what());
    return kExitWindow;
  }
  cv::setMouseCallback(kWindowTitle, OnMouse, &controller);

  cv::Mat canvas;
  int shown_version = -1;
  int exit_code = 0;
  size_t next_event = 0;
  // The first script event waits until the window has been mapped and drawn.
  Clock::time_point next_time = Clock::now() + std::chrono::milliseconds(300);
  auto redraw = [&] {
    if (controller.version() == shown_version) return;
    Render(controller.session(), controller.layout(), controller.screen(), &canvas);
    cv::imshow(kWindowTitle, canvas);
    if (shown_version < 0) printf("simulator: window %dx%d ready\n", canvas.cols, canvas.rows);
    printf("simulator: %s\n", controller.screen().notice.text.c_str());
    fflush(stdout);
    shown_version = controller.version();
  };

  while (!controller.quit_requested()) {
    redraw();
    const int key = cv::waitKey(15);
    if (key >= 0) controller.Key(key);
    // The window's close button: highgui reports it as no longer visible.
    if (cv::getWindowProperty(kWindowTitle, cv::WND_PROP_VISIBLE) < 1) break;
    if (next_event >= script.size() || Clock::now() < next_time) continue;

    const ScriptEvent& event = script[next_event++];
    next_time = Clock::now() + std::chrono::milliseconds(step_ms);
    switch (event.kind) {
      case ScriptEvent::Kind::kCell:
      case ScriptEvent::Kind::kClick:
      case ScriptEvent::Kind::kButton: {
        StatusOr<Point> p = ResolveClick(event, controller.layout(), spec);
        if (!p.ok()) {
          fprintf(stderr, "simulator: %s: %s\n", script_path.c_str(), p.status().message().c_str());
          exit_code = kExitScript;
          break;
        }
        // The same handler a real click reaches.
        OnMouse(cv::EVENT_LBUTTONDOWN, p->x, p->y, 0, &controller);
        break;
      }
      case ScriptEvent::Kind::kKey:
        controller.Key(event.key);
        break;
      case ScriptEvent::Kind::kWait:
        next_time = Clock::now() + std::chrono::milliseconds(event.millis);
        break;
      case ScriptEvent::Kind::kExpect:
        if (controller.screen().notice.text.find(event.text) == std::string::npos) {
          fprintf(stderr,
                  "simulator: %s: line %d: expected the notice to contain \"%s\", it is \"%s\"\n",
                  script_path.c_str(), event.line, event.text.c_str(),
                  controller.screen().notice.text.c_str());
          exit_code = kExitScript;
        }
        break;
      case ScriptEvent::Kind::kScreenshot:
        redraw();
        if (!WriteImage(event.text, canvas)) exit_code = kExitWindow;
        break;
      case ScriptEvent::Kind::kQuit:
        controller.Key('q');
        break;
    }
    if (exit_code != 0) break;
  }
  redraw();
  printf("simulator: quit\n");
  if (!screenshot_path.empty() && !WriteImage(screenshot_path, canvas) && exit_code == 0) {
    exit_code = kExitWindow;
  }
  cv::destroyAllWindows();
  return exit_code;
}
