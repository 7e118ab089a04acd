// TeamExecutor's manual mode (the AR tablet): one fetch or one placement at a time, each run to
// completion in simulated time, outside any run.
#include <functional>
#include <string>

#include "core/robots/team.h"
#include "core/state.h"

namespace robotteam::robots {

Status TeamExecutor::RunManual(const std::function<bool()>& done, const char* what) {
  const double until = time_ + 600.0;
  while (!done() && time_ < until && !estop_) Tick();
  if (estop_) return Status::Aborted(std::string(what) + ": emergency stop");
  if (!done()) return Status::DeadlineExceeded(std::string(what) + " did not finish in 600 s");
  return Status::Ok();
}

StatusOr<int> TeamExecutor::ManualFetch(int robot, int block_type) {
  if (estop_) return Status::FailedPrecondition("the emergency stop is latched; clear it first");
  if (run_ == RunState::kRunning) return Status::FailedPrecondition("a run is in progress");
  if (robot < 0 || robot >= kRobotCount) {
    return Status::InvalidArgument("robot " + std::to_string(robot) + " is not a mobile robot");
  }
  if (!config_.spec->IsValidBlock(block_type)) {
    return Status::InvalidArgument("block type " + std::to_string(block_type) + " unknown");
  }
  RobotRun& run = rr_[static_cast<size_t>(robot)];
  if (run.state == RobotState::kFault) {
    return Status::FailedPrecondition(RobotName(robot) + " has failed: " + run.fault_reason);
  }
  bool slot_free = false;
  for (int s = 0; s < static_cast<int>(UnloadingSlots().size()); ++s) slot_free = slot_free || traffic_.SlotUsable(s, robot);
  if (!slot_free) return Status::FailedPrecondition("every unloading slot holds a block");
  if (traffic_.ChooseBlock(robot, block_type, -1) < 0) {
    return Status::NotFound("no " + config_.spec->BlockName(block_type) +
                            " left in the material area (Restock adds blocks)");
  }
  Task t;
  t.index = static_cast<int>(tasks_.size());
  t.kind = TaskKind::kFetch;
  t.step = -1;
  t.action = Action{Cell{}, block_type};
  t.robot = robot;
  tasks_.push_back(t);
  task_state_.push_back(kQueued);
  manual_ = true;
  report_.message.clear();
  run.state = RobotState::kIdle;
  if (!fetch_[static_cast<size_t>(robot)].Start(static_cast<size_t>(t.index))) {
    manual_ = false;
    return Status::FailedPrecondition(RobotName(robot) + " could not start: " + report_.message);
  }
  const int block = run.block;
  RT_RETURN_IF_ERROR(RunManual([&] { return !manual_; }, "manual fetch"));
  if (task_state_[static_cast<size_t>(t.index)] != kDone) {
    return Status::Aborted("manual fetch by " + RobotName(robot) + " failed: " + report_.message);
  }
  // Park out of the way of the other robot.
  (void)cell_->mobile(robot).NavigateTo(RobotHome(robot));
  RT_RETURN_IF_ERROR(RunManual(
      [&] { return cell_->mobile(robot).Feedback().activity != DriverActivity::kRunning; },
      "parking"));
  return block;
}

Status TeamExecutor::ManualPlace(const Cell& cell, int block_id) {
  if (estop_) return Status::FailedPrecondition("the emergency stop is latched; clear it first");
  if (run_ == RunState::kRunning) return Status::FailedPrecondition("a run is in progress");
  const WorkspaceSpec& spec = *config_.spec;
  if (!spec.Contains(cell) || !CellCentre(cell).ok()) {
    return Status::InvalidArgument(DescribeCell(cell) + ": outside the " +
                                   std::to_string(spec.levels()) + "x" + std::to_string(spec.rows()) +
                                   "x" + std::to_string(spec.cols()) + " workspace");
  }
  // The requested block, or the one that has waited longest.
  const BlockState* b = nullptr;
  for (const BlockState& s : world().blocks) {
    if (s.area != BlockArea::kUnloading) continue;
    if (block_id >= 0 ? s.id == block_id : (b == nullptr || s.drop_seq < b->drop_seq)) b = &s;
  }
  if (b == nullptr) {
    return Status::FailedPrecondition(block_id >= 0 ? "block " + std::to_string(block_id) +
                                                          " is not in the unloading area"
                                                    : "no block is waiting in the unloading area");
  }
  // Support rules through core::State: a target of what is built plus this block.
  const Action a{cell, b->type};
  if (built_.BlockAt(cell).has_value()) {
    return Status::InvalidArgument(spec.Describe(a) + ": the cell is already filled");
  }
  Structure target = built_;
  target.Set(cell, b->type);
  State check(target);
  for (int i = 0; i < spec.cell_count(); ++i) {  // cell order is level-major: supports first
    const std::optional<int> t = built_.BlockAtIndex(i);
    if (t) RT_RETURN_IF_ERROR(check.Apply(Action{spec.CellAt(i), *t}));
  }
  RT_RETURN_IF_ERROR(check.Check(a));
  StatusOr<std::vector<ArmWaypoint>> plan =
      PlanPlacement(arm_, cell_->arm().Feedback().joints, UnloadingSlots()[static_cast<size_t>(b->slot)],
                    b->pose.theta, spec.BlockName(b->type) == "CUBE", cell);
  if (!plan.ok()) return plan.status();
  manual_ = true;
  place_.StartManual(b->id, cell, std::move(*plan));
  const int id = b->id;
  RT_RETURN_IF_ERROR(RunManual([&] { return !manual_; }, "manual place"));
  const BlockState* placed = world().Find(id);
  if (placed->area != BlockArea::kConstruction) return Status::Internal("the block was not placed");
  return Status::Ok();
}

}  // namespace robotteam::robots
