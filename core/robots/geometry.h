// The physical workspace in metres: the table, its areas, blocks, robots and fiducial markers.
// This header is the single definition; docs/robots.md shows the same values in one table.
//
//   using namespace robotteam::robots;
//   StatusOr<Vec3> c = CellCentre(Cell{1, 0, 2});          // centre of that cell, z included
//   const DropSlot& slot = UnloadingSlots()[0];            // where mobile robots drop blocks
//   Obb robot = RobotFootprint(RobotHome(0));              // 30 x 20 cm oriented rectangle
//   StatusOr<std::vector<BlockInfo>> blocks =
//       GenerateMaterialLayout(DefaultBlockCounts(), /*seed=*/7);
//   Status enough = CheckInventory(structure, CountAvailable(*blocks, 2));
//
// Table frame: right-handed seen from above, origin at a table corner (reference marker 0), x
// along the 2.00 m long side, y along the 1.20 m short side, z up from the table top; headings
// are radians counterclockwise from +x. The construction grid (core::Cell) maps onto the table as:
// row 0 is the row nearest the arm (rows grow along +x), col 0 has the smallest y (cols grow along
// +y), level 0 stands on the table. Geometry is defined for the default 3 x 3 x 5 workspace.
//
// Everything here is a constant or a pure function: safe from any thread.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "core/status.h"
#include "core/structure.h"
#include "core/workspace.h"

