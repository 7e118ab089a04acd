#include "clients/simulator/simulator_app.h"

#include <charconv>
#include <sstream>
#include <utility>

namespace robotteam::simulator {
namespace {

bool ParseInt(std::string_view text, int* out) {
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), *out);
  return !text.empty() && error == std::errc() && end == text.data() + text.size();
}

}  // namespace

Controller::Controller(Session session, Layout layout, Screen screen, Submitter submit)
    : session_(std::move(session)),
      layout_(std::move(layout)),
      screen_(std::move(screen)),
      submit_(std::move(submit)) {
  if (session_.mode() == Mode::kDesign) {
    Inform("Design a target: click cells to paint them, t switches the type, b starts building");
  } else {
    Inform("Build the target: click a grey ghost cell to place a block of the current type");
  }
}

void Controller::Inform(std::string text, Notice::Kind kind) {
  screen_.notice = Notice{kind, std::move(text)};
  ++version_;
}

void Controller::Refuse(const Status& status) {
  Inform("Refused: " + status.message(), Notice::Kind::kRefused);
}

void Controller::Report(const Status& status, std::string done) {
  if (status.ok()) {
    Inform(std::move(done));
  } else {
    Refuse(status);
  }
}

void Controller::Click(Point p) {
  const Hit hit = layout_.HitTest(p);
  switch (hit.kind) {
    case Hit::Kind::kNothing:
      return;
    case Hit::Kind::kButton:
      Press(hit.button.control, hit.button.block);
      return;
    case Hit::Kind::kCell:
      break;
  }
  const WorkspaceSpec& spec = session_.spec();
  const Action action{hit.cell, session_.current_block()};
  if (session_.mode() == Mode::kDesign) {
    Status s = session_.ToggleDesignCell(hit.cell);
    const bool filled = session_.target().BlockAt(hit.cell).has_value();
    Report(s, filled ? "Target: " + spec.Describe(action)
                     : "Target: cleared " + DescribeCell(hit.cell));
    return;
  }
  Status s = session_.Place(hit.cell);
  if (!s.ok()) return Refuse(s);
  std::string done = "Placed " + spec.Describe(action) + " (step " +
                     std::to_string(session_.placements().size()) + ")";
  if (session_.complete()) done += ": the structure is complete, press s to submit it";
  Inform(std::move(done), session_.complete() ? Notice::Kind::kSuccess : Notice::Kind::kInfo);
}

void Controller::Press(Control control, int block) {
  const WorkspaceSpec& spec = session_.spec();
  switch (control) {
    case Control::kBlockType:
      session_.NextBlock();
      Inform("Placing " + spec.BlockName(session_.current_block()));
      return;
    case Control::kUndo: {
      const std::vector<Action> before = session_.placements();
      Status s = session_.Undo();
      Report(s, s.ok() ? "Undone: " + spec.Describe(before.back()) : "");
      return;
    }
    case Control::kReset:
      if (session_.mode() == Mode::kDesign) {
        Report(session_.ClearDesign(), "Design cleared");
      } else {
        Report(session_.Reset(), "Reset: every placement removed");
      }
      return;
    case Control::kSubmit:
      Submit();
      return;
    case Control::kMode:
      if (session_.mode() == Mode::kBuild) {
        session_.EnterDesign();
        Inform("Design mode: click cells to paint the target, b starts building");
      } else {
        Status s = session_.StartBuilding();
        std::string done = "Building the designed structure";
        if (s.ok() && !session_.MaterialShortfall().empty()) {
          done += ". Warning: " + session_.MaterialShortfall();
        }
        Report(s, std::move(done));
      }
      return;
    case Control::kPrevious:
    case Control::kNext: {
      Status s = control == Control::kNext ? session_.NextTarget() : session_.PreviousTarget();
      std::string done;
      if (s.ok()) {
        done = "Target " + std::to_string(session_.target_index() + 1) + " of " +
               std::to_string(session_.targets().size());
        if (!session_.target_label().empty()) done += " (" + session_.target_label() + ")";
        if (!session_.MaterialShortfall().empty())
          done += ". Warning: " + session_.MaterialShortfall();
      }
      Report(s, std::move(done));
      return;
    }
    case Control::kMaterialLess:
    case Control::kMaterialMore: {
      if (!spec.IsValidBlock(block)) return;
      Status s = session_.AdjustMaterial(block, control == Control::kMaterialMore ? 1 : -1);
      Report(s, "Material area: " + std::to_string(session_.material_total(block)) + " " +
                    spec.BlockName(block));
      return;
    }
  }
}

void Controller::Key(int key) {
  switch (key) {
    case 't':
    case ' ':
      return Press(Control::kBlockType);
    case 'u':
      return Press(Control::kUndo);
    case 'r':
      return Press(Control::kReset);
    case 's':
      return Press(Control::kSubmit);
    case 'd':
      if (session_.mode() == Mode::kBuild) Press(Control::kMode);
      return;
    case 'b':
      if (session_.mode() == Mode::kDesign) Press(Control::kMode);
      return;
    case 'n':
      return Press(Control::kNext);
    case 'p':
      return Press(Control::kPrevious);
    case '-':
      return Press(Control::kMaterialLess, session_.current_block());
    case '+':
    case '=':
      return Press(Control::kMaterialMore, session_.current_block());
    case 'q':
    case 27:  // Esc
      quit_ = true;
      return;
    default:
      break;
  }
  if (key > 0 && key < 128) {
    if (std::optional<int> block = session_.spec().BlockBySymbol(static_cast<char>(key))) {
      session_.SelectBlock(*block);
      Inform("Placing " + session_.spec().BlockName(*block));
    }
  }
}

