#include "clients/simulator/simulator_view.h"

#include <algorithm>
#include <array>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace robotteam::simulator {
namespace {

struct ControlInfo {
  Control control;
  std::string_view name;
  int width;  // of its button, in pixels
};
constexpr std::array<ControlInfo, 9> kControls = {{
    {Control::kBlockType, "type", 180},
    {Control::kUndo, "undo", 90},
    {Control::kReset, "reset", 90},
    {Control::kSubmit, "submit", 100},
    {Control::kMode, "mode", 160},
    {Control::kPrevious, "prev", 90},
    {Control::kNext, "next", 90},
    {Control::kMaterialLess, "less", 28},
    {Control::kMaterialMore, "more", 28},
}};
constexpr int kButtonHeight = 32;
constexpr int kButtonGap = 8;
constexpr int kMaterialRow = 30;
constexpr int kMessageHeight = 84;

// Colours (BGR).
const cv::Scalar kBackground(246, 246, 246);
const cv::Scalar kInk(40, 40, 40);
const cv::Scalar kMuted(120, 120, 120);
const cv::Scalar kGridLine(200, 200, 200);
const cv::Scalar kCellEmpty(255, 255, 255);
const cv::Scalar kGhostFill(228, 228, 228);
const cv::Scalar kGhostLine(140, 140, 140);
const cv::Scalar kReady(90, 170, 90);  // a ghost that can be placed right now
const cv::Scalar kRefused(40, 40, 200);
const cv::Scalar kSuccess(40, 140, 40);
const cv::Scalar kButtonFill(232, 226, 218);
const cv::Scalar kButtonLine(150, 140, 130);
const cv::Scalar kDesignFill(200, 220, 235);  // the draft's cells in design mode
const cv::Scalar kCurrentRow(200, 240, 250);  // the current block type in the material panel
// One solid colour per block type (cube blue, cylinder orange, then others).
const std::array<cv::Scalar, 8> kBlockColours = {
    cv::Scalar(180, 110, 40),  cv::Scalar(40, 140, 230), cv::Scalar(120, 60, 160),
    cv::Scalar(60, 160, 120),  cv::Scalar(90, 90, 200),  cv::Scalar(160, 160, 60),
    cv::Scalar(100, 100, 100), cv::Scalar(60, 100, 160)};

constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

cv::Rect ToCv(const Rect& r) { return cv::Rect(r.x, r.y, r.width, r.height); }

void Text(cv::Mat& img, const std::string& text, int x, int baseline_y, double scale,
          const cv::Scalar& colour, int thickness = 1) {
  cv::putText(img, text, cv::Point(x, baseline_y), kFont, scale, colour, thickness, cv::LINE_AA);
}

// Text centred in a rectangle.
void CenteredText(cv::Mat& img, const std::string& text, const Rect& r, double scale,
                  const cv::Scalar& colour, int thickness = 1) {
  int base = 0;
  const cv::Size size = cv::getTextSize(text, kFont, scale, thickness, &base);
  Text(img, text, r.x + (r.width - size.width) / 2, r.y + (r.height + size.height) / 2, scale,
       colour, thickness);
}

// Shortens `text` with "..." until it fits `width` pixels.
std::string Fit(std::string text, int width, double scale) {
  int base = 0;
  while (text.size() > 4 && cv::getTextSize(text, kFont, scale, 1, &base).width > width) {
    text = text.substr(0, text.size() - 4) + "...";
  }
  return text;
}

// A block's shape inside `r`: a cube a square, a cylinder (seen from above) a circle, any
// other type a triangle. thickness < 0 fills it.
void Shape(cv::Mat& img, const WorkspaceSpec& spec, int block, const Rect& r, int inset,
           const cv::Scalar& colour, int thickness) {
  const std::string& name = spec.block_types()[static_cast<size_t>(block)].name;
  const cv::Rect inner(r.x + inset, r.y + inset, r.width - 2 * inset, r.height - 2 * inset);
  if (name == "CUBE") {
    cv::rectangle(img, inner, colour, thickness, cv::LINE_AA);
  } else if (name == "CYLINDER") {
    cv::circle(img, cv::Point(r.x + r.width / 2, r.y + r.height / 2), inner.width / 2, colour,
               thickness, cv::LINE_AA);
  } else {
    const std::vector<cv::Point> tri = {{inner.x + inner.width / 2, inner.y},
                                        {inner.x + inner.width, inner.y + inner.height},
                                        {inner.x, inner.y + inner.height}};
    if (thickness < 0) {
      cv::fillConvexPoly(img, tri, colour, cv::LINE_AA);
    } else {
      cv::polylines(img, tri, true, colour, thickness, cv::LINE_AA);
    }
  }
}

void DrawButton(cv::Mat& img, const Rect& r, const std::string& label, bool enabled) {
  cv::rectangle(img, ToCv(r), enabled ? kButtonFill : kBackground, cv::FILLED);
  cv::rectangle(img, ToCv(r), kButtonLine, 1);
  CenteredText(img, label, r, 0.45, enabled ? kInk : kMuted);
}

void DrawCell(cv::Mat& img, const Session& session, const Layout& layout, const Cell& cell) {
  const WorkspaceSpec& spec = session.spec();
  const Rect r = layout.CellRect(cell);
  const cv::Rect cr = ToCv(r);
  const std::optional<int> wanted = session.target().BlockAt(cell);
  const std::string symbol = wanted ? std::string(1, spec.block_types()[*wanted].symbol) : "";
  if (session.mode() == Mode::kDesign) {
    cv::rectangle(img, cr, wanted ? kDesignFill : kCellEmpty, cv::FILLED);
    if (wanted) {
      Shape(img, spec, *wanted, r, 8, kBlockColours[static_cast<size_t>(*wanted)], 2);
      CenteredText(img, symbol, r, 0.5, kInk);
      // A block with nothing beneath it: the reason StartBuilding would refuse, shown in place.
      if (cell.level > 0 && !session.target().BlockAt(Cell{cell.level - 1, cell.row, cell.col})) {
        cv::rectangle(img, cv::Rect(r.x + 2, r.y + 2, r.width - 4, r.height - 4), kRefused, 2);
      }
    }
  } else {
    const std::optional<int> built = session.state().built().BlockAt(cell);
    if (built) {
      cv::rectangle(img, cr, kCellEmpty, cv::FILLED);
      Shape(img, spec, *built, r, 5, kBlockColours[static_cast<size_t>(*built)], cv::FILLED);
      CenteredText(img, std::to_string(session.StepAt(cell)), r, 0.5, cv::Scalar(255, 255, 255), 1);
    } else if (wanted) {
      cv::rectangle(img, cr, kGhostFill, cv::FILLED);
      Shape(img, spec, *wanted, r, 8, kGhostLine, 1);
      CenteredText(img, symbol, r, 0.5, kGhostLine);
      if (session.state().CanApply(spec.ActionId(Action{cell, *wanted}))) {
        cv::rectangle(img, cv::Rect(r.x + 1, r.y + 1, r.width - 2, r.height - 2), kReady, 2);
      }
    } else {
      cv::rectangle(img, cr, kCellEmpty, cv::FILLED);
    }
  }
  cv::rectangle(img, cr, kGridLine, 1);
}

std::string ModeButtonLabel(const Session& s) {
  return s.mode() == Mode::kBuild ? "Design (d)" : "Start building (b)";
}

std::string HeaderLine(const Session& s) {
  if (s.mode() == Mode::kDesign) {
    return "DESIGN: click cells to paint the target (" + std::to_string(s.target().block_count()) +
           " blocks)";
  }
  std::string target = "target ";
  if (s.target_index() >= 0) {
    target += std::to_string(s.target_index() + 1) + " of " + std::to_string(s.targets().size());
    if (!s.target_label().empty()) target += " (" + s.target_label() + ")";
  } else {
    target += s.target_label();
  }
  return "BUILD: " + target + "   placed " + std::to_string(s.state().placed_count()) + " of " +
         std::to_string(s.target().block_count()) + (s.complete() ? "   COMPLETE" : "");
}

}  // namespace

