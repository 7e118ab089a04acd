// The traffic rule between the two mobile robots, on top of navigation's reservations (which
// already keep them from colliding): which block a robot fetches and from which lane, which
// unloading slot it drops into, and who makes way when they hold each other up.
//
// - Lanes: a robot holds the material lane of its fetch from the start of the fetch until its
//   body has left the lane after gripping; the other robot does not drive into a held lane
//   (ChooseBlock skips blocks gripped only from it). Two robots never meet in a lane, where
//   neither could turn past the other.
// - Slots: a slot is usable when it is empty, no failed robot stands in its approach and the
//   other robot does not dock next to it; a slot whose approach the other robot stands in comes
//   last, and a robot held up on its way switches to one with a clear approach (SwitchSlot).
// - Standoffs (ResolveDeadlock, every tick): when both robots wait, or one waits 3 s for one
//   standing still, one parks out of the way (its home first, else a searched pose the lattice
//   shows helps) and resumes its drive afterwards; at most kMaxYields times a task.
// - Waiting places: a robot waits for a slot or for work at its home, or near it where the trip
//   home was found unreachable (HomeFor, HomeFallback).
//
// Contract: a part of TeamExecutor, called only from inside its tick (deterministic, no threads).
// It reads the world and both robots' records and writes only the traffic fields of those records
// (lane, trail, waited, yields, yielding, nav_goal, drive_goal, navigating, dock_wait, home_wait)
// and, in SwitchSlot, the slot of the switching robot's fetch.
#pragma once

#include <array>
#include <span>

#include "core/robots/geometry.h"
#include "core/robots/navigation.h"
#include "core/robots/sim_drivers.h"
#include "core/status.h"

namespace robotteam::robots {

class TeamExecutor;

// A docking run into the slot at `slot` from `at` (its pre-drop pose): the chassis along the run
// and the carried block's way into the slot, padded 5 mm.
std::array<Obb, 2> DropRun(const Pose2& at, Vec2 slot);

class Traffic {
 public:
  explicit Traffic(TeamExecutor& team) : team_(team) {}
  // Back to the start of a new layout.
  void Reset() { next_parking_search_ = 0.0; }

  // Releases the lanes of robots that have left them (see Lanes above).
  void ReleaseLanes();
  // Robot `robot` takes the lane it grips the block at `block` from, facing `heading`.
  void HoldLane(int robot, Vec2 block, double heading);
  // The block robot `robot` fetches next for `type` (`preferred` when it can), and the heading it
  // grips it from (`heading`, if given). With `lanes`, a block only gripped from a material lane
  // the other robot holds is skipped; -1 when there is none.
  int ChooseBlock(int robot, int type, int preferred, double* heading = nullptr,
                  bool lanes = true) const;
  // Whether a failed robot's body fences in the approach to `b` for robot `robot`.
  bool Obstructed(int robot, const BlockState& b) const;

  bool SlotUsable(int slot, int robot) const;
  // Whether slot `slot`'s approach (the chassis at the pre-drop pose, along the docking run, and
  // the carried block's way into the slot) is clear of what the other robot stands on or has
  // reserved.
  bool ApproachClear(int slot, int robot) const;
  // Robot r (carrying, on its way to its slot or waiting at its pre-drop pose) takes another
  // usable slot with a clear approach, if there is one; returns whether it did.
  bool SwitchSlot(int r);

  // Whether one of `boxes` meets what another robot than `robot` stands on or has reserved.
  bool ReservedByOther(int robot, std::span<const Obb> boxes) const;

  // Starts a NavigateTo and remembers the goal, to resume it after making way.
  Status Navigate(int r, const Pose2& goal);
  // A robot that was making way has arrived (or its parking drive ended): it resumes the drive it
  // interrupted. Returns whether that took its step; false when it was not making way, or when
  // its parking drive failed for another reason than NOT_FOUND (its task then fails with the
  // navigator's reason).
  bool ResumeAfterYield(int r);
  // The standoff rule (see Standoffs above); once a tick, before the robots' own steps.
  void ResolveDeadlock();

  // Where robot r waits for a slot or parks with nothing to do: its home, or the pose
  // HomeFallback chose after a trip home was found unreachable.
  Pose2 HomeFor(int r) const;
  // A trip home ended NOT_FOUND (home is a tight pose: it cannot turn there past about 20 deg
  // for the keep-out corner, so the lattice connects it only from some anchors): the nearest pose
  // 2..20 cm short of home along its heading that the lattice reaches from where the robot stands
  // (the other robot ignored, as the navigator does), else where it stands.
  Pose2 HomeFallback(int r) const;

 private:
  // The static map for a robot carrying or not, with the other robot's body at `other` if given.
  NavContext ContextFor(bool carrying, const Pose2* other, bool other_carrying) const;
  // Whether a robot (ctx.carrying) at `pose` overlaps none of the map and ctx.others.
  bool Fits(const Pose2& pose, const NavContext& ctx) const;
  // Whether a failed robot other than `robot` has a part of its body in `box`.
  bool FailedRobotIn(int robot, const Obb& box) const;

  static constexpr int kMaxYields = 6;  // times a robot makes way per task
  // A parking search that found nothing is not repeated for this long (simulated s): while
  // both robots stand still it would find nothing again, and each costs many lattice searches.
  static constexpr double kParkingSearchPeriod = 1.0;

  TeamExecutor& team_;
  double next_parking_search_ = 0.0;  // ResolveDeadlock searches again from this time on
};

}  // namespace robotteam::robots