namespace robotteam::robots {

inline constexpr double kPi = 3.14159265358979323846;
inline double Deg(double rad) { return rad * 180.0 / kPi; }
inline double Rad(double deg) { return deg * kPi / 180.0; }
// An angle wrapped into (-pi, pi].
double WrapAngle(double a);

struct Vec2 {
  double x = 0.0;
  double y = 0.0;
  friend Vec2 operator+(Vec2 a, Vec2 b) { return {a.x + b.x, a.y + b.y}; }
  friend Vec2 operator-(Vec2 a, Vec2 b) { return {a.x - b.x, a.y - b.y}; }
  friend Vec2 operator*(double s, Vec2 a) { return {s * a.x, s * a.y}; }
  friend bool operator==(const Vec2&, const Vec2&) = default;
  double Norm() const { return std::hypot(x, y); }
};
inline double Distance(Vec2 a, Vec2 b) { return (a - b).Norm(); }
inline Vec2 Heading(double theta) { return {std::cos(theta), std::sin(theta)}; }

struct Vec3 {
  double x = 0.0;
  double y = 0.0;
  double z = 0.0;
  friend bool operator==(const Vec3&, const Vec3&) = default;
};
inline double Distance(const Vec3& a, const Vec3& b) {
  return std::sqrt((a.x - b.x) * (a.x - b.x) + (a.y - b.y) * (a.y - b.y) + (a.z - b.z) * (a.z - b.z));
}

// A planar pose: position in metres, heading theta in radians.
struct Pose2 {
  double x = 0.0;
  double y = 0.0;
  double theta = 0.0;
  Vec2 position() const { return {x, y}; }
  friend bool operator==(const Pose2&, const Pose2&) = default;
};

// An axis-aligned rectangle in the table frame.
struct Rect {
  double x_min = 0.0;
  double y_min = 0.0;
  double x_max = 0.0;
  double y_max = 0.0;
  double width() const { return x_max - x_min; }   // along x
  double height() const { return y_max - y_min; }  // along y
  Vec2 centre() const { return {(x_min + x_max) / 2, (y_min + y_max) / 2}; }
  bool Contains(Vec2 p) const { return p.x >= x_min && p.x <= x_max && p.y >= y_min && p.y <= y_max; }
};

// An oriented rectangle (footprints of robots and blocks): centre, heading of its long axis,
// half extents along and across that axis.
struct Obb {
  Vec2 centre;
  double heading = 0.0;
  double half_length = 0.0;
  double half_width = 0.0;
  static Obb FromRect(const Rect& r) { return {r.centre(), 0.0, r.width() / 2, r.height() / 2}; }
  // The same rectangle grown by `margin` on every side.
  Obb Inflated(double margin) const {
    return {centre, heading, half_length + margin, half_width + margin};
  }
  double CircumRadius() const { return std::hypot(half_length, half_width); }
  std::array<Vec2, 4> Corners() const;
};

// Whether the interiors of two rectangles overlap (separating-axis test). Touching edges do not
// count, so a robot may park exactly against a wall.
bool Intersects(const Obb& a, const Obb& b);
// Whether `o` lies entirely inside `r` (edges may touch).
bool Inside(const Obb& o, const Rect& r);
// Distance from `p` to the rectangle (0 inside).
double DistanceTo(const Obb& o, Vec2 p);

// ---------------------------------------------------------------------------------------------
// The table and its areas.
inline constexpr double kTableLength = 2.00;  // x
inline constexpr double kTableWidth = 1.20;   // y
Rect TableRect();

// Blocks: 5 cm cubes and cylinders 5 cm across and 5 cm tall; each carries a 4 cm marker of its
// own id on its top face.
inline constexpr double kBlockSize = 0.05;
inline constexpr double kBlockMarkerSize = 0.04;
// Construction grid pitch: 5 cm blocks with 5 mm gaps, so the arm's few-millimetre placement error
// never makes neighbours collide.
inline constexpr double kCellPitch = 0.055;
// Centre of cell (row 0, col 0) in the table frame; see the frame convention above.
inline constexpr double kGridOriginX = 1.78;
inline constexpr double kGridOriginY = 0.49;
inline constexpr int kGridLevels = 3;
inline constexpr int kGridRows = 3;
inline constexpr int kGridCols = 5;

// Where blocks lie at random before they are fetched; the corner reference markers stay clear and
// a robot gripping the left-most block still has room to turn.
Rect MaterialArea();
// The strip holding the drop slots (one block each) in front of the arm.
Rect UnloadingArea();
// The footprint of the 3 x 5 cell grid.
Rect ConstructionArea();
// Where mobile robots never drive: the arm's base, the construction area and the arm's sweep
// between them. A robot docked at a slot stops 10.5 cm short of its -x edge, the block it holds
// 3.5 cm short.
Rect ArmKeepOut();

// The arm's base axis on the table (z = 0 is the table top; the shoulder height is in arm.h).
inline constexpr Vec2 kArmBase{1.62, 0.60};

// A drop slot: where a delivered block lies, and the heading a robot faces when it drops there.
struct DropSlot {
  Vec2 position;
  double approach_heading = 0.0;
};
// Three slots 15 cm apart; two robots never use neighbouring slots at once (team.h), so they drop
// side by side only at slots 0 and 2.
std::span<const DropSlot> UnloadingSlots();

// The cell's centre (z: the middle of the block on that level) and the top face centre (where the
// electromagnet touches). INVALID_ARGUMENT for a cell outside the 3 x 3 x 5 grid.
StatusOr<Vec3> CellCentre(const Cell& c);
StatusOr<Vec3> CellTop(const Cell& c);

// ---------------------------------------------------------------------------------------------
// Mobile robots: 30 x 20 cm chassis, 9 cm tall, a 12 cm marker on top. The pose is the chassis
// centre; the two-finger gripper reaches 6 cm beyond the chassis front and holds a block with its
// centre kGripOffset ahead of the robot centre (its rear face 2 cm clear of the chassis). It
// lifts a held block 6 cm, above the 5 cm blocks lying on the table: a carried block can hit the
// other robot, the table edge and the keep-out (CarriedBlockFootprint), not blocks.
inline constexpr int kRobotCount = 2;
inline constexpr double kRobotLength = 0.30;
inline constexpr double kRobotWidth = 0.20;
inline constexpr double kRobotHeight = 0.09;
inline constexpr double kRobotMarkerSize = 0.12;
inline constexpr double kGripOffset = 0.195;
// The open fingers: 9 cm across, 7 cm deep around the block; no other block may be there.
inline constexpr double kFingerZoneWidth = 0.09;
inline constexpr double kFingerZoneDepth = 0.07;
// The straight docking run: a robot stops this far short of a pick or drop pose and drives the
// rest straight in (and backs out the same way), like a Nav2 docking approach.
inline constexpr double kDockDistance = 0.10;
Obb RobotFootprint(const Pose2& p);
// The footprint of a block held by a robot at `p`.
Obb CarriedBlockFootprint(const Pose2& p);
// Parking/start poses of robots 0 and 1, clear of every area. Precondition: 0 <= robot < 2.
Pose2 RobotHome(int robot);
// Where the robot stands to hold a block lying at `block` facing `heading`, and the pose it
// docks from (kDockDistance further back).
Pose2 GripPose(Vec2 block, double heading);
Pose2 PreGripPose(Vec2 block, double heading);
// Where the carried block is for a robot at `p`.
Vec2 GrippedBlockPosition(const Pose2& p);

// ---------------------------------------------------------------------------------------------
// Fiducial markers (the camera code renders and detects these; this is their one definition).
inline constexpr const char* kArucoDictionary = "DICT_4X4_100";
inline constexpr std::array<int, 4> kReferenceMarkerIds{0, 1, 2, 3};
inline constexpr double kReferenceMarkerSize = 0.08;
inline constexpr double kReferenceMarkerInset = 0.06;  // centre to each of the two nearest edges
// Centre of reference marker i (0 at the origin corner, then counterclockwise). Precondition: 0..3.
Vec2 ReferenceMarkerCentre(int i);
inline constexpr std::array<int, kRobotCount> kRobotMarkerIds{4, 5};  // mobile-1, mobile-2
inline constexpr int kFirstBlockMarkerId = 10;
inline constexpr int kLastBlockMarkerId = 99;
inline constexpr int kMaxBlocks = kLastBlockMarkerId - kFirstBlockMarkerId + 1;  // 90
// "mobile-1", "mobile-2".
std::string RobotName(int robot);
// `v` with `digits` decimals ("1.50"), for messages.
std::string Fixed(double v, int digits);

// ---------------------------------------------------------------------------------------------
// Blocks in the world.
struct BlockInfo {
  int id = 0;    // its marker id, kFirstBlockMarkerId..kLastBlockMarkerId
  int type = 0;  // block type index of the WorkspaceSpec
  Pose2 pose;    // centre on the table; theta is the block's yaw
};
// A block's footprint: a 5 cm square (a cylinder's bounding square, a safe over-approximation).
Obb BlockFootprint(const Pose2& p);

// The layout generator's guarantee: every block can be gripped from at least one of its two
// approach headings (across its row) along a straight lane that hits no other block, no area
// boundary and no wall: the robot's sweep from kApproachLane behind the block up to the grip pose,
// plus the open fingers around the block. Taking blocks away never closes a lane, so every block
// stays grippable however the build proceeds.
inline constexpr double kApproachLane = 0.45;
// That lane for a block at `block` gripped facing `heading`; the sweep is as wide as the robot
// plus `margin` a side. [0] is the chassis sweep, [1] the finger zone.
std::array<Obb, 2> ApproachLane(Vec2 block, double heading, double margin);
// The headings a block in material row `row` (0 bottom .. kMaterialRows-1 top) is gripped from.
std::vector<double> ApproachHeadings(int row);
// The grip heading for a material block lying at `p` (its row decides), the one whose pre-grip
// pose is nearest `from`.
double GripHeadingFor(Vec2 p, Vec2 from);

// The material area holds blocks in kMaterialRows rows along x (random spacing, yaw and a +-1 cm
// offset of up to 3 mm across the row), with 44 cm driving lanes between them: the bottom row is
// gripped facing -y, the top row facing +y, the middle row from either side. A robot at a
// pre-grip pose can turn in place without touching the next row. This is the densest random layout in
// which every block keeps a lane (uniformly scattered blocks fence each other in at ~15).
inline constexpr int kMaterialRows = 3;
// Most blocks the rows always take: 8 a row (the finger zones need 8 to 9.5 cm of row per block,
// depending on the yaws; a ninth fits only sometimes).
inline constexpr int kMaterialCapacity = 24;

// Blocks per type in the default world: 12 cubes and 12 cylinders, the material area's capacity
// (docs/robots.md: 45 of each cannot be gripped by a 30 x 20 cm robot on a 2.0 x 1.2 m table).
std::vector<int> DefaultBlockCounts();

// Seeded random layout: counts[t] blocks of type t spread over the rows at random spacing
// (at least 1.5 cm between footprints and clear of each other's finger zones), random yaw and
// offset, each with a free approach lane; ids are assigned from kFirstBlockMarkerId in a shuffled
// type order. Same counts and seed, same layout, on every platform. INVALID_ARGUMENT when a count
// is negative or the total exceeds kMaxBlocks; RESOURCE_EXHAUSTED when the rows cannot take that
// many ("placed 31 of 40 blocks: ...").
StatusOr<std::vector<BlockInfo>> GenerateMaterialLayout(const std::vector<int>& counts,
                                                        uint64_t seed);

// Blocks of each type in `s` (type_count entries).
std::vector<int> CountByType(const Structure& s);
// Blocks of each type (type_count entries) among `blocks`.
std::vector<int> CountAvailable(std::span<const BlockInfo> blocks, int type_count);

// One block type the material area lacks.
struct Shortage {
  int type = 0;
  int needed = 0;
  int available = 0;
  int missing() const { return needed - available; }
};
// Every type where needed[t] > available[t] (missing entries count as 0), ascending by type.
std::vector<Shortage> FindShortages(const std::vector<int>& needed,
                                    const std::vector<int>& available);
// OK when `available` covers `s`; otherwise FAILED_PRECONDITION naming every short type:
// "material area lacks blocks: CUBE needed 30, available 24 (short by 6)".
Status CheckInventory(const Structure& s, const std::vector<int>& available);

}  // namespace robotteam::robots