std::string_view ControlName(Control control) {
  for (const ControlInfo& c : kControls) {
    if (c.control == control) return c.name;
  }
  return "?";
}

std::optional<Control> ControlByName(std::string_view name) {
  for (const ControlInfo& c : kControls) {
    if (c.name == name) return c.control;
  }
  return std::nullopt;
}

Layout::Layout(const WorkspaceSpec& spec) : spec_(spec) {
  const int level_width = spec.cols() * kCellSize;
  const int levels_width = spec.levels() * level_width + (spec.levels() - 1) * kLevelGap;
  int buttons_width = 0;
  for (const ControlInfo& c : kControls) {
    if (c.control != Control::kMaterialLess && c.control != Control::kMaterialMore) {
      buttons_width += c.width + kButtonGap;
    }
  }
  width_ = 2 * kMargin + std::max(levels_width, buttons_width - kButtonGap);
  header_ = Rect{kMargin, 8, width_ - 2 * kMargin, 48};
  grid_top_ = 84;  // the level labels sit in the 24 pixels above
  const int grid_bottom = grid_top_ + spec.rows() * kCellSize + 18;  // room for column numbers

  int x = kMargin;
  const int buttons_y = grid_bottom + 12;
  for (const ControlInfo& c : kControls) {
    if (c.control == Control::kMaterialLess || c.control == Control::kMaterialMore) continue;
    buttons_.push_back(Button{c.control, -1, Rect{x, buttons_y, c.width, kButtonHeight}});
    x += c.width + kButtonGap;
  }
  const int material_y = buttons_y + kButtonHeight + 12;
  material_ =
      Rect{kMargin, material_y, width_ - 2 * kMargin, 28 + kMaterialRow * spec.type_count()};
  for (int b = 0; b < spec.type_count(); ++b) {
    const int row_y = material_y + 28 + b * kMaterialRow + 2;
    buttons_.push_back(Button{Control::kMaterialLess, b, Rect{material_.x + 250, row_y, 28, 24}});
    buttons_.push_back(Button{Control::kMaterialMore, b, Rect{material_.x + 284, row_y, 28, 24}});
  }
  message_ =
      Rect{kMargin, material_.y + material_.height + 8, width_ - 2 * kMargin, kMessageHeight};
  height_ = message_.y + message_.height + 8;
}

