// The simulator's behaviour between the window and the session: what a click, a key or a
// button does, the notice on screen, and submission through an injected Submitter (so the
// rules are tested without a window or a store). Also the input-script format that replays
// clicks and keys through the same handlers as real mouse events.
//
//   Controller app(std::move(session), Layout(spec), {.demonstrator = "alice"},
//                  [&](const Demonstration& d, const std::string& request_id) {
//                    return SubmitToStore(d, request_id);        // StatusOr<std::string> name
//                  });
//   app.Click(Point{x, y});      // a cell places (or paints), a button acts
//   app.Key('u');                // the same as the Undo button
//   if (app.quit_requested()) ...
//   app.screen().notice.text;    // "refused: CUBE at (level 1, ...): nothing beneath it yet"
//
//   StatusOr<std::vector<ScriptEvent>> script = ParseInputScript(in, "demo.script");
//
// Keys: t or space next block type (a type's symbol, e.g. x or o, selects it), u undo, r reset
// (clear in design mode), s submit, d design, b start building, n / p next / previous
// structure, - and + (or =) fewer / more of the current type in the material area, q or Esc
// quit. Not thread-safe: the window's event loop is its only caller.
#pragma once

#include <functional>
#include <istream>
#include <string>
#include <string_view>
#include <vector>

#include "clients/simulator/simulator_model.h"
#include "clients/simulator/simulator_view.h"
#include "core/demonstration.h"
#include "core/status.h"

namespace robotteam::simulator {

// Stores a finished demonstration and returns the stored name ("demonstrations/17"). The
// request id makes a retry idempotent; an error is shown on screen as it is.
using Submitter =
    std::function<StatusOr<std::string>(const Demonstration& demo, const std::string& request_id)>;

class Controller {
 public:
  // `screen` gives the demonstrator and the store address shown; its notice is replaced.
  Controller(Session session, Layout layout, Screen screen, Submitter submit);

  // A left click at window pixel `p`: a cell places a block (build mode) or paints it (design
  // mode); a button does what it says; elsewhere nothing.
  void Click(Point p);
  // A key as cv::waitKey returns it (the low byte); unknown keys are ignored.
  void Key(int key);
  // A button's action (what Click does on it).
  void Press(Control control, int block = -1);

  const Session& session() const { return session_; }
  const Layout& layout() const { return layout_; }
  const Screen& screen() const { return screen_; }
  bool quit_requested() const { return quit_; }
  // Bumped by every change of what the window shows, so the event loop redraws only then.
  int version() const { return version_; }

 private:
  void Submit();
  // The notice for the result of an action: `done` when OK, "refused: ..." otherwise.
  void Report(const Status& status, std::string done);
  void Refuse(const Status& status);
  void Inform(std::string text, Notice::Kind kind = Notice::Kind::kInfo);

  Session session_;
  Layout layout_;
  Screen screen_;
  Submitter submit_;
  bool quit_ = false;
  int version_ = 0;
};

// One step of an input script. Lines (blank lines and '#' comments skipped):
//   cell LEVEL ROW COL     click the centre of that cell
//   click X Y              click window pixel (X, Y)
//   button NAME [BLOCK]    click a button (ControlName: type, undo, reset, submit, mode, prev,
//                          next, less, more; less and more take a block type name)
//   key K                  a key: one character, or space, esc, enter
//   wait MS                pause, e.g. for a person watching (0..60000)
//   expect TEXT            the notice on screen must contain TEXT, else the simulator exits 3
//   screenshot FILE        write the window's image (PNG by extension)
//   quit                   end the program (as the q key)
struct ScriptEvent {
  enum class Kind { kCell, kClick, kButton, kKey, kWait, kExpect, kScreenshot, kQuit };
  Kind kind = Kind::kQuit;
  int line = 0;       // 1-based, for messages
  Cell cell;          // kCell
  Point point;        // kClick
  Control control{};  // kButton
  std::string block;  // kButton: the material button's block type name
  int key = 0;        // kKey
  int millis = 0;     // kWait
  std::string text;   // kExpect, kScreenshot
};

// Parses a whole script. INVALID_ARGUMENT "NAME: line 4: unknown command \"tap\"" and the like
// for a bad line (nothing is run). Cells and block names are checked against the layout when
// the event is resolved (ResolveClick), so a script is independent of the workspace.
StatusOr<std::vector<ScriptEvent>> ParseInputScript(std::istream& in, std::string_view name);

// The window pixel a kCell, kClick or kButton event clicks. INVALID_ARGUMENT "line 4: (level 3,
// row 0, col 0) is outside the workspace" or "line 5: unknown block type \"SPHERE\"".
StatusOr<Point> ResolveClick(const ScriptEvent& event, const Layout& layout,
                             const WorkspaceSpec& spec);

}  // namespace robotteam::simulator
