// What the simulator's window shows and where: the geometry of the three level grids, the
// buttons and the material panel (hit-testing included), and the drawing of a Session into an
// image.
//
//   Layout layout(WorkspaceSpec::Default());
//   cv::Mat canvas;
//   Render(session, layout, Screen{.demonstrator = "alice", .notice = notice}, &canvas);
//   cv::imshow(kWindowTitle, canvas);                   // layout.width() x layout.height()
//   Hit hit = layout.HitTest(Point{x, y});               // a cell, a control, or nothing
//   if (hit.kind == Hit::Kind::kCell) session.Place(hit.cell);
//   Point undo = layout.ControlRect(Control::kUndo)->center();   // where a script clicks
//
// The levels stand side by side, level 0 on the left, each a rows x cols grid seen from above
// with row 0 at the top. Target cells still to build are ghosts (grey, the block's outline and
// symbol); placed blocks are solid (a cube a square, a cylinder a circle, other types a
// triangle) with the step that placed them. The geometry depends only on the workspace's
// sizes and block types, never on the session, so a click means the same thing in every state
// of the program. This header needs no OpenCV; Render's canvas is a cv::Mat (CV_8UC3, BGR).
// Layout is an immutable value; Render only reads the session.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "clients/simulator/simulator_model.h"
#include "core/workspace.h"

namespace cv {
class Mat;
}

namespace robotteam::simulator {

// The window's title (scripts and xdotool find the window by it).
inline constexpr const char* kWindowTitle = "robotteam simulator";

struct Point {
  int x = 0;
  int y = 0;
  friend bool operator==(const Point&, const Point&) = default;
};

struct Rect {
  int x = 0;
  int y = 0;
  int width = 0;
  int height = 0;
  bool Contains(Point p) const {
    return p.x >= x && p.x < x + width && p.y >= y && p.y < y + height;
  }
  Point center() const { return Point{x + width / 2, y + height / 2}; }
};

// The on-screen buttons. kMode designs (in build mode) or starts building (in design mode);
// kReset resets the build (in build mode) or clears the draft (in design mode); the material
// buttons act on one block type.
enum class Control {
  kBlockType,
  kUndo,
  kReset,
  kSubmit,
  kMode,
  kPrevious,
  kNext,
  kMaterialLess,
  kMaterialMore,
};

// A control's name in input scripts and --print-layout: "type", "undo", "reset", "submit",
// "mode", "prev", "next", "less", "more".
std::string_view ControlName(Control control);
std::optional<Control> ControlByName(std::string_view name);

struct Button {
  Control control;
  int block = -1;  // the block type of a material button; -1 for the others
  Rect rect;
};

struct Hit {
  enum class Kind { kNothing, kCell, kButton };
  Kind kind = Kind::kNothing;
  Cell cell;      // when kCell
  Button button;  // when kButton
};

class Layout {
 public:
  explicit Layout(const WorkspaceSpec& spec);

  int width() const { return width_; }
  int height() const { return height_; }
  int cell_size() const { return kCellSize; }

  // The square of a cell. Precondition: the spec Contains(cell).
  Rect CellRect(const Cell& cell) const;
  // The whole grid of one level.
  Rect LevelRect(int level) const;
  const std::vector<Button>& buttons() const { return buttons_; }
  // The rectangle of a control (of `block`'s row for the material buttons); nullopt for a
  // material control without a valid block.
  std::optional<Rect> ControlRect(Control control, int block = -1) const;
  // Where the header, the material panel and the message lines go.
  Rect header_rect() const { return header_; }
  Rect material_rect() const { return material_; }
  Rect message_rect() const { return message_; }

  // What is under window pixel `p`.
  Hit HitTest(Point p) const;

 private:
  static constexpr int kCellSize = 48;
  static constexpr int kMargin = 20;
  static constexpr int kLevelGap = 32;

  WorkspaceSpec spec_;
  int width_ = 0;
  int height_ = 0;
  int grid_top_ = 0;
  Rect header_;
  Rect material_;
  Rect message_;
  std::vector<Button> buttons_;
};

// What the window shows beyond the session itself.
struct Notice {
  enum class Kind { kInfo, kRefused, kSuccess };
  Kind kind = Kind::kInfo;
  std::string text;
};
struct Screen {
  std::string demonstrator;  // "" shows "(none: --demonstrator NAME)"
  std::string store;         // the store's address
  Notice notice;
};

// Draws the whole window into *canvas (reallocated to layout.width() x layout.height(), BGR).
void Render(const Session& session, const Layout& layout, const Screen& screen, cv::Mat* canvas);

}  // namespace robotteam::simulator
