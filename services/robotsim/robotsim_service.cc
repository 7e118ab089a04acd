#include "services/robotsim/robotsim_service.h"

#include <string>
#include <vector>

#include "services/robotsim/cell_wire.h"

namespace robotteam::robotsim {

RobotSimService::RobotSimService(robots::SimTiming timing, robots::ArmConfig arm,
                                 const server::Authorizer& auth)
    : auth_(auth),
      kinematics_(arm),
      cell_(std::make_unique<robots::SimCell>(timing, &kinematics_)) {}

grpc::Status RobotSimService::ResetCell(grpc::ServerContext* ctx,
                                        const v1::ResetCellRequest* request, v1::CellState* reply) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotCell, "ResetCell");
  std::vector<robots::BlockState> blocks;
  for (int i = 0; i < request->blocks_size(); ++i) {
    RT_ASSIGN_OR_RETURN_GRPC(b, BlockFromProto(request->blocks(i), "blocks[" + std::to_string(i) + "]"));
    if (b.area != robots::BlockArea::kMaterial) {
      return server::ToGrpc(Status::InvalidArgument(
          "blocks[" + std::to_string(i) + "]: block " + std::to_string(b.id) + " is in the " +
          robots::BlockAreaName(b.area) + " area; a reset lays blocks in the material area only"));
    }
    blocks.push_back(b);
  }
  RT_ASSIGN_OR_RETURN_GRPC(ready, JointsFromProto(request->arm_ready(), "arm_ready"));
  if (Status s = kinematics_.CheckLimits(ready); !s.ok()) {
    return server::ToGrpc(s.WithContext("arm_ready"));
  }
  std::lock_guard lock(mu_);
  if (Status s = cell_->Reset(blocks, ready); !s.ok()) return server::ToGrpc(s);
  CellStateToProto(*cell_, reply);
  return grpc::Status::OK;
}

grpc::Status RobotSimService::CommandMobile(grpc::ServerContext* ctx,
                                            const v1::MobileCommand* request,
                                            v1::CommandReply* reply) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotCell, "CommandMobile");
  if (request->robot() < 0 || request->robot() >= robots::kRobotCount) {
    return server::ToGrpc(Status::InvalidArgument("robot: " + std::to_string(request->robot()) +
                                                  " is not a mobile robot (0.." +
                                                  std::to_string(robots::kRobotCount - 1) + ")"));
  }
  std::lock_guard lock(mu_);
  robots::MobileRobotDriver& d = cell_->mobile(request->robot());
  Status result;
  switch (request->command_case()) {
    case v1::MobileCommand::kNavigateTo:
      result = d.NavigateTo(PoseFromProto(request->navigate_to().goal()));
      break;
    case v1::MobileCommand::kDriveStraight:
      result = d.DriveStraight(request->drive_straight().metres(),
                               request->drive_straight().touch_block());
      break;
    case v1::MobileCommand::kGrip: result = d.Grip(request->grip().block_id()); break;
    case v1::MobileCommand::kRelease: result = d.Release(); break;
    case v1::MobileCommand::kStop: d.Stop(); break;
    case v1::MobileCommand::COMMAND_NOT_SET:
      return server::ToGrpc(Status::InvalidArgument("command: required"));
  }
  StatusToProto(result, reply->mutable_status());
  CellStateToProto(*cell_, reply->mutable_state());
  return grpc::Status::OK;
}

grpc::Status RobotSimService::CommandArm(grpc::ServerContext* ctx, const v1::ArmCommand* request,
                                         v1::CommandReply* reply) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotCell, "CommandArm");
  std::lock_guard lock(mu_);
  robots::ArmDriver& arm = cell_->arm();
  Status result;
  switch (request->command_case()) {
    case v1::ArmCommand::kMoveTo: {
      RT_ASSIGN_OR_RETURN_GRPC(q, JointsFromProto(request->move_to().joints(), "move_to.joints"));
      result = arm.MoveTo(q, request->move_to().seconds());
      break;
    }
    case v1::ArmCommand::kSetMagnet:
      result = arm.SetMagnet(request->set_magnet().on(), request->set_magnet().seconds());
      break;
    case v1::ArmCommand::kStop: arm.Stop(); break;
    case v1::ArmCommand::COMMAND_NOT_SET:
      return server::ToGrpc(Status::InvalidArgument("command: required"));
  }
  StatusToProto(result, reply->mutable_status());
  CellStateToProto(*cell_, reply->mutable_state());
  return grpc::Status::OK;
}

grpc::Status RobotSimService::ChangeBlock(grpc::ServerContext* ctx, const v1::BlockChange* request,
                                          v1::CellState* reply) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotCell, "ChangeBlock");
  std::lock_guard lock(mu_);
  switch (request->change_case()) {
    case v1::BlockChange::kPut: {
      RT_ASSIGN_OR_RETURN_GRPC(b, BlockFromProto(request->put(), "put"));
      cell_->UpdateBlock(b);
      break;
    }
    case v1::BlockChange::kRemove: cell_->RemoveBlock(request->remove()); break;
    case v1::BlockChange::CHANGE_NOT_SET:
      return server::ToGrpc(Status::InvalidArgument("change: required (put or remove)"));
  }
  CellStateToProto(*cell_, reply);
  return grpc::Status::OK;
}

grpc::Status RobotSimService::Advance(grpc::ServerContext* ctx, const v1::AdvanceRequest* request,
                                      v1::CellState* reply) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotCell, "Advance");
  if (!(request->dt() > 0 && request->dt() <= 1.0)) {
    return server::ToGrpc(Status::InvalidArgument("dt: " + std::to_string(request->dt()) +
                                                  " s is not in (0, 1]"));
  }
  std::lock_guard lock(mu_);
  cell_->Advance(request->dt());
  CellStateToProto(*cell_, reply);
  return grpc::Status::OK;
}

}  // namespace robotteam::robotsim
