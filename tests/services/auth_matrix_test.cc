// Every RPC of the DemonstrationStore, called with no token, a wrong token and each role's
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

TEST(AuthMatrixTest, DemonstrationStoreEnforcesEveryDeclaredRole) {
  testing::TempDir dir;
  auto store = storage::Store::Open(dir.File("store.db"));
  ASSERT_TRUE(store.ok());
  server::ServerOptions options;
  options.token_file = dir.File("tokens");
  testing::WriteFile(options.token_file, "d-tok demonstrator\no-tok operator\na-tok admin\n");
  server::ServiceHost host("demostore", options);
  demostore::DemostoreService service(**store, host.authorizer());
  host.AddService(&service, v1::DemonstrationStore::service_full_name());
  host.OnShutdown([&] { service.Shutdown(); });
  ASSERT_TRUE(host.Start().ok());
  auto channel = grpc::CreateChannel(host.address(), grpc::InsecureChannelCredentials());

  const auto* descriptor = google::protobuf::DescriptorPool::generated_pool()->FindServiceByName(
      v1::DemonstrationStore::service_full_name());
  ASSERT_NE(descriptor, nullptr);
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
  EXPECT_GE(descriptor->method_count(), 20);
  host.Shutdown();
}

}  // namespace
}  // namespace robotteam
