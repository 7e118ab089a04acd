#include "services/robotsim/cell_wire.h"

#include <string>

namespace robotteam::robotsim {
namespace {

v1::DriverActivity ActivityToProto(robots::DriverActivity a) {
  switch (a) {
    case robots::DriverActivity::kIdle: return v1::DRIVER_ACTIVITY_IDLE;
    case robots::DriverActivity::kRunning: return v1::DRIVER_ACTIVITY_RUNNING;
    case robots::DriverActivity::kSucceeded: return v1::DRIVER_ACTIVITY_SUCCEEDED;
    case robots::DriverActivity::kFailed: return v1::DRIVER_ACTIVITY_FAILED;
  }
  return v1::DRIVER_ACTIVITY_IDLE;
}

StatusOr<robots::DriverActivity> ActivityFromProto(int a, const std::string& where) {
  switch (a) {
    case v1::DRIVER_ACTIVITY_IDLE: return robots::DriverActivity::kIdle;
    case v1::DRIVER_ACTIVITY_RUNNING: return robots::DriverActivity::kRunning;
    case v1::DRIVER_ACTIVITY_SUCCEEDED: return robots::DriverActivity::kSucceeded;
    case v1::DRIVER_ACTIVITY_FAILED: return robots::DriverActivity::kFailed;
  }
  return Status::InvalidArgument(where + ": unknown driver activity " + std::to_string(a));
}

void BoxToProto(const robots::Obb& o, v1::CellBox* proto) {
  proto->set_cx(o.centre.x);
  proto->set_cy(o.centre.y);
  proto->set_heading(o.heading);
  proto->set_half_length(o.half_length);
  proto->set_half_width(o.half_width);
}

robots::Obb BoxFromProto(const v1::CellBox& proto) {
  return {{proto.cx(), proto.cy()}, proto.heading(), proto.half_length(), proto.half_width()};
}

}  // namespace

void PoseToProto(const robots::Pose2& p, v1::CellPose* proto) {
  proto->set_x(p.x);
  proto->set_y(p.y);
  proto->set_theta(p.theta);
}

robots::Pose2 PoseFromProto(const v1::CellPose& proto) {
  return {proto.x(), proto.y(), proto.theta()};
}

void JointsToProto(const robots::JointAngles& q, google::protobuf::RepeatedField<double>* proto) {
  proto->Clear();
  for (double v : q.q) proto->Add(v);
}

StatusOr<robots::JointAngles> JointsFromProto(const google::protobuf::RepeatedField<double>& proto,
                                              const std::string& where) {
  if (proto.size() != robots::kArmJoints) {
    return Status::InvalidArgument(where + ": " + std::to_string(proto.size()) + " joints, expected " +
                                   std::to_string(robots::kArmJoints));
  }
  robots::JointAngles q;
  for (int j = 0; j < robots::kArmJoints; ++j) q.q[static_cast<size_t>(j)] = proto.Get(j);
  return q;
}

void StatusToProto(const Status& s, v1::CellStatus* proto) {
  proto->set_code(static_cast<int>(s.code()));
  proto->set_message(s.message());
}

Status StatusFromProto(const v1::CellStatus& proto) {
  if (proto.code() == 0) return Status::Ok();
  const bool known = proto.code() > 0 && proto.code() <= static_cast<int>(StatusCode::kUnauthenticated);
  return {known ? static_cast<StatusCode>(proto.code()) : StatusCode::kUnknown, proto.message()};
}

void BlockToProto(const robots::BlockState& b, v1::CellBlock* proto) {
  proto->set_id(b.id);
  proto->set_type(b.type);
  PoseToProto(b.pose, proto->mutable_pose());
  proto->set_z(b.z);
  proto->set_area(static_cast<v1::CellBlockArea>(b.area));
  proto->set_carrier(b.carrier);
  proto->set_slot(b.slot);
  proto->set_has_cell(b.cell.has_value());
  if (b.cell) {
    proto->set_level(b.cell->level);
    proto->set_row(b.cell->row);
    proto->set_col(b.cell->col);
  }
  proto->set_drop_seq(b.drop_seq);
}

StatusOr<robots::BlockState> BlockFromProto(const v1::CellBlock& proto, const std::string& where) {
  if (proto.area() < v1::CELL_BLOCK_AREA_MATERIAL || proto.area() > v1::CELL_BLOCK_AREA_CONSTRUCTION) {
    return Status::InvalidArgument(where + ".area: unknown area " + std::to_string(proto.area()));
  }
  if (proto.id() < 0 || proto.type() < 0) {
    return Status::InvalidArgument(where + ": negative id or type (id " + std::to_string(proto.id()) +
                                   ", type " + std::to_string(proto.type()) + ")");
  }
  robots::BlockState b;
  b.id = proto.id();
  b.type = proto.type();
  b.pose = PoseFromProto(proto.pose());
  b.z = proto.z();
  b.area = static_cast<robots::BlockArea>(proto.area());
  b.carrier = proto.carrier();
  b.slot = proto.slot();
  if (proto.has_cell()) b.cell = Cell{proto.level(), proto.row(), proto.col()};
  b.drop_seq = proto.drop_seq();
  return b;
}

void CellStateToProto(robots::RobotCell& cell, v1::CellState* proto) {
  proto->Clear();
  for (int r = 0; r < robots::kRobotCount; ++r) {
    const robots::MobileFeedback fb = cell.mobile(r).Feedback();
    v1::MobileFeedback* m = proto->add_mobile();
    PoseToProto(fb.pose, m->mutable_pose());
    m->set_battery(fb.battery);
    m->set_activity(ActivityToProto(fb.activity));
    StatusToProto(fb.error, m->mutable_error());
    m->set_held_block(fb.held_block);
    m->set_odometer(fb.odometer);
    m->set_waiting(fb.waiting);
    m->set_path_fallbacks(fb.path_fallbacks);
  }
  const robots::ArmFeedback arm = cell.arm().Feedback();
  JointsToProto(arm.joints, proto->mutable_arm()->mutable_joints());
  proto->mutable_arm()->set_magnet_on(arm.magnet_on);
  proto->mutable_arm()->set_activity(ActivityToProto(arm.activity));
  StatusToProto(arm.error, proto->mutable_arm()->mutable_error());
  const robots::WorldModel& w = cell.world();
  for (const robots::BlockState& b : w.blocks) BlockToProto(b, proto->add_blocks());
  for (int id : w.map.block_ids()) proto->add_obstacle_ids(id);
  for (size_t r = 0; r < static_cast<size_t>(robots::kRobotCount); ++r) {
    v1::RobotBody* body = proto->add_robots();
    PoseToProto(w.robot_pose[r], body->mutable_pose());
    body->set_carrying(w.robot_carrying[r]);
    for (const robots::Obb& o : w.reservation[r]) BoxToProto(o, body->add_reservation());
    body->set_waiting(w.waiting[r]);
  }
  proto->set_drops(w.drops);
}

StatusOr<CellSnapshot> CellStateFromProto(const v1::CellState& proto) {
  if (proto.mobile_size() != robots::kRobotCount || proto.robots_size() != robots::kRobotCount) {
    return Status::InvalidArgument("cell state: " + std::to_string(proto.mobile_size()) +
                                   " mobile feedbacks and " + std::to_string(proto.robots_size()) +
                                   " robot bodies, expected " + std::to_string(robots::kRobotCount));
  }
  CellSnapshot s;
  for (int r = 0; r < robots::kRobotCount; ++r) {
    const v1::MobileFeedback& m = proto.mobile(r);
    robots::MobileFeedback& fb = s.mobile[static_cast<size_t>(r)];
    fb.pose = PoseFromProto(m.pose());
    fb.battery = m.battery();
    StatusOr<robots::DriverActivity> a = ActivityFromProto(m.activity(), "mobile[" + std::to_string(r) + "].activity");
    if (!a.ok()) return a.status();
    fb.activity = *a;
    fb.error = StatusFromProto(m.error());
    fb.held_block = m.held_block();
    fb.odometer = m.odometer();
    fb.waiting = m.waiting();
    fb.path_fallbacks = m.path_fallbacks();
  }
  StatusOr<robots::JointAngles> q = JointsFromProto(proto.arm().joints(), "arm.joints");
  if (!q.ok()) return q.status();
  s.arm.joints = *q;
  s.arm.magnet_on = proto.arm().magnet_on();
  StatusOr<robots::DriverActivity> a = ActivityFromProto(proto.arm().activity(), "arm.activity");
  if (!a.ok()) return a.status();
  s.arm.activity = *a;
  s.arm.error = StatusFromProto(proto.arm().error());
  robots::WorldModel& w = s.world;
  w.blocks.reserve(static_cast<size_t>(proto.blocks_size()));
  for (int i = 0; i < proto.blocks_size(); ++i) {
    StatusOr<robots::BlockState> b = BlockFromProto(proto.blocks(i), "blocks[" + std::to_string(i) + "]");
    if (!b.ok()) return b.status();
    w.blocks.push_back(*b);
  }
  // The map in the cell's own order (the order decides which obstacle a message names first).
  for (int i = 0; i < proto.obstacle_ids_size(); ++i) {
    const robots::BlockState* b = w.Find(proto.obstacle_ids(i));
    if (b == nullptr) {
      return Status::InvalidArgument("obstacle_ids[" + std::to_string(i) + "]: block " +
                                     std::to_string(proto.obstacle_ids(i)) + " is not in blocks");
    }
    w.map.SetBlock(b->id, robots::BlockFootprint(b->pose));
  }
  for (size_t r = 0; r < static_cast<size_t>(robots::kRobotCount); ++r) {
    const v1::RobotBody& body = proto.robots(static_cast<int>(r));
    w.robot_pose[r] = PoseFromProto(body.pose());
    w.robot_carrying[r] = body.carrying();
    for (const v1::CellBox& o : body.reservation()) w.reservation[r].push_back(BoxFromProto(o));
    w.waiting[r] = body.waiting();
  }
  w.drops = proto.drops();
  return s;
}

}  // namespace robotteam::robotsim