void Controller::Submit() {
  StatusOr<Demonstration> demo = session_.Finished(screen_.demonstrator);
  if (!demo.ok()) return Refuse(demo.status());
  if (!submit_) {
    return Inform("Not submitted: no store configured", Notice::Kind::kRefused);
  }
  StatusOr<std::string> name = submit_(*demo, session_.RequestId(*demo));
  if (!name.ok()) {
    // Shown as the store said it; pressing s again retries with the same request id.
    return Inform("Store error (press s to retry): " + name.status().ToString(),
                  Notice::Kind::kRefused);
  }
  session_.MarkStored(*name);
  Inform("Stored as " + *name + " (" + std::to_string(demo->actions.size()) + " placements by " +
             demo->demonstrator + ")",
         Notice::Kind::kSuccess);
}

StatusOr<std::vector<ScriptEvent>> ParseInputScript(std::istream& in, std::string_view name) {
  std::vector<ScriptEvent> events;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream words(line);
    std::string command;
    if (!(words >> command) || command[0] == '#') continue;
    const std::string where = std::string(name) + ": line " + std::to_string(n) + ": ";
    auto bad = [&](const std::string& why) { return Status::InvalidArgument(where + why); };
    std::vector<std::string> args;
    for (std::string w; words >> w;) args.push_back(w);
    ScriptEvent e;
    e.line = n;
    auto want_ints = [&](size_t count, std::vector<int>* out) -> Status {
      if (args.size() != count) {
        return bad(command + " takes " + std::to_string(count) + " numbers, got " +
                   std::to_string(args.size()));
      }
      for (const std::string& a : args) {
        int v = 0;
        if (!ParseInt(a, &v)) return bad("\"" + a + "\" is not a number");
        out->push_back(v);
      }
      return Status::Ok();
    };
    std::vector<int> ints;
    if (command == "cell") {
      RT_RETURN_IF_ERROR(want_ints(3, &ints));
      e.kind = ScriptEvent::Kind::kCell;
      e.cell = Cell{ints[0], ints[1], ints[2]};
    } else if (command == "click") {
      RT_RETURN_IF_ERROR(want_ints(2, &ints));
      e.kind = ScriptEvent::Kind::kClick;
      e.point = Point{ints[0], ints[1]};
    } else if (command == "button") {
      if (args.empty() || args.size() > 2)
        return bad("button takes a name and, for less/more, a block type");
      std::optional<Control> control = ControlByName(args[0]);
      if (!control) return bad("unknown button \"" + args[0] + "\"");
      const bool material =
          *control == Control::kMaterialLess || *control == Control::kMaterialMore;
      if (material != (args.size() == 2)) {
        return bad(material ? "button " + args[0] + " needs a block type, e.g. CUBE"
                            : "button " + args[0] + " takes no block type");
      }
      e.kind = ScriptEvent::Kind::kButton;
      e.control = *control;
      if (material) e.block = args[1];
    } else if (command == "key") {
      if (args.size() != 1) return bad("key takes one key");
      const std::string& k = args[0];
      if (k == "space") {
        e.key = ' ';
      } else if (k == "esc") {
        e.key = 27;
      } else if (k == "enter") {
        e.key = 13;
      } else if (k.size() == 1) {
        e.key = static_cast<unsigned char>(k[0]);
      } else {
        return bad("unknown key \"" + k + "\" (one character, space, esc or enter)");
      }
      e.kind = ScriptEvent::Kind::kKey;
    } else if (command == "wait") {
      RT_RETURN_IF_ERROR(want_ints(1, &ints));
      if (ints[0] < 0 || ints[0] > 60000)
        return bad("wait: " + args[0] + " is outside 0..60000 ms");
      e.kind = ScriptEvent::Kind::kWait;
      e.millis = ints[0];
    } else if (command == "expect" || command == "screenshot") {
      // The rest of the line, as written (messages contain spaces).
      const size_t at = line.find(command) + command.size();
      const size_t start = line.find_first_not_of(" \t", at);
      if (start == std::string::npos)
        return bad(command + " needs " + (command == "expect" ? "a text" : "a file"));
      e.kind = command == "expect" ? ScriptEvent::Kind::kExpect : ScriptEvent::Kind::kScreenshot;
      e.text = line.substr(start);
    } else if (command == "quit") {
      if (!args.empty()) return bad("quit takes nothing");
      e.kind = ScriptEvent::Kind::kQuit;
    } else {
      return bad("unknown command \"" + command +
                 "\" (cell, click, button, key, wait, expect, screenshot, quit)");
    }
    events.push_back(std::move(e));
  }
  if (in.bad()) return Status::InvalidArgument(std::string(name) + ": read error");
  return events;
}

StatusOr<Point> ResolveClick(const ScriptEvent& event, const Layout& layout,
                             const WorkspaceSpec& spec) {
  const std::string where = "line " + std::to_string(event.line) + ": ";
  switch (event.kind) {
    case ScriptEvent::Kind::kClick:
      return event.point;
    case ScriptEvent::Kind::kCell:
      if (!spec.Contains(event.cell)) {
        return Status::InvalidArgument(where + DescribeCell(event.cell) +
                                       " is outside the workspace");
      }
      return layout.CellRect(event.cell).center();
    case ScriptEvent::Kind::kButton: {
      int block = -1;
      if (!event.block.empty()) {
        std::optional<int> b = spec.BlockByName(event.block);
        if (!b)
          return Status::InvalidArgument(where + "unknown block type \"" + event.block + "\"");
        block = *b;
      }
      std::optional<Rect> r = layout.ControlRect(event.control, block);
      if (!r) return Status::InvalidArgument(where + "no such button");
      return r->center();
    }
    default:
      return Status::InvalidArgument(where + "not a click");
  }
}

}  // namespace robotteam::simulator
