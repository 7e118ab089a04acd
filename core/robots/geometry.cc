#include "core/robots/geometry.h"

#include <algorithm>
#include <cstdio>
#include <limits>
#include <random>
#include <string>

#include "core/generate.h"

namespace robotteam::robots {

double WrapAngle(double a) {
  a = std::fmod(a, 2 * kPi);
  if (a <= -kPi) a += 2 * kPi;
  if (a > kPi) a -= 2 * kPi;
  return a;
}

std::array<Vec2, 4> Obb::Corners() const {
  const Vec2 u = Heading(heading);
  const Vec2 v{-u.y, u.x};
  const Vec2 a = half_length * u;
  const Vec2 b = half_width * v;
  return {centre + a + b, centre - a + b, centre - a - b, centre + a - b};
}

namespace {

// Projection radius of `o` on unit axis `axis`.
double Radius(const Obb& o, Vec2 axis) {
  const Vec2 u = Heading(o.heading);
  return o.half_length * std::abs(u.x * axis.x + u.y * axis.y) +
         o.half_width * std::abs(-u.y * axis.x + u.x * axis.y);
}

}  // namespace

bool Intersects(const Obb& a, const Obb& b) {
  const Vec2 d = b.centre - a.centre;
  // Cheap reject on bounding circles first: most pairs in a layout are far apart.
  const double r = a.CircumRadius() + b.CircumRadius();
  if (d.x * d.x + d.y * d.y >= r * r) return false;
  constexpr double kEps = 1e-9;
  for (const Obb* o : {&a, &b}) {
    const Vec2 u = Heading(o->heading);
    for (const Vec2 axis : {u, Vec2{-u.y, u.x}}) {
      const double dist = std::abs(d.x * axis.x + d.y * axis.y);
      if (dist >= Radius(a, axis) + Radius(b, axis) - kEps) return false;
    }
  }
  return true;
}

bool Inside(const Obb& o, const Rect& r) {
  constexpr double kEps = 1e-9;
  for (const Vec2& c : o.Corners()) {
    if (c.x < r.x_min - kEps || c.x > r.x_max + kEps || c.y < r.y_min - kEps ||
        c.y > r.y_max + kEps) {
      return false;
    }
  }
  return true;
}

double DistanceTo(const Obb& o, Vec2 p) {
  const Vec2 u = Heading(o.heading);
  const Vec2 d = p - o.centre;
  const double along = std::max(0.0, std::abs(d.x * u.x + d.y * u.y) - o.half_length);
  const double across = std::max(0.0, std::abs(-d.x * u.y + d.y * u.x) - o.half_width);
  return std::hypot(along, across);
}

Rect TableRect() { return {0.0, 0.0, kTableLength, kTableWidth}; }
Rect MaterialArea() { return {0.17, 0.04, 0.96, 1.16}; }
Rect UnloadingArea() { return {1.41, 0.42, 1.47, 0.78}; }
Rect ConstructionArea() {
  const double h = kCellPitch / 2;
  return {kGridOriginX - h, kGridOriginY - h, kGridOriginX + (kGridRows - 1) * kCellPitch + h,
          kGridOriginY + (kGridCols - 1) * kCellPitch + h};
}
Rect ArmKeepOut() { return {1.50, 0.33, kTableLength, 0.87}; }

std::span<const DropSlot> UnloadingSlots() {
  static const std::array<DropSlot, 3> kSlots{{
      {{1.44, 0.45}, 0.0},
      {{1.44, 0.60}, 0.0},
      {{1.44, 0.75}, 0.0},
  }};
  return kSlots;
}

StatusOr<Vec3> CellCentre(const Cell& c) {
  if (c.level < 0 || c.level >= kGridLevels || c.row < 0 || c.row >= kGridRows || c.col < 0 ||
      c.col >= kGridCols) {
    return Status::InvalidArgument(DescribeCell(c) + ": outside the 3x3x5 construction grid");
  }
  return Vec3{kGridOriginX + c.row * kCellPitch, kGridOriginY + c.col * kCellPitch,
              kBlockSize * (c.level + 0.5)};
}

StatusOr<Vec3> CellTop(const Cell& c) {
  StatusOr<Vec3> centre = CellCentre(c);
  if (!centre.ok()) return centre.status();
  return Vec3{centre->x, centre->y, kBlockSize * (c.level + 1)};
}

Obb RobotFootprint(const Pose2& p) {
  return {p.position(), p.theta, kRobotLength / 2, kRobotWidth / 2};
}

Obb CarriedBlockFootprint(const Pose2& p) {
  const Vec2 c = GrippedBlockPosition(p);
  return {c, p.theta, kBlockSize / 2, kBlockSize / 2};
}

Pose2 RobotHome(int robot) {
  // Beside the unloading area, just far enough from the table edge to turn in place, and clear of
  // the turning circle of a robot at a slot's pre-drop pose.
  return robot == 0 ? Pose2{1.40, 0.186, 0.0} : Pose2{1.40, 1.014, 0.0};
}

Pose2 GripPose(Vec2 block, double heading) {
  const Vec2 p = block - kGripOffset * Heading(heading);
  return {p.x, p.y, WrapAngle(heading)};
}

Pose2 PreGripPose(Vec2 block, double heading) {
  const Vec2 p = block - (kGripOffset + kDockDistance) * Heading(heading);
  return {p.x, p.y, WrapAngle(heading)};
}

Vec2 GrippedBlockPosition(const Pose2& p) { return p.position() + kGripOffset * Heading(p.theta); }

Vec2 ReferenceMarkerCentre(int i) {
  const double in = kReferenceMarkerInset;
  switch (i) {
    case 0: return {in, in};
    case 1: return {kTableLength - in, in};
    case 2: return {kTableLength - in, kTableWidth - in};
    default: return {in, kTableWidth - in};
  }
}

std::string RobotName(int robot) { return "mobile-" + std::to_string(robot + 1); }

std::string Fixed(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

Obb BlockFootprint(const Pose2& p) {
  return {p.position(), p.theta, kBlockSize / 2, kBlockSize / 2};
}

std::array<Obb, 2> ApproachLane(Vec2 block, double heading, double margin) {
  // The chassis sweep runs from kApproachLane behind the block centre to the chassis front at the
  // grip pose; the finger zone surrounds the block.
  const double front = kGripOffset - kRobotLength / 2;  // chassis front, behind the block centre
  const double length = kApproachLane - front;
  const Vec2 u = Heading(heading);
  const Vec2 centre = block - (front + length / 2) * u;
  return {Obb{centre, heading, length / 2, kRobotWidth / 2 + margin},
          Obb{block, heading, kFingerZoneDepth / 2, kFingerZoneWidth / 2}};
}

std::vector<int> DefaultBlockCounts() { return {12, 12}; }

namespace {

constexpr double kLaneMargin = 0.01;
constexpr double kRowY[kMaterialRows] = {0.08, 0.60, 1.12};
constexpr double kRowJitter = 0.003;
constexpr double kRowClearance = 0.005;  // between a finger zone and the neighbouring block

bool LaneFree(Vec2 block, double heading, std::span<const BlockInfo> blocks, size_t self) {
  const std::array<Obb, 2> lane = ApproachLane(block, heading, kLaneMargin);
  if (!Inside(lane[0], TableRect()) || Intersects(lane[0], Obb::FromRect(ArmKeepOut()))) {
    return false;
  }
  for (size_t i = 0; i < blocks.size(); ++i) {
    if (i == self) continue;
    const Obb other = BlockFootprint(blocks[i].pose);
    if (Intersects(lane[0], other) || Intersects(lane[1], other)) return false;
  }
  return true;
}

// Half the extent along x of a 5 cm square turned by `yaw`.
double HalfExtentX(double yaw) {
  return kBlockSize / 2 * (std::abs(std::cos(yaw)) + std::abs(std::sin(yaw)));
}

}  // namespace

std::vector<double> ApproachHeadings(int row) {
  if (row == 0) return {-kPi / 2};
  if (row == kMaterialRows - 1) return {kPi / 2};
  return {kPi / 2, -kPi / 2};
}

double GripHeadingFor(Vec2 p, Vec2 from) {
  // Rows: bottom (gripped facing -y), middle (either way), top (facing +y).
  const int row = p.y < (kRowY[0] + kRowY[1]) / 2 ? 0 : (p.y < (kRowY[1] + kRowY[2]) / 2 ? 1 : 2);
  double best = 0.0, best_d = std::numeric_limits<double>::infinity();
  for (double h : ApproachHeadings(row)) {
    const double d = Distance(PreGripPose(p, h).position(), from);
    if (d < best_d) best_d = d, best = h;
  }
  return best;
}

StatusOr<std::vector<BlockInfo>> GenerateMaterialLayout(const std::vector<int>& counts,
                                                        uint64_t seed) {
  int total = 0;
  for (size_t t = 0; t < counts.size(); ++t) {
    if (counts[t] < 0) {
      return Status::InvalidArgument("block type " + std::to_string(t) + ": count " +
                                     std::to_string(counts[t]) + " is negative");
    }
    total += counts[t];
  }
  if (total > kMaxBlocks) {
    return Status::InvalidArgument(std::to_string(total) + " blocks requested; marker ids " +
                                   std::to_string(kFirstBlockMarkerId) + ".." +
                                   std::to_string(kLastBlockMarkerId) + " allow at most " +
                                   std::to_string(kMaxBlocks));
  }
  std::mt19937_64 rng(seed);
  std::vector<int> types;
  for (size_t t = 0; t < counts.size(); ++t) {
    types.insert(types.end(), static_cast<size_t>(counts[t]), static_cast<int>(t));
  }
  for (size_t i = types.size(); i > 1; --i) {  // Fisher-Yates with the portable draw
    std::swap(types[i - 1], types[static_cast<size_t>(UniformInt(rng, static_cast<int>(i)))]);
  }

  const Rect area = MaterialArea();
  std::vector<BlockInfo> blocks;
  size_t next_type = 0;
  for (int row = 0; row < kMaterialRows; ++row) {
    const int n = total / kMaterialRows + (row < total % kMaterialRows ? 1 : 0);
    if (n == 0) continue;
    std::vector<double> yaw(static_cast<size_t>(n));
    for (double& a : yaw) a = UniformDouble(rng) * kPi / 2;  // squares repeat every 90 degrees
    // Centre spacing that keeps each block clear of its neighbours' finger zones.
    std::vector<double> pitch(static_cast<size_t>(n), 0.0);
    double needed = HalfExtentX(yaw[0]) + HalfExtentX(yaw[static_cast<size_t>(n - 1)]);
    for (size_t i = 1; i < yaw.size(); ++i) {
      pitch[i] = kFingerZoneWidth / 2 + std::max(HalfExtentX(yaw[i - 1]), HalfExtentX(yaw[i])) +
                 kRowClearance;
      needed += pitch[i];
    }
    const double slack = area.width() - needed;
    if (slack < 0) {
      return Status::ResourceExhausted(
          "placed " + std::to_string(blocks.size()) + " of " + std::to_string(total) +
          " blocks: material row " + std::to_string(row) + " cannot take " + std::to_string(n) +
          " blocks with room for the gripper's fingers between them (seed " +
          std::to_string(seed) + ")");
    }
    // Split the slack at random over the n + 1 gaps.
    std::vector<double> w(static_cast<size_t>(n + 1));
    double sum = 0;
    for (double& v : w) sum += (v = UniformDouble(rng) + 1e-9);
    double x = area.x_min + HalfExtentX(yaw[0]);
    for (size_t i = 0; i < yaw.size(); ++i) {
      x += pitch[i] + slack * w[i] / sum;
      const double y = kRowY[row] + (2 * UniformDouble(rng) - 1) * kRowJitter;
      blocks.push_back({kFirstBlockMarkerId + static_cast<int>(blocks.size()), types[next_type++],
                        {x, y, yaw[i]}});
    }
  }
  // The guarantee, checked rather than assumed.
  for (size_t i = 0; i < blocks.size(); ++i) {
    const int row = std::abs(blocks[i].pose.y - kRowY[0]) < 0.1 ? 0
                    : std::abs(blocks[i].pose.y - kRowY[1]) < 0.1 ? 1 : 2;
    bool any = false;
    for (double h : ApproachHeadings(row)) any = any || LaneFree(blocks[i].pose.position(), h, blocks, i);
    if (!any || !Inside(BlockFootprint(blocks[i].pose), area)) {
      return Status::Internal("block " + std::to_string(blocks[i].id) +
                              " has no free approach lane (seed " + std::to_string(seed) + ")");
    }
  }
  return blocks;
}

std::vector<int> CountByType(const Structure& s) {
  std::vector<int> n(static_cast<size_t>(s.spec().type_count()), 0);
  for (int8_t b : s.cells()) {
    if (b != Structure::kEmpty) ++n[static_cast<size_t>(b)];
  }
  return n;
}

std::vector<int> CountAvailable(std::span<const BlockInfo> blocks, int type_count) {
  std::vector<int> n(static_cast<size_t>(std::max(type_count, 0)), 0);
  for (const BlockInfo& b : blocks) {
    if (b.type >= 0 && b.type < type_count) ++n[static_cast<size_t>(b.type)];
  }
  return n;
}

std::vector<Shortage> FindShortages(const std::vector<int>& needed,
                                    const std::vector<int>& available) {
  std::vector<Shortage> out;
  for (size_t t = 0; t < needed.size(); ++t) {
    const int have = t < available.size() ? available[t] : 0;
    if (needed[t] > have) out.push_back({static_cast<int>(t), needed[t], have});
  }
  return out;
}

Status CheckInventory(const Structure& s, const std::vector<int>& available) {
  const std::vector<Shortage> short_types = FindShortages(CountByType(s), available);
  if (short_types.empty()) return Status::Ok();
  std::string m = "material area lacks blocks:";
  for (size_t i = 0; i < short_types.size(); ++i) {
    const Shortage& sh = short_types[i];
    m += (i ? "; " : " ") + s.spec().BlockName(sh.type) + " needed " + std::to_string(sh.needed) +
         ", available " + std::to_string(sh.available) + " (short by " +
         std::to_string(sh.missing()) + ")";
  }
  return Status::FailedPrecondition(m);
}

}  // namespace robotteam::robots
