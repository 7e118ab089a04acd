// Figures for docs/benchmarks.md: navigation success over random layouts, FK/IK error over
// every arm target, and simulated builds (makespan against its lower bound, arm idle, wall time).
//
//   robots_benchmark [--layouts N] [--builds N] [--seed S]
//
// Prints markdown tables. Deterministic for a given seed (wall times aside).
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "core/generate.h"
#include "core/robots/allocation.h"
#include "core/robots/arm.h"
#include "core/robots/geometry.h"
#include "core/robots/navigation.h"
#include "core/robots/team.h"

using namespace robotteam;
using namespace robotteam::robots;

namespace {

double Now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

void Navigation(int n, uint64_t seed) {
  int reached = 0, unreachable = 0, failed = 0, fallback = 0, collisions = 0;
  double path = 0, straight = 0;
  const double t0 = Now();
  for (int i = 0; i < n; ++i) {
    const uint64_t s = seed + static_cast<uint64_t>(i);
    std::mt19937_64 rng(s);
    const std::vector<BlockInfo> blocks = *GenerateMaterialLayout(DefaultBlockCounts(), s);
    ObstacleMap map;
    for (const BlockInfo& b : blocks) map.SetBlock(b.id, BlockFootprint(b.pose));
    // Half the trips: home to a random block's pre-grip pose; half: to a random free pose.
    Pose2 goal;
    if (i % 2 == 0) {
      const BlockInfo& b = blocks[static_cast<size_t>(UniformInt(rng, static_cast<int>(blocks.size())))];
      goal = PreGripPose(b.pose.position(), GripHeadingFor(b.pose.position(), {1.2, 0.6}));
    } else {
      do {
        goal = {0.1 + 1.8 * UniformDouble(rng), 0.1 + 1.0 * UniformDouble(rng),
                WrapAngle(2 * kPi * UniformDouble(rng))};
      } while (!map.Free(RobotFootprint(goal)));
    }
    Pose2 pose = RobotHome(i % 2);
    Navigator nav;
    nav.Start(pose, goal);
    NavContext ctx{&map, false, {}};
    for (int k = 0; k < 40000 && nav.state() == NavState::kRunning; ++k) {
      nav.Step(0.05, pose, ctx);
      if (!map.Free(RobotFootprint(pose))) ++collisions;
    }
    fallback += nav.stats().astar_runs > 0;
    if (nav.state() == NavState::kArrived) {
      ++reached;
      path += nav.stats().path_length;
      straight += Distance(RobotHome(i % 2).position(), goal.position());
    } else if (nav.state() == NavState::kUnreachable) {
      ++unreachable;
    } else {
      ++failed;
    }
  }
  std::printf("## Navigation (%d trips, seeds %llu..%llu)\n\n", n, static_cast<unsigned long long>(seed),
              static_cast<unsigned long long>(seed + n - 1));
  std::printf("| reached | reported unreachable | other failures | collisions | A* fallback ran | path / straight line | wall ms per trip |\n");
  std::printf("|---|---|---|---|---|---|---|\n");
  std::printf("| %d (%.1f %%) | %d | %d | %d | %d (%.1f %%) | %.2f | %.1f |\n\n", reached, 100.0 * reached / n,
              unreachable, failed, collisions, fallback, 100.0 * fallback / n, straight > 0 ? path / straight : 0.0,
              1000 * (Now() - t0) / n);
}

void Kinematics() {
  const ArmKinematics arm;
  double max_err = 0, sum = 0, max_q = 0;
  int n = 0, ok = 0;
  std::vector<Vec3> targets;
  for (int l = 0; l < kGridLevels; ++l)
    for (int r = 0; r < kGridRows; ++r)
      for (int c = 0; c < kGridCols; ++c) {
        const Vec3 t = *CellTop(Cell{l, r, c});
        targets.push_back(t);
        targets.push_back({t.x, t.y, t.z + kArmApproach});
        targets.push_back({t.x, t.y, kArmTravelHeight});
      }
  for (const DropSlot& s : UnloadingSlots()) {
    for (double z : {kBlockSize, kBlockSize + kArmApproach, kArmTravelHeight}) targets.push_back({s.position.x, s.position.y, z});
  }
  for (const Vec3& t : targets) {
    StatusOr<JointAngles> q = arm.Inverse(t, 0.3, kPi / 2);
    ++n;
    if (!q.ok()) continue;
    ++ok;
    const double e = Distance(arm.Forward(*q).tip, t);
    max_err = std::max(max_err, e);
    sum += e;
    // Through the actuators (16 microsteps): the error the hardware would see.
    const JointAngles back = arm.FromActuators(*arm.ToActuators(*q));
    max_q = std::max(max_q, Distance(arm.Forward(back).tip, t));
  }
  std::printf("## Arm kinematics (%d targets: every cell at place, hover and travel height, every slot)\n\n", n);
  std::printf("| IK solved | FK(IK(p)) max error | mean error | after stepper quantisation (16 microsteps), max |\n");
  std::printf("|---|---|---|---|\n");
  std::printf("| %d / %d | %.2e m | %.2e m | %.2e m |\n\n", ok, n, max_err, ok ? sum / ok : 0.0, max_q);
}

void Builds(int n, uint64_t seed) {
  std::printf("## Simulated builds (%d per row, seeds from %llu; default world: 12 cubes + 12 cylinders)\n\n", n,
              static_cast<unsigned long long>(seed));
  std::printf("| structures | blocks (mean) | succeeded | rejected (type short) | failed | makespan s (mean) | lower bound s (mean) | makespan / bound | arm idle %% | A* fallbacks per build | sim s per wall s | wall ms per build |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  struct Row { const char* name; double fill; };
  for (const Row& row : {Row{"random, fill 0.3", 0.3}, Row{"random, fill 0.45", 0.45}}) {
    int ok = 0, rejected = 0, failed = 0, blocks = 0, astar = 0;
    double makespan = 0, bound = 0, ratio = 0, idle = 0, wall = 0, sim = 0;
    for (int i = 0; i < n; ++i) {
      const uint64_t s = seed + static_cast<uint64_t>(i);
      std::mt19937_64 rng(s);
      const Structure st = RandomValidStructure(WorkspaceSpec::Default(), rng, row.fill);
      const std::vector<Action> plan = RandomValidOrder(st, rng);
      auto team = std::move(*TeamExecutor::Create(TeamConfig{.seed = s}));
      blocks += st.block_count();
      const Status start = team->StartPlan(plan);
      if (start.code() == StatusCode::kFailedPrecondition) {
        ++rejected;
        continue;
      }
      const double t0 = Now();
      const Status end = team->RunToEnd(3600);
      wall += Now() - t0;
      sim += team->time();
      const RunReport& r = team->report();
      astar += r.astar_fallbacks;
      if (!end.ok()) {
        ++failed;
        continue;
      }
      ++ok;
      makespan += r.makespan;
      bound += r.estimate.lower_bound;
      ratio += r.makespan / r.estimate.lower_bound;
      idle += r.arm_idle / r.makespan;
    }
    const int ran = ok + failed;
    std::printf("| %s | %.1f | %d | %d | %d | %.1f | %.1f | %.2f | %.1f | %.1f | %.0f | %.1f |\n", row.name,
                static_cast<double>(blocks) / n, ok, rejected, failed, ok ? makespan / ok : 0.0, ok ? bound / ok : 0.0,
                ok ? ratio / ok : 0.0, ok ? 100 * idle / ok : 0.0, ran ? static_cast<double>(astar) / ran : 0.0,
                wall > 0 ? sim / wall : 0.0, ran ? 1000 * wall / ran : 0.0);
  }
  // 45-block structures cannot be built by the default world (24 blocks); the allocation's
  // estimate with a hypothetical 45 + 45 inventory (no pickability) shows the pipeline alone.
  double est = 0, est_bound = 0, est_idle = 0;
  const ArmKinematics arm;
  for (int i = 0; i < n; ++i) {
    std::mt19937_64 rng(seed + static_cast<uint64_t>(i));
    const Structure st = RandomValidStructure(WorkspaceSpec::Default(), rng, 1.0);
    const std::vector<Action> plan = RandomValidOrder(st, rng);
    std::vector<BlockInfo> inv;
    for (int k = 0; k < 90; ++k) {
      inv.push_back({10 + k, k % 2, {0.2 + 0.75 * UniformDouble(rng), 0.08 + 1.04 * UniformDouble(rng), 0}});
    }
    const TaskPlan tp = *AllocateTasks(WorkspaceSpec::Default(), plan, inv, {RobotHome(0), RobotHome(1)}, arm);
    est += tp.estimate.makespan;
    est_bound += tp.estimate.lower_bound;
    est_idle += tp.estimate.arm_idle / tp.estimate.makespan;
  }
  std::printf("| 45 blocks, allocation estimate only (hypothetical 45+45 inventory) | 45.0 | - | - | - | %.1f | %.1f | %.2f | %.1f | - | - | - |\n\n",
              est / n, est_bound / n, est / est_bound, 100 * est_idle / n);
}

}  // namespace

int main(int argc, char** argv) {
  int layouts = 200, builds = 20;
  uint64_t seed = 1;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--layouts")) layouts = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--builds")) builds = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--seed")) seed = std::strtoull(argv[i + 1], nullptr, 10);
    else {
      std::fprintf(stderr, "usage: robots_benchmark [--layouts N] [--builds N] [--seed S]\n");
      return 2;
    }
  }
  Navigation(layouts, seed);
  Kinematics();
  Builds(builds, seed);
  return 0;
}
