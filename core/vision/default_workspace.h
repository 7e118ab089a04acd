// The project's default workspace as the overhead camera sees it: the table, its four reference
// markers, the robots' and blocks' marker sizes and heights.
//
// These numbers are fixed by the team and MIRROR core/robots/geometry.h (owned by the robots
// work): if one changes, the other must change with it. They live here once for everything in
// core/vision (the default markers configuration, the renderer's default scene, the tests and the
// benchmark); nothing else in core/vision spells them out.
//
// Frames: the table frame is right-handed seen from above, origin at a table corner, x along the
// long side (0..2.00 m), y along the short side (0..1.20 m), z up (0 = table top). A heading is
// the direction from a marker's centre to the middle of its top edge (OpenCV's corners 0 -> 1),
// counterclockwise from +x, in degrees.
#pragma once

#include <array>

namespace robotteam::vision::world {

inline constexpr double kTableLength = 2.00;  // m, along x
inline constexpr double kTableWidth = 1.20;   // m, along y

// ArUco dictionary (OpenCV's name). Ids 0..3 reference markers, 4..5 robots, 10..99 blocks.
inline constexpr const char* kDictionary = "DICT_4X4_100";

struct ReferenceMarkerSpec {
  int id;
  double x;     // m, table frame, marker centre
  double y;     // m
  double side;  // m, outer side of the black square
};
// Lying flat on the table (z = 0), top edge toward +y (heading 90 degrees), centres 6 cm in from
// each edge.
inline constexpr double kReferenceMarkerSide = 0.08;
inline constexpr double kReferenceMarkerInset = 0.06;
inline constexpr std::array<ReferenceMarkerSpec, 4> kReferenceMarkers = {{
    {0, 0.06, 0.06, kReferenceMarkerSide},
    {1, 1.94, 0.06, kReferenceMarkerSide},
    {2, 1.94, 1.14, kReferenceMarkerSide},
    {3, 0.06, 1.14, kReferenceMarkerSide},
}};
inline constexpr double kReferenceMarkerHeadingDeg = 90.0;

// Mobile robots: a 30 x 20 cm body (30 cm along its heading), 9 cm tall, a 12 cm marker centred on
// top whose heading is the robot's heading.
inline constexpr std::array<int, 2> kRobotMarkerIds = {4, 5};
inline constexpr double kRobotBodyLength = 0.30;
inline constexpr double kRobotBodyWidth = 0.20;
inline constexpr double kRobotHeight = 0.09;
inline constexpr double kRobotMarkerSide = 0.12;

// Blocks: ids 10..99. Cubes 5 cm with a 4 cm marker on the top face; cylinders 5 cm diameter and
// 5 cm tall with a 3.5 cm marker on top. A block on level L has its top at 0.05 * (L + 1).
inline constexpr int kFirstBlockId = 10;
inline constexpr int kLastBlockId = 99;
inline constexpr double kBlockSize = 0.05;
inline constexpr double kCubeMarkerSide = 0.04;
inline constexpr double kCylinderDiameter = 0.05;
inline constexpr double kCylinderHeight = 0.05;
inline constexpr double kCylinderMarkerSide = 0.035;
inline constexpr int kLevels = 3;
constexpr double BlockTopZ(int level) { return kBlockSize * (level + 1); }

}  // namespace robotteam::vision::world