Rect Layout::LevelRect(int level) const {
  const int level_width = spec_.cols() * kCellSize;
  return Rect{kMargin + level * (level_width + kLevelGap), grid_top_, level_width,
              spec_.rows() * kCellSize};
}

Rect Layout::CellRect(const Cell& cell) const {
  const Rect level = LevelRect(cell.level);
  return Rect{level.x + cell.col * kCellSize, level.y + cell.row * kCellSize, kCellSize, kCellSize};
}

std::optional<Rect> Layout::ControlRect(Control control, int block) const {
  for (const Button& b : buttons_) {
    if (b.control == control && b.block == block) return b.rect;
  }
  return std::nullopt;
}

Hit Layout::HitTest(Point p) const {
  for (int level = 0; level < spec_.levels(); ++level) {
    const Rect r = LevelRect(level);
    if (r.Contains(p)) {
      Hit hit;
      hit.kind = Hit::Kind::kCell;
      hit.cell = Cell{level, (p.y - r.y) / kCellSize, (p.x - r.x) / kCellSize};
      return hit;
    }
  }
  for (const Button& b : buttons_) {
    if (b.rect.Contains(p)) {
      Hit hit;
      hit.kind = Hit::Kind::kButton;
      hit.button = b;
      return hit;
    }
  }
  return Hit{};
}

