// TeamExecutor's material area: its places, the shortfall of a run, the automatic supply and
// the operator's restocking (team.h, "Material").
#include <algorithm>
#include <string>
#include <vector>

#include "core/robots/team.h"

namespace robotteam::robots {

std::vector<int> TeamExecutor::Shortfall() const {
  const size_t types = static_cast<size_t>(config_.spec->type_count());
  std::vector<int> need(types, 0);
  if (run_ != RunState::kRunning) return need;
  auto material = [&](int id) {
    const BlockState* b = world().Find(id);
    return b != nullptr && b->area == BlockArea::kMaterial;
  };
  for (size_t i = 0; i < tasks_.size(); ++i) {
    if (tasks_[i].kind != TaskKind::kFetch || tasks_[i].step < 0) continue;
    bool pending = task_state_[i] == kQueued;
    for (const RobotRun& run : rr_) {
      // Running and not yet gripped: its block still lies in the area (counted below).
      pending = pending || (task_state_[i] == kRunning && run.task == static_cast<int>(i) &&
                            material(run.block));
    }
    const size_t t = static_cast<size_t>(tasks_[i].action.block);
    if (pending && t < types) ++need[t];
  }
  for (const BlockState& b : world().blocks) {
    if (b.area != BlockArea::kMaterial || b.type < 0 || static_cast<size_t>(b.type) >= types) continue;
    // A block only a failed robot's body fences in is no supply (ChooseBlock skips it).
    bool usable = false;
    for (int r = 0; r < kRobotCount && !usable; ++r) {
      usable = rr_[static_cast<size_t>(r)].state != RobotState::kFault && !traffic_.Obstructed(r, b);
    }
    if (usable) --need[static_cast<size_t>(b.type)];
  }
  for (int& n : need) n = std::max(n, 0);
  return need;
}

std::string TeamExecutor::DescribeWait(int type) const {
  const std::vector<int> s = Shortfall();
  const int n = type >= 0 && static_cast<size_t>(type) < s.size() ? s[static_cast<size_t>(type)] : 0;
  return "waiting for " + std::to_string(std::max(n, 1)) + " " + config_.spec->BlockName(type);
}

bool TeamExecutor::PlaceUnderRobot(const Pose2& p) const {
  const Obb fp = BlockFootprint(p).Inflated(0.02);
  for (int r = 0; r < kRobotCount; ++r) {
    const RobotBody body = BodyAt(world().robot_pose[static_cast<size_t>(r)],
                                  world().robot_carrying[static_cast<size_t>(r)]);
    for (int k = 0; k < body.count; ++k) {
      if (Intersects(fp, body.parts[k])) return true;
    }
    for (const Obb& o : world().reservation[static_cast<size_t>(r)]) {
      if (Intersects(fp, o)) return true;
    }
  }
  return false;
}

int TeamExecutor::FreeMarkerId() const {
  for (int id = kFirstBlockMarkerId; id <= kLastBlockMarkerId; ++id) {
    if (world().Find(id) == nullptr) return id;
  }
  return -1;
}

void TeamExecutor::FillPlace(size_t k, int type) {
  BlockState s;
  s.id = FreeMarkerId();
  s.type = type;
  s.pose = places_[k].pose;
  cell_->AddBlock(s);
  places_[k].block = s.id;
}

void TeamExecutor::OnGripped(int block_id) {
  for (Place& p : places_) {
    if (p.block == block_id) {
      p.block = -1;
      p.free_since = time_;
    }
  }
}

void TeamExecutor::SetMaterialWait(int r, int type) {
  RobotRun& run = rr_[static_cast<size_t>(r)];
  TeamEvent e;
  e.robot = r;
  if (type < 0) {
    if (run.material_wait < 0) return;
    e.kind = EventKind::kMaterialWaitOver;
    e.message = "material for " + RobotName(r) + " arrived";
    run.material_wait = -1;
    run.wait_message.clear();
    Emit(e);
    return;
  }
  // A new event when the wait begins or what it lacks changes; not when material has come and
  // the robot takes it next tick (its WAIT_OVER follows).
  const std::string m = DescribeWait(type);
  const int lacking = Shortfall()[static_cast<size_t>(type)];
  if (run.material_wait == type && (run.wait_message == m || lacking == 0)) return;
  run.material_wait = type;
  run.wait_message = m;
  e.kind = EventKind::kMaterialWait;
  e.counts = Shortfall();
  e.message = m;
  Emit(e);
}

void TeamExecutor::RefreshMaterialWaits() {
  for (int r = 0; r < kRobotCount; ++r) {
    if (rr_[static_cast<size_t>(r)].material_wait >= 0) {
      SetMaterialWait(r, rr_[static_cast<size_t>(r)].material_wait);
    }
  }
}

void TeamExecutor::TickSupply() {
  if (run_ != RunState::kRunning) return;
  bool waiting = false;
  for (const RobotRun& run : rr_) waiting = waiting || run.material_wait >= 0;
  if (waiting) report_.material_wait += config_.step;
  if (config_.supply.mode != SupplyMode::kAutomatic || time_ < supply_busy_until_ - 1e-9) return;
  const std::vector<int> lack = Shortfall();
  int most = -1, lacking = 0;
  for (size_t t = 0; t < lack.size(); ++t) {
    lacking += lack[t];
    if (lack[t] > 0 && (most < 0 || lack[t] > lack[static_cast<size_t>(most)])) most = static_cast<int>(t);
  }
  if (most < 0) return;  // the area covers the run: the supply never acts
  const double refill = config_.supply.refill_time;
  // The free place nearest the unloading area that has waited long enough and no robot is on.
  int best = -1, free_places = 0;
  for (size_t k = 0; k < places_.size(); ++k) {
    if (places_[k].block >= 0) continue;
    ++free_places;
    if (time_ - places_[k].free_since < refill - 1e-9 || PlaceUnderRobot(places_[k].pose)) continue;
    if (best < 0 || places_[k].pose.x > places_[static_cast<size_t>(best)].pose.x) best = static_cast<int>(k);
  }
  TeamEvent e;
  e.kind = EventKind::kRestocked;
  e.counts.assign(lack.size(), 0);
  if (best >= 0 && FreeMarkerId() >= 0) {
    FillPlace(static_cast<size_t>(best), most);
    supply_busy_until_ = time_ + refill;
    e.counts[static_cast<size_t>(most)] = 1;
    e.block_id = places_[static_cast<size_t>(best)].block;
    e.message = "supply: restocked 1 " + config_.spec->BlockName(most);
    Emit(e);
    RefreshMaterialWaits();  // the count went down
    return;
  }
  if (free_places >= lacking) return;  // places will free up as robots leave them
  // No room for what the run lacks: take away a block the run does not need, from its place.
  std::vector<int> spare(lack.size(), 0);
  {
    // Blocks of a type beyond what the remaining fetches use.
    std::vector<int> need(lack.size(), 0);
    for (size_t i = 0; i < tasks_.size(); ++i) {
      const bool open = task_state_[i] == kQueued || task_state_[i] == kRunning;
      if (tasks_[i].kind == TaskKind::kFetch && open && tasks_[i].step >= 0) {
        ++need[static_cast<size_t>(tasks_[i].action.block)];
      }
    }
    for (const BlockState& b : world().blocks) {
      if (b.area == BlockArea::kMaterial) ++spare[static_cast<size_t>(b.type)];
    }
    for (size_t t = 0; t < spare.size(); ++t) spare[t] -= need[t];
  }
  for (size_t k = 0; k < places_.size(); ++k) {
    const int id = places_[k].block;
    if (id < 0) continue;
    const BlockState* b = world().Find(id);
    if (b == nullptr || spare[static_cast<size_t>(b->type)] <= 0 || PlaceUnderRobot(b->pose)) continue;
    bool targeted = false;
    for (const RobotRun& run : rr_) targeted = targeted || (run.task >= 0 && run.block == id);
    if (targeted) continue;
    const int type = b->type;
    cell_->RemoveBlock(id);
    places_[k].block = -1;
    places_[k].free_since = time_;
    supply_busy_until_ = time_ + refill;
    e.counts[static_cast<size_t>(type)] = -1;
    e.block_id = id;
    e.message = "supply: took away 1 " + config_.spec->BlockName(type) +
                " the build does not need, to make room";
    Emit(e);
    return;
  }
}

Status TeamExecutor::Restock(const std::vector<int>& counts) {
  if (estop_) {
    return Status::FailedPrecondition(
        "the emergency stop is latched; clear it first (nothing was restocked)");
  }
  const WorkspaceSpec& spec = *config_.spec;
  if (static_cast<int>(counts.size()) != spec.type_count()) {
    return Status::InvalidArgument("counts: " + std::to_string(counts.size()) +
                                   " entries for " + std::to_string(spec.type_count()) +
                                   " block types");
  }
  int total = 0;
  for (size_t t = 0; t < counts.size(); ++t) {
    if (counts[t] < 0) {
      return Status::InvalidArgument(spec.BlockName(static_cast<int>(t)) + ": count " +
                                     std::to_string(counts[t]) + " is negative");
    }
    total += counts[t];
  }
  if (total == 0) return Status::InvalidArgument("counts: no blocks to restock");
  std::vector<size_t> free;
  int held = 0;
  for (size_t k = 0; k < places_.size(); ++k) {
    if (places_[k].block >= 0) ++held;
    else if (!PlaceUnderRobot(places_[k].pose)) free.push_back(k);
  }
  if (total > static_cast<int>(free.size())) {
    return Status::InvalidArgument(
        "counts: " + std::to_string(total) + " blocks are more than the material area holds: " +
        std::to_string(free.size()) + " free places (" + std::to_string(places_.size()) +
        " places, " + std::to_string(held) + " hold blocks" +
        (static_cast<int>(places_.size()) - held > static_cast<int>(free.size())
             ? ", the rest under a robot)"
             : ")"));
  }
  int ids = 0;
  for (int id = kFirstBlockMarkerId; id <= kLastBlockMarkerId; ++id) ids += world().Find(id) ? 0 : 1;
  if (total > ids) {
    return Status::InvalidArgument("counts: " + std::to_string(total) +
                                   " blocks need more marker ids than are unused (" +
                                   std::to_string(ids) + " of " +
                                   std::to_string(kFirstBlockMarkerId) + ".." +
                                   std::to_string(kLastBlockMarkerId) + ")");
  }
  // Nearest the unloading area first: the shortest fetches.
  std::stable_sort(free.begin(), free.end(), [&](size_t a, size_t b) {
    return places_[a].pose.x > places_[b].pose.x;
  });
  size_t next = 0;
  std::string what;
  for (size_t t = 0; t < counts.size(); ++t) {
    for (int i = 0; i < counts[t]; ++i) FillPlace(free[next++], static_cast<int>(t));
    if (counts[t] > 0) {
      what += (what.empty() ? "" : ", ") + std::to_string(counts[t]) + " " +
              spec.BlockName(static_cast<int>(t));
    }
  }
  TeamEvent e;
  e.kind = EventKind::kRestocked;
  e.counts = counts;
  e.message = "operator: restocked " + what;
  Emit(e);
  RefreshMaterialWaits();
  return Status::Ok();
}

}  // namespace robotteam::robots
