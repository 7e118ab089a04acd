// Every RPC of every service, called with no token, a wrong token and each role's
// token: UNAUTHENTICATED, UNAUTHENTICATED, and PERMISSION_DENIED below the method's declared
// role, anything else at or above it. The expected role comes from the proto option, and the
// calls are raw (empty request bytes), so a new method is covered without touching this test.
#include <gmock/gmock.h>
#include <google/protobuf/descriptor.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/support/sync_stream.h>
#include <gtest/gtest.h>

#include "robotteam/v1/common.pb.h"
#include "robotteam/v1/demostore.grpc.pb.h"
#include "services/common/server.h"
#include "services/demostore/demostore_service.h"
#include "services/gateway/gateway_service.h"
#include "services/gateway/team_control.h"
#include "services/trainer/job_manager.h"
#include "services/trainer/trainer_service.h"
#include "tests/services/service_fixtures.h"
#include "tests/services/grpc_test_util.h"

namespace robotteam {
namespace {

namespace v1 = robotteam::v1;

// Calls `method` with one empty message (valid for every request type) and returns the status.
grpc::Status RawCall(const std::shared_ptr<grpc::Channel>& channel, const std::string& method,
                     const std::string& token) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
  if (!token.empty()) ctx.AddMetadata("authorization", "Bearer " + token);
  grpc::internal::RpcMethod rpc(method.c_str(), grpc::internal::RpcMethod::BIDI_STREAMING);
  std::unique_ptr<grpc::ClientReaderWriter<grpc::ByteBuffer, grpc::ByteBuffer>> stream(
      grpc::internal::ClientReaderWriterFactory<grpc::ByteBuffer, grpc::ByteBuffer>::Create(
          channel.get(), rpc, &ctx));
  grpc::Slice nothing("");
  grpc::ByteBuffer message(&nothing, 1);
  stream->Write(message);
  stream->WritesDone();
  grpc::ByteBuffer ignored;
  while (stream->Read(&ignored)) {
  }
  return stream->Finish();
}

constexpr char kTokens[] = "d-tok demonstrator\no-tok operator\na-tok admin\n";

// Calls every method of `service` on `channel` with no token, a wrong one and each role's.
void ExpectEveryDeclaredRoleEnforced(const std::shared_ptr<grpc::Channel>& channel,
                                     const std::string& service) {
  const auto* descriptor =
      google::protobuf::DescriptorPool::generated_pool()->FindServiceByName(service);
  ASSERT_NE(descriptor, nullptr) << service;
  const std::vector<std::pair<std::string, int>> tokens = {
      {"d-tok", v1::ROLE_DEMONSTRATOR}, {"o-tok", v1::ROLE_OPERATOR}, {"a-tok", v1::ROLE_ADMIN}};
  int calls = 0;
  for (int m = 0; m < descriptor->method_count(); ++m) {
    const auto* method = descriptor->method(m);
    const std::string path = "/" + descriptor->full_name() + "/" + method->name();
    const int need = method->options().GetExtension(v1::min_role);
    ASSERT_NE(need, v1::ROLE_UNSPECIFIED) << path;

    EXPECT_EQ(RawCall(channel, path, "").error_code(), grpc::StatusCode::UNAUTHENTICATED) << path;
    EXPECT_EQ(RawCall(channel, path, "wrong").error_code(), grpc::StatusCode::UNAUTHENTICATED)
        << path;
    for (const auto& [token, role] : tokens) {
      grpc::StatusCode code = RawCall(channel, path, token).error_code();
      ++calls;
      if (role < need) {
        EXPECT_EQ(code, grpc::StatusCode::PERMISSION_DENIED) << path << " with " << token;
      } else {
        EXPECT_NE(code, grpc::StatusCode::PERMISSION_DENIED) << path << " with " << token;
        EXPECT_NE(code, grpc::StatusCode::UNAUTHENTICATED) << path << " with " << token;
        EXPECT_NE(code, grpc::StatusCode::INTERNAL) << path << " with " << token;
      }
    }
  }
  EXPECT_EQ(calls, 3 * descriptor->method_count());
}

server::ServerOptions WithTokens(const testing::TempDir& dir) {
  server::ServerOptions options;
  options.token_file = dir.File("tokens");
  testing::WriteFile(options.token_file, kTokens);
  return options;
}

std::shared_ptr<grpc::Channel> ChannelTo(const server::ServiceHost& host) {
  return grpc::CreateChannel(host.address(), grpc::InsecureChannelCredentials());
}

TEST(AuthMatrixTest, DemonstrationStoreEnforcesEveryDeclaredRole) {
  testing::TempDir dir;
  auto store = storage::Store::Open(dir.File("store.db"));
  ASSERT_TRUE(store.ok());
  server::ServiceHost host("demostore", WithTokens(dir));
  demostore::DemostoreService service(**store, host.authorizer());
  host.AddService(&service, v1::DemonstrationStore::service_full_name());
  host.OnShutdown([&] { service.Shutdown(); });
  ASSERT_TRUE(host.Start().ok());
  ExpectEveryDeclaredRoleEnforced(ChannelTo(host), v1::DemonstrationStore::service_full_name());
  host.Shutdown();
}

TEST(AuthMatrixTest, TrainerEnforcesEveryDeclaredRole) {
  testing::TempDir dir;
  testing::StoreServer store;
  server::StoreClient client({.address = store.address()});
  trainer::JobManager jobs({.data_dir = dir.path()}, client);
  ASSERT_TRUE(jobs.Start().ok());
  server::ServiceHost host("trainer", WithTokens(dir));
  trainer::TrainerService service(jobs, client, host.authorizer());
  host.AddService(&service, v1::Trainer::service_full_name());
  host.OnShutdown([&] { jobs.Shutdown(); });
  ASSERT_TRUE(host.Start().ok());
  ExpectEveryDeclaredRoleEnforced(ChannelTo(host), v1::Trainer::service_full_name());
  host.Shutdown();
}

TEST(AuthMatrixTest, PredictorEnforcesEveryDeclaredRole) {
  testing::TempDir dir;
  testing::StoreServer store;
  server::StoreClient client({.address = store.address()});
  predictor::ModelSource models(client, {});
  server::ServiceHost host("predictor", WithTokens(dir));
  predictor::PredictorService service(models, host.authorizer());
  host.AddService(&service, v1::Predictor::service_full_name());
  host.OnShutdown([&] { models.Shutdown(); });
  ASSERT_TRUE(host.Start().ok());
  models.Start();
  ExpectEveryDeclaredRoleEnforced(ChannelTo(host), v1::Predictor::service_full_name());
  host.Shutdown();
}

TEST(AuthMatrixTest, RobotGatewayEnforcesEveryDeclaredRole) {
  testing::TempDir dir;
  testing::StoreServer store;
  server::StoreClient client({.address = store.address()});
  gateway::StoreSink sink(client);
  gateway::PredictorPlanSource planner({.address = "127.0.0.1:1"}, std::chrono::milliseconds(200));
  auto executor = robots::TeamExecutor::Create(robots::TeamConfig{});
  ASSERT_TRUE(executor.ok());
  gateway::TeamControl team({.data_dir = dir.path()}, std::move(*executor), &planner, &sink,
                            nullptr);
  ASSERT_TRUE(team.Start().ok());
  server::ServiceHost host("gateway", WithTokens(dir));
  gateway::GatewayService service(team, host.authorizer());
  host.AddService(&service, v1::RobotGateway::service_full_name());
  host.OnShutdown([&] { team.Shutdown(); });
  ASSERT_TRUE(host.Start().ok());
  ExpectEveryDeclaredRoleEnforced(ChannelTo(host), v1::RobotGateway::service_full_name());
  host.Shutdown();
}

}  // namespace
}  // namespace robotteam
