// Figures for docs/benchmarks.md and docs/robots.md: navigation success over random layouts,
// FK/IK error over every arm target, and simulated builds at fills 0.3, 0.45, 0.7 and 1.0 (makespan
// against its lower bound, arm idle, wall time; the automatic supply's refills and the time
// robots waited for material).
//
//   robots_benchmark [--layouts N] [--builds N] [--full-builds N] [--seed S]
//
// --full-builds (default: --builds) is the count for the fill 0.7 and 1.0 rows, whose builds
// take some 10-20 s of wall time each.
//
// Prints markdown tables. Deterministic for a given seed (wall times aside).
#include <algorithm>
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

void Builds(int small_n, int full_n, uint64_t seed) {
  std::printf("## Simulated builds (%d per row at fills 0.3 and 0.45, %d at 0.7 and 1.0, seeds from %llu; default world: 12 cubes + 12 cylinders, automatic supply)\n\n",
              small_n, full_n, static_cast<unsigned long long>(seed));
  std::printf("| structures | blocks (mean) | succeeded | rejected (type short) | failed | makespan s (mean) | lower bound s (mean) | makespan / bound | arm idle %% | A* fallbacks per build | sim s per wall s | wall ms per build |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  struct Row { const char* name; double fill; int n; };
  struct Supply { const char* name; int builds = 0, supplied = 0, refills = 0, removals = 0; double wait = 0; };
  std::vector<Supply> supply;
  std::vector<std::string> failures;
  for (const Row& row : {Row{"random, fill 0.3", 0.3, small_n}, Row{"random, fill 0.45", 0.45, small_n},
                         Row{"random, fill 0.7", 0.7, full_n}, Row{"random, fill 1.0 (45 blocks)", 1.0, full_n}}) {
    const int n = row.n;
    int ok = 0, rejected = 0, failed = 0, blocks = 0, astar = 0;
    double makespan = 0, bound = 0, ratio = 0, idle = 0, wall = 0, sim = 0;
    Supply sup{row.name};
    for (int i = 0; i < n; ++i) {
      const uint64_t s = seed + static_cast<uint64_t>(i);
      std::mt19937_64 rng(s);
      const Structure st = RandomValidStructure(WorkspaceSpec::Default(), rng, row.fill);
      const std::vector<Action> plan = RandomValidOrder(st, rng);
      auto team = std::move(*TeamExecutor::Create(TeamConfig{.seed = s}));
      int added = 0, removed = 0;
      team->SetEventSink([&](const TeamEvent& e) {
        if (e.kind != EventKind::kRestocked) return;
        for (int c : e.counts) (c > 0 ? added : removed) += std::abs(c);
      });
      blocks += st.block_count();
      const Status start = team->StartPlan(plan);
      if (start.code() == StatusCode::kFailedPrecondition) {
        ++rejected;
        failures.push_back(std::string(row.name) + " seed " + std::to_string(s) + ": refused: " +
                           start.ToString());
        continue;
      }
      const double t0 = Now();
      const Status end = team->RunToEnd(4 * 3600);
      wall += Now() - t0;
      sim += team->time();
      const RunReport& r = team->report();
      astar += r.astar_fallbacks;
      ++sup.builds;
      sup.supplied += FindShortages(CountByType(st), DefaultBlockCounts()).empty() ? 0 : 1;
      sup.refills += added;
      sup.removals += removed;
      sup.wait += r.material_wait;
      if (!end.ok()) {
        ++failed;
        failures.push_back(std::string(row.name) + " seed " + std::to_string(s) + ": failed: " +
                           end.ToString());
        continue;
      }
      ++ok;
      // The bound is proven (allocation.h): a run shorter than it is a defect.
      if (r.makespan < r.estimate.lower_bound) {
        failures.push_back(std::string(row.name) + " seed " + std::to_string(s) + ": makespan " +
                           std::to_string(r.makespan) + " s below the lower bound " +
                           std::to_string(r.estimate.lower_bound) + " s");
      }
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
    supply.push_back(sup);
  }
  std::printf("\n### Material supply (the same builds)\n\n");
  std::printf("| structures | builds needing more of a type than the area holds | blocks refilled (mean) | blocks taken away to make room (mean) | s waiting for material (mean) |\n");
  std::printf("|---|---|---|---|---|\n");
  for (const Supply& sup : supply) {
    const double b = std::max(sup.builds, 1);
    std::printf("| %s | %d of %d | %.1f | %.1f | %.1f |\n", sup.name, sup.supplied, sup.builds, sup.refills / b,
                sup.removals / b, sup.wait / b);
  }
  std::printf("\n");
  for (const std::string& f : failures) std::printf("- %s\n", f.c_str());
  if (!failures.empty()) std::printf("\n");
}

}  // namespace

int main(int argc, char** argv) {
  int layouts = 200, builds = 20, full_builds = -1;
  uint64_t seed = 1;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--layouts")) layouts = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--builds")) builds = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--full-builds")) full_builds = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--seed")) seed = std::strtoull(argv[i + 1], nullptr, 10);
    else {
      std::fprintf(stderr, "usage: robots_benchmark [--layouts N] [--builds N] [--full-builds N] [--seed S]\n");
      return 2;
    }
  }
  if (layouts > 0) Navigation(layouts, seed);
  Kinematics();
  Builds(builds, full_builds >= 0 ? full_builds : builds, seed);
  return 0;
}
