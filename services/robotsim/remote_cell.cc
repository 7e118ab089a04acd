#include "services/robotsim/remote_cell.h"

#include <grpcpp/grpcpp.h>

#include <string>
#include <utility>

#include "core/robots/geometry.h"
#include "services/common/server.h"

namespace robotteam::robotsim {
namespace {

// Who a failed call of the whole cell leaves without a driver.
std::string EveryRobot() {
  std::string who;
  for (int r = 0; r < robots::kRobotCount; ++r) who += robots::RobotName(r) + ", ";
  return who.substr(0, who.size() - 2) + " and the arm";
}

}  // namespace

class RemoteCell::Mobile : public robots::MobileRobotDriver {
 public:
  Mobile(RemoteCell* cell, int index) : cell_(cell), index_(index) {}
  Status NavigateTo(const robots::Pose2& goal) override {
    v1::MobileCommand c;
    PoseToProto(goal, c.mutable_navigate_to()->mutable_goal());
    return Send(c);
  }
  Status DriveStraight(double metres, int touch_block) override {
    v1::MobileCommand c;
    c.mutable_drive_straight()->set_metres(metres);
    c.mutable_drive_straight()->set_touch_block(touch_block);
    return Send(c);
  }
  Status Grip(int block_id) override {
    v1::MobileCommand c;
    c.mutable_grip()->set_block_id(block_id);
    return Send(c);
  }
  Status Release() override {
    v1::MobileCommand c;
    c.mutable_release();
    return Send(c);
  }
  robots::MobileFeedback Feedback() const override {
    return cell_->state_.mobile[static_cast<size_t>(index_)];
  }
  void Stop() override {
    v1::MobileCommand c;
    c.mutable_stop();
    (void)Send(c);  // a lost cell is reported by Health
  }

 private:
  Status Send(v1::MobileCommand& c) {
    c.set_robot(index_);
    v1::CommandReply reply;
    RT_RETURN_IF_ERROR(cell_->Call(
        robots::RobotName(index_),
        [&](grpc::ClientContext* ctx) { return cell_->stub_->CommandMobile(ctx, c, &reply); },
        [&]() -> const v1::CellState& { return reply.state(); }));
    return StatusFromProto(reply.status());
  }
  RemoteCell* cell_;
  int index_;
};

class RemoteCell::Arm : public robots::ArmDriver {
 public:
  explicit Arm(RemoteCell* cell) : cell_(cell) {}
  Status MoveTo(const robots::JointAngles& target, double seconds) override {
    v1::ArmCommand c;
    JointsToProto(target, c.mutable_move_to()->mutable_joints());
    c.mutable_move_to()->set_seconds(seconds);
    return Send(c);
  }
  Status SetMagnet(bool on, double seconds) override {
    v1::ArmCommand c;
    c.mutable_set_magnet()->set_on(on);
    c.mutable_set_magnet()->set_seconds(seconds);
    return Send(c);
  }
  robots::ArmFeedback Feedback() const override { return cell_->state_.arm; }
  void Stop() override {
    v1::ArmCommand c;
    c.mutable_stop();
    (void)Send(c);
  }

 private:
  Status Send(const v1::ArmCommand& c) {
    v1::CommandReply reply;
    RT_RETURN_IF_ERROR(cell_->Call(
        "the arm", [&](grpc::ClientContext* ctx) { return cell_->stub_->CommandArm(ctx, c, &reply); },
        [&]() -> const v1::CellState& { return reply.state(); }));
    return StatusFromProto(reply.status());
  }
  RemoteCell* cell_;
};

RemoteCell::RemoteCell(server::ChannelOptions options, std::chrono::milliseconds timeout)
    : options_(std::move(options)),
      timeout_(timeout),
      stub_(v1::RobotCell::NewStub(server::MakeChannel(options_))) {
  for (int r = 0; r < robots::kRobotCount; ++r) mobile_[r] = std::make_unique<Mobile>(this, r);
  arm_ = std::make_unique<Arm>(this);
}

RemoteCell::~RemoteCell() = default;

robots::MobileRobotDriver& RemoteCell::mobile(int r) { return *mobile_[r]; }
robots::ArmDriver& RemoteCell::arm() { return *arm_; }

template <typename Invoke, typename State>
Status RemoteCell::Call(const std::string& who, Invoke invoke, State state) {
  if (!lost_.ok()) return lost_;
  grpc::ClientContext ctx;
  server::PrepareContext(&ctx, options_, timeout_);
  const grpc::Status s = invoke(&ctx);
  if (!s.ok()) {
    const Status why = server::FromGrpc(s);
    // INVALID_ARGUMENT and the like are the cell refusing this request: the cell is still there.
    const bool transport = why.code() == StatusCode::kUnavailable ||
                           why.code() == StatusCode::kDeadlineExceeded ||
                           why.code() == StatusCode::kCancelled || why.code() == StatusCode::kUnknown ||
                           why.code() == StatusCode::kInternal;
    if (!transport) return why;
    lost_ = Status::Unavailable(who + ": the robot cell at " + options_.address +
                                " does not answer (" + std::string(StatusCodeName(why.code())) +
                                ": " + why.message() + ")");
    return lost_;
  }
  return Take(state());
}

Status RemoteCell::Take(const v1::CellState& state) {
  StatusOr<CellSnapshot> snap = CellStateFromProto(state);
  if (!snap.ok()) {
    lost_ = Status::Internal("the robot cell at " + options_.address + " sent a bad state: " +
                             snap.status().message());
    return lost_;
  }
  state_ = std::move(*snap);
  return Status::Ok();
}

void RemoteCell::UpdateBlock(const robots::BlockState& b) {
  v1::BlockChange change;
  BlockToProto(b, change.mutable_put());
  SendChange(change);
}

void RemoteCell::RemoveBlock(int id) {
  v1::BlockChange change;
  change.set_remove(id);
  SendChange(change);
}

void RemoteCell::SendChange(const v1::BlockChange& change) {
  v1::CellState reply;
  (void)Call(EveryRobot(), [&](grpc::ClientContext* ctx) { return stub_->ChangeBlock(ctx, change, &reply); },
             [&]() -> const v1::CellState& { return reply; });
}

void RemoteCell::Advance(double dt) {
  v1::AdvanceRequest request;
  request.set_dt(dt);
  v1::CellState reply;
  (void)Call(EveryRobot(), [&](grpc::ClientContext* ctx) { return stub_->Advance(ctx, request, &reply); },
             [&]() -> const v1::CellState& { return reply; });
}

Status RemoteCell::Reset(const std::vector<robots::BlockState>& blocks,
                         const robots::JointAngles& arm_ready) {
  v1::ResetCellRequest request;
  for (const robots::BlockState& b : blocks) BlockToProto(b, request.add_blocks());
  JointsToProto(arm_ready, request.mutable_arm_ready());
  v1::CellState reply;
  lost_ = Status::Ok();  // a reset is how a cell that was lost is found again
  return Call(EveryRobot(), [&](grpc::ClientContext* ctx) { return stub_->ResetCell(ctx, request, &reply); },
              [&]() -> const v1::CellState& { return reply; });
}

}  // namespace robotteam::robotsim
