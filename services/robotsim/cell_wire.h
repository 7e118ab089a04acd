// The robot cell's types on the wire (robotcell.proto) and back: the one place where the
// RobotCell protocol's messages meet core/robots. Values cross exactly (radians and metres as
// doubles), so a cell in another process computes what one in process would.
//
//   v1::CellState state;
//   CellStateToProto(sim_cell, &state);                     // the simulator's side
//   StatusOr<CellSnapshot> snap = CellStateFromProto(state);  // the gateway's side
#pragma once

#include <array>

#include "core/robots/cell.h"
#include "core/robots/drivers.h"
#include "core/status.h"
#include "robotteam/v1/robotcell.pb.h"

namespace robotteam::robotsim {

// A whole cell state: every driver's feedback and the world model.
struct CellSnapshot {
  std::array<robots::MobileFeedback, robots::kRobotCount> mobile;
  robots::ArmFeedback arm;
  robots::WorldModel world;
};

void CellStateToProto(robots::RobotCell& cell, v1::CellState* proto);
// INVALID_ARGUMENT naming the field when the message is not a cell state of this build (wrong
// robot or joint counts, an unknown area, an obstacle id without its block).
StatusOr<CellSnapshot> CellStateFromProto(const v1::CellState& proto);

void BlockToProto(const robots::BlockState& b, v1::CellBlock* proto);
// INVALID_ARGUMENT "blocks[3].area: ..." style messages use `where` as the field's path.
StatusOr<robots::BlockState> BlockFromProto(const v1::CellBlock& proto, const std::string& where);

void PoseToProto(const robots::Pose2& p, v1::CellPose* proto);
robots::Pose2 PoseFromProto(const v1::CellPose& proto);
void JointsToProto(const robots::JointAngles& q, google::protobuf::RepeatedField<double>* proto);
StatusOr<robots::JointAngles> JointsFromProto(const google::protobuf::RepeatedField<double>& proto,
                                              const std::string& where);

void StatusToProto(const Status& s, v1::CellStatus* proto);
Status StatusFromProto(const v1::CellStatus& proto);

}  // namespace robotteam::robotsim