void Render(const Session& session, const Layout& layout, const Screen& screen, cv::Mat* canvas) {
  const WorkspaceSpec& spec = session.spec();
  canvas->create(layout.height(), layout.width(), CV_8UC3);
  canvas->setTo(kBackground);
  cv::Mat& img = *canvas;

  // Header: what is going on, and who is demonstrating to which store.
  const Rect header = layout.header_rect();
  const std::string legend = session.mode() == Mode::kBuild
                                 ? "grey: to build   green edge: can go now   solid: placed (step)"
                                 : "red edge: nothing beneath it";
  int base = 0;
  const int legend_width = cv::getTextSize(legend, kFont, 0.4, 1, &base).width;
  Text(img, Fit(HeaderLine(session), header.width - legend_width - 16, 0.6), header.x,
       header.y + 18, 0.6, kInk, 1);
  Text(img, legend, header.x + header.width - legend_width, header.y + 18, 0.4, kMuted);
  const std::string who = "demonstrator: " +
                          (screen.demonstrator.empty() ? std::string("(none: --demonstrator NAME)")
                                                       : screen.demonstrator) +
                          "    store: " + screen.store +
                          "    placing: " + spec.BlockName(session.current_block());
  Text(img, Fit(who, header.width, 0.45), header.x, header.y + 42, 0.45, kMuted);

  // The level grids, side by side.
  for (int level = 0; level < spec.levels(); ++level) {
    const Rect r = layout.LevelRect(level);
    const std::string label = "Level " + std::to_string(level) +
                              (level == 0                   ? " (ground)"
                               : level == spec.levels() - 1 ? " (top)"
                                                            : "");
    Text(img, label, r.x, r.y - 8, 0.5, kInk);
    for (int row = 0; row < spec.rows(); ++row) {
      for (int col = 0; col < spec.cols(); ++col)
        DrawCell(img, session, layout, Cell{level, row, col});
    }
    cv::rectangle(img, ToCv(r), kMuted, 1);
    for (int col = 0; col < spec.cols(); ++col) {
      const Rect c = layout.CellRect(Cell{level, spec.rows() - 1, col});
      CenteredText(img, std::to_string(col), Rect{c.x, c.y + c.height, c.width, 16}, 0.35, kMuted);
    }
    if (level == 0) {
      for (int row = 0; row < spec.rows(); ++row) {
        const Rect c = layout.CellRect(Cell{0, row, 0});
        CenteredText(img, std::to_string(row), Rect{c.x - 16, c.y, 16, c.height}, 0.35, kMuted);
      }
    }
  }

  // Buttons.
  const bool build = session.mode() == Mode::kBuild;
  for (const Button& b : layout.buttons()) {
    switch (b.control) {
      case Control::kBlockType:
        DrawButton(img, b.rect, "Type: " + spec.BlockName(session.current_block()) + " (t)", true);
        break;
      case Control::kUndo:
        DrawButton(img, b.rect, "Undo (u)", build && !session.placements().empty());
        break;
      case Control::kReset:
        DrawButton(img, b.rect, build ? "Reset (r)" : "Clear (r)", true);
        break;
      case Control::kSubmit:
        DrawButton(img, b.rect, "Submit (s)", session.complete() && session.stored_name().empty());
        break;
      case Control::kMode:
        DrawButton(img, b.rect, ModeButtonLabel(session), true);
        break;
      case Control::kPrevious:
        DrawButton(img, b.rect, "< Prev (p)", !session.targets().empty());
        break;
      case Control::kNext:
        DrawButton(img, b.rect, "Next (n) >", !session.targets().empty());
        break;
      case Control::kMaterialLess:
        DrawButton(img, b.rect, "-", session.placements().empty());
        break;
      case Control::kMaterialMore:
        DrawButton(img, b.rect, "+", session.placements().empty());
        break;
    }
  }

  // The material area: how many of each type lie there, as a count and as little blocks.
  const Rect material = layout.material_rect();
  cv::rectangle(img, ToCv(material), kGridLine, 1);
  Text(img, "Material area (adjust with - and + before the first placement)", material.x + 8,
       material.y + 18, 0.45, kInk);
  const std::string shortfall = session.MaterialShortfall();
  for (int b = 0; b < spec.type_count(); ++b) {
    const Rect less = *layout.ControlRect(Control::kMaterialLess, b);
    const int y = less.y;
    const cv::Scalar colour = kBlockColours[static_cast<size_t>(b)];
    const bool current = b == session.current_block();
    // The type the next click places is the highlighted row.
    if (current)
      cv::rectangle(img, cv::Rect(material.x + 4, y - 2, 238, 28), kCurrentRow, cv::FILLED);
    Shape(img, spec, b, Rect{material.x + 8, y + 2, 20, 20}, 1, colour, cv::FILLED);
    Text(img,
         spec.BlockName(b) + ": " + std::to_string(session.material_left(b)) + " left of " +
             std::to_string(session.material_total(b)),
         material.x + 36, y + 17, 0.45, current ? kInk : kMuted);
    const int icons_x = less.x + 80;
    const int per_row = std::max(1, (material.x + material.width - icons_x - 60) / 16);
    const int left = std::max(0, session.material_left(b));
    for (int i = 0; i < std::min(left, per_row); ++i) {
      Shape(img, spec, b, Rect{icons_x + 16 * i, y + 5, 14, 14}, 0, colour, cv::FILLED);
    }
    if (left > per_row)
      Text(img, "+" + std::to_string(left - per_row), icons_x + 16 * per_row + 4, y + 17, 0.4,
           kMuted);
  }

  // Messages: the last notice, the stored demonstration, the shortfall, help.
  const Rect msg = layout.message_rect();
  const cv::Scalar notice_colour = screen.notice.kind == Notice::Kind::kRefused   ? kRefused
                                   : screen.notice.kind == Notice::Kind::kSuccess ? kSuccess
                                                                                  : kInk;
  Text(img, Fit(screen.notice.text, msg.width, 0.5), msg.x, msg.y + 16, 0.5, notice_colour);
  std::string status;
  if (!session.stored_name().empty()) {
    status = "Stored as " + session.stored_name();
  } else if (session.complete()) {
    status = "Complete: press s to submit it to the store";
  } else if (!shortfall.empty()) {
    status = "Warning: " + shortfall;
  } else if (!build) {
    Status valid = session.target().Validate();
    status = valid.ok() ? "The design is valid: press b to build it"
                        : "Not buildable yet: " + valid.message();
  }
  const cv::Scalar status_colour =
      !session.stored_name().empty()                                          ? kSuccess
      : (!shortfall.empty() || (!build && !session.target().Validate().ok())) ? kRefused
                                                                              : kInk;
  Text(img, Fit(status, msg.width, 0.5), msg.x, msg.y + 40, 0.5, status_colour);
  const std::string help = build ? "click a ghost cell to place  t type  u undo  r reset  s submit "
                                   " d design  n/p structure  q quit"
                                 : "click a cell to paint it (again to clear)  t type  r clear  b "
                                   "build  n/p structure  q quit";
  Text(img, Fit(help, msg.width, 0.42), msg.x, msg.y + 66, 0.42, kMuted);
}

}  // namespace robotteam::simulator
