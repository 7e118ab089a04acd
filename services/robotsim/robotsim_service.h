// The robot simulator's gRPC service (robotcell.proto's RobotCell): a simulated cell (SimCell)
// driven over the wire, so that a gateway runs its team on robots in another process exactly as
// it would in process. One gateway drives it at a time; every call is serialised.
#pragma once

#include <memory>
#include <mutex>

#include "core/robots/arm.h"
#include "core/robots/sim_drivers.h"
#include "robotteam/v1/robotcell.grpc.pb.h"
#include "services/common/server.h"

namespace robotteam::robotsim {

class RobotSimService final : public v1::RobotCell::Service {
 public:
  // `auth` must outlive the service. The cell starts empty (ResetCell lays it out).
  RobotSimService(robots::SimTiming timing, robots::ArmConfig arm, const server::Authorizer& auth);

  grpc::Status ResetCell(grpc::ServerContext* ctx, const v1::ResetCellRequest* request,
                         v1::CellState* reply) override;
  grpc::Status CommandMobile(grpc::ServerContext* ctx, const v1::MobileCommand* request,
                             v1::CommandReply* reply) override;
  grpc::Status CommandArm(grpc::ServerContext* ctx, const v1::ArmCommand* request,
                          v1::CommandReply* reply) override;
  grpc::Status ChangeBlock(grpc::ServerContext* ctx, const v1::BlockChange* request,
                           v1::CellState* reply) override;
  grpc::Status Advance(grpc::ServerContext* ctx, const v1::AdvanceRequest* request,
                       v1::CellState* reply) override;

 private:
  const server::Authorizer& auth_;
  const robots::ArmKinematics kinematics_;
  std::mutex mu_;  // guards cell_
  std::unique_ptr<robots::SimCell> cell_;
};

}  // namespace robotteam::robotsim
