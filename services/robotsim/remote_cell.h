// A robot cell in another process, driven over robotcell.proto: the gateway's side of the
// RobotCell protocol (robotsim serves the other side; so would a bridge to real hardware).
//
//   auto cell = std::make_unique<RemoteCell>(server::ChannelOptions{.address = "127.0.0.1:50055"});
//   StatusOr<std::unique_ptr<robots::TeamExecutor>> team =
//       robots::TeamExecutor::Create(config, std::move(cell));   // Create resets the cell
//
// Every call waits for its reply (at most `timeout`), and every reply carries the whole cell
// state, which becomes this side's world model and feedback; so the executor reads exactly what
// the remote cell holds. When a call fails at the transport (the process died, the network is
// gone, the deadline passed) the cell is lost: Health() says which robots and why, commands
// fail with that reason, and the executor stops the team. A later successful Reset (after the
// process is back) finds it again.
//
// Threads: like every RobotCell, used from one thread.
#pragma once

#include <chrono>
#include <memory>
#include <string>

#include "core/robots/cell.h"
#include "robotteam/v1/robotcell.grpc.pb.h"
#include "services/common/client.h"
#include "services/robotsim/cell_wire.h"

namespace robotteam::robotsim {

class RemoteCell : public robots::RobotCell {
 public:
  explicit RemoteCell(server::ChannelOptions options,
                      std::chrono::milliseconds timeout = std::chrono::seconds(2));
  ~RemoteCell() override;

  robots::MobileRobotDriver& mobile(int r) override;
  robots::ArmDriver& arm() override;
  const robots::WorldModel& world() const override { return state_.world; }
  void UpdateBlock(const robots::BlockState& b) override;
  void AddBlock(const robots::BlockState& b) override { UpdateBlock(b); }
  void RemoveBlock(int id) override;
  void Advance(double dt) override;
  // UNAVAILABLE "robot cell at ADDR: ..." when the cell cannot be reached; the remote side's
  // INVALID_ARGUMENT as it is.
  Status Reset(const std::vector<robots::BlockState>& blocks,
               const robots::JointAngles& arm_ready) override;
  Status Health() const override { return lost_; }

  const std::string& address() const { return options_.address; }

 private:
  class Mobile;
  class Arm;
  // Runs one call; on success takes state() (the reply's cell state, read after the call) as
  // the cell's; on a transport failure marks the cell lost, naming `who` ("mobile-1", "the
  // arm", or every robot), and returns why.
  template <typename Invoke, typename State>
  Status Call(const std::string& who, Invoke invoke, State state);
  Status Take(const v1::CellState& state);
  // A block change the executor made (a lost cell is reported by Health).
  void SendChange(const v1::BlockChange& change);

  server::ChannelOptions options_;
  std::chrono::milliseconds timeout_;
  std::unique_ptr<v1::RobotCell::Stub> stub_;
  CellSnapshot state_;
  Status lost_;
  std::unique_ptr<Mobile> mobile_[robots::kRobotCount];
  std::unique_ptr<Arm> arm_;
};

}  // namespace robotteam::robotsim
