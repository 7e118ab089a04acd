// The shared server bootstrap, through real channels on loopback: health, reflection, roles,
// limits and graceful shutdown.
#include <absl/synchronization/mutex.h>
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <malloc.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <thread>

#include "grpc/health/v1/health.grpc.pb.h"
#include "robotteam/v1/gateway.grpc.pb.h"
#include "services/common/client.h"
#include "services/common/server.h"
#include "tests/services/grpc_test_util.h"

namespace robotteam {
namespace {

using ::testing::HasSubstr;
using ::testing::IsSupersetOf;
namespace v1 = robotteam::v1;

// Exercises one method per role; the domain is not the point here.
class RoleProbeGateway final : public v1::RobotGateway::Service {
 public:
  explicit RoleProbeGateway(const server::Authorizer& auth) : auth_(auth) {}

  grpc::Status GetStatus(grpc::ServerContext* ctx, const v1::GetStatusRequest*,
                         v1::TeamStatus* out) override {
    RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "GetStatus");
    out->set_construction_grid("x....");
    return grpc::Status::OK;
  }
  grpc::Status Build(grpc::ServerContext* ctx, const v1::BuildRequest*, v1::Job*) override {
    RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "Build");
    return grpc::Status::OK;
  }
  grpc::Status InjectFault(grpc::ServerContext* ctx, const v1::InjectFaultRequest*,
                           v1::TeamStatus*) override {
    RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "InjectFault");
    return grpc::Status::OK;
  }
  // Sleeps for the requested milliseconds (given as the grid's length): an in-flight call.
  grpc::Status ExecutePlan(grpc::ServerContext* ctx, const v1::ExecutePlanRequest* request,
                           v1::Job* out) override {
    RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "ExecutePlan");
    started_ = true;
    std::this_thread::sleep_for(std::chrono::milliseconds(request->plan().grid().size()));
    out->set_name("jobs/slow");
    return grpc::Status::OK;
  }
  // Names a method that has no access rule.
  grpc::Status GetJob(grpc::ServerContext* ctx, const v1::GetJobRequest*, v1::Job*) override {
    RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "NoSuchMethod");
    return grpc::Status::OK;
  }
  std::atomic<bool> started_{false};

 private:
  const server::Authorizer& auth_;
};

class BootstrapTest : public ::testing::Test {
 protected:
  void StartHost(const std::string& tokens = "") {
    server::ServerOptions options;
    options.listen = "127.0.0.1:0";
    options.shutdown_grace_seconds = 5;
    if (!tokens.empty()) {
      options.token_file = dir_.File("tokens");
      testing::WriteFile(options.token_file, tokens);
    }
    host_ = std::make_unique<server::ServiceHost>("probe", options);
    service_ = std::make_unique<RoleProbeGateway>(host_->authorizer());
    host_->AddService(service_.get(), v1::RobotGateway::service_full_name());
    Status started = host_->Start();
    ASSERT_TRUE(started.ok()) << started.ToString();
    channel_ = grpc::CreateChannel(host_->address(), grpc::InsecureChannelCredentials());
  }

  grpc::StatusCode Call(const std::string& method, const std::string& token) {
    auto stub = v1::RobotGateway::NewStub(channel_);
    grpc::ClientContext ctx;
    server::PrepareContext(&ctx, {.address = host_->address(), .token = token},
                           std::chrono::seconds(5));
    grpc::Status status;
    if (method == "GetStatus") {
      v1::TeamStatus out;
      status = stub->GetStatus(&ctx, {}, &out);
    } else if (method == "Build") {
      v1::Job out;
      status = stub->Build(&ctx, {}, &out);
    } else {
      v1::TeamStatus out;
      status = stub->InjectFault(&ctx, {}, &out);
    }
    last_message_ = status.error_message();
    return status.error_code();
  }

  testing::TempDir dir_;
  std::unique_ptr<server::ServiceHost> host_;
  std::unique_ptr<RoleProbeGateway> service_;
  std::shared_ptr<grpc::Channel> channel_;
  std::string last_message_;
};

TEST_F(BootstrapTest, BindsLoopbackOnAnEphemeralPort) {
  StartHost();
  EXPECT_GT(host_->port(), 0);
  EXPECT_THAT(host_->address(), ::testing::StartsWith("127.0.0.1:"));
}

TEST_F(BootstrapTest, HealthReportsServingForServerAndService) {
  StartHost();
  auto health = grpc::health::v1::Health::NewStub(channel_);
  for (const std::string service : {"", "robotteam.v1.RobotGateway"}) {
    grpc::ClientContext ctx;
    grpc::health::v1::HealthCheckRequest request;
    request.set_service(service);
    grpc::health::v1::HealthCheckResponse response;
    ASSERT_TRUE(health->Check(&ctx, request, &response).ok()) << service;
    EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING) << service;
  }
}

TEST_F(BootstrapTest, HealthFollowsSetServing) {
  StartHost();
  host_->SetServing("robotteam.v1.RobotGateway", false);
  auto health = grpc::health::v1::Health::NewStub(channel_);
  grpc::ClientContext ctx;
  grpc::health::v1::HealthCheckRequest request;
  request.set_service("robotteam.v1.RobotGateway");
  grpc::health::v1::HealthCheckResponse response;
  ASSERT_TRUE(health->Check(&ctx, request, &response).ok());
  EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::NOT_SERVING);
}

TEST_F(BootstrapTest, ReflectionListsTheServiceHealthAndReflection) {
  StartHost();
  EXPECT_THAT(testing::ReflectionListServices(channel_),
              IsSupersetOf({"robotteam.v1.RobotGateway", "grpc.health.v1.Health",
                            "grpc.reflection.v1alpha.ServerReflection"}));
}

TEST_F(BootstrapTest, ReflectionDescribesHealthAndOurServices) {
  StartHost();
  EXPECT_EQ(testing::ReflectionDescribeSymbol(channel_, "grpc.health.v1.Health"), "");
  EXPECT_EQ(testing::ReflectionDescribeSymbol(channel_, "robotteam.v1.RobotGateway"), "");
}

TEST_F(BootstrapTest, OpenModeLetsEveryCallerThrough) {
  StartHost();
  EXPECT_EQ(Call("GetStatus", ""), grpc::StatusCode::OK);
  EXPECT_EQ(Call("InjectFault", ""), grpc::StatusCode::OK);
}

TEST_F(BootstrapTest, MissingTokenIsUnauthenticated) {
  StartHost("d-token demonstrator\n");
  EXPECT_EQ(Call("GetStatus", ""), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_THAT(last_message_, HasSubstr("missing token"));
}

TEST_F(BootstrapTest, UnknownTokenIsUnauthenticated) {
  StartHost("d-token demonstrator\n");
  EXPECT_EQ(Call("GetStatus", "wrong"), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_THAT(last_message_, HasSubstr("unknown or malformed bearer token"));
}

TEST_F(BootstrapTest, EachRoleReachesExactlyItsMethods) {
  StartHost("# tokens\nd-token demonstrator\no-token operator\na-token admin\n");
  struct Case {
    std::string token, method;
    grpc::StatusCode want;
  };
  const std::vector<Case> cases = {
      {"d-token", "GetStatus", grpc::StatusCode::OK},
      {"d-token", "Build", grpc::StatusCode::PERMISSION_DENIED},
      {"d-token", "InjectFault", grpc::StatusCode::PERMISSION_DENIED},
      {"o-token", "GetStatus", grpc::StatusCode::OK},
      {"o-token", "Build", grpc::StatusCode::OK},
      {"o-token", "InjectFault", grpc::StatusCode::PERMISSION_DENIED},
      {"a-token", "GetStatus", grpc::StatusCode::OK},
      {"a-token", "Build", grpc::StatusCode::OK},
      {"a-token", "InjectFault", grpc::StatusCode::OK},
  };
  for (const auto& c : cases) {
    EXPECT_EQ(Call(c.method, c.token), c.want) << c.token << " " << c.method << ": " << last_message_;
  }
  Call("InjectFault", "o-token");
  EXPECT_THAT(last_message_, HasSubstr("needs the admin role; the token has operator"));
}

TEST_F(BootstrapTest, HealthNeedsNoToken) {
  StartHost("a-token admin\n");
  auto health = grpc::health::v1::Health::NewStub(channel_);
  grpc::ClientContext ctx;
  grpc::health::v1::HealthCheckResponse response;
  EXPECT_TRUE(health->Check(&ctx, {}, &response).ok());
}

TEST_F(BootstrapTest, MethodWithoutRuleIsInternal) {
  StartHost();
  auto stub = v1::RobotGateway::NewStub(channel_);
  grpc::ClientContext ctx;
  v1::Job out;
  grpc::Status status = stub->GetJob(&ctx, {}, &out);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INTERNAL);
  EXPECT_THAT(status.error_message(), HasSubstr("no access rule for robotteam.v1.RobotGateway/NoSuchMethod"));
}

TEST_F(BootstrapTest, ServiceWithoutRolesIsRefusedAtStart) {
  server::ServiceHost host("probe", {});
  grpc::health::v1::Health::Service unguarded;
  host.AddService(&unguarded, "grpc.health.v1.Health");
  Status s = host.Start();
  EXPECT_EQ(s.code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message(), HasSubstr("grpc.health.v1.Health.Check declares no"));
}

TEST_F(BootstrapTest, BadTokenFileIsRefusedAtStartWithTheLine) {
  server::ServerOptions options;
  options.token_file = dir_.File("tokens");
  testing::WriteFile(options.token_file, "a admin\nb root\n");
  server::ServiceHost host("probe", options);
  RoleProbeGateway service(host.authorizer());
  host.AddService(&service, v1::RobotGateway::service_full_name());
  Status s = host.Start();
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("tokens:2: unknown role \"root\""));
}

TEST_F(BootstrapTest, BadListenAddressIsRefused) {
  server::ServerOptions options;
  options.listen = "nonsense";
  server::ServiceHost host("probe", options);
  Status s = host.Start();
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("is not HOST:PORT"));
}

TEST_F(BootstrapTest, PortInUseIsUnavailable) {
  StartHost();
  server::ServerOptions options;
  options.listen = host_->address();
  server::ServiceHost second("probe2", options);
  RoleProbeGateway service(second.authorizer());
  second.AddService(&service, v1::RobotGateway::service_full_name());
  Status s = second.Start();
  EXPECT_EQ(s.code(), StatusCode::kUnavailable);
  EXPECT_THAT(s.message(), HasSubstr("cannot listen on"));
}

TEST_F(BootstrapTest, ShutdownLetsInFlightCallsFinish) {
  StartHost();
  grpc::Status status;
  v1::Job job;
  std::thread caller([&] {
    auto stub = v1::RobotGateway::NewStub(channel_);
    grpc::ClientContext ctx;
    v1::ExecutePlanRequest request;
    request.mutable_plan()->set_grid(std::string(300, 'x'));  // sleeps 300 ms
    status = stub->ExecutePlan(&ctx, request, &job);
  });
  while (!service_->started_) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  host_->Shutdown();
  caller.join();
  EXPECT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(job.name(), "jobs/slow");
}

TEST_F(BootstrapTest, OversizeMessageIsRefused) {
  server::ServerOptions options;
  options.max_message_bytes = 4096;
  host_ = std::make_unique<server::ServiceHost>("probe", options);
  service_ = std::make_unique<RoleProbeGateway>(host_->authorizer());
  host_->AddService(service_.get(), v1::RobotGateway::service_full_name());
  ASSERT_TRUE(host_->Start().ok());
  auto stub = v1::RobotGateway::NewStub(
      grpc::CreateChannel(host_->address(), grpc::InsecureChannelCredentials()));
  grpc::ClientContext ctx;
  v1::BuildRequest request;
  request.set_grid(std::string(10000, 'x'));
  v1::Job out;
  EXPECT_EQ(stub->Build(&ctx, request, &out).error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
}

// TLS end to end with a certificate made here (openssl is a dependency, scripts/install-deps.sh).
TEST_F(BootstrapTest, TlsServesTlsClientsAndRefusesPlaintext) {
  const std::string cert = dir_.File("cert.pem"), key = dir_.File("key.pem");
  const std::string command = "openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost "
                              "-addext subjectAltName=DNS:localhost -keyout " + key + " -out " +
                              cert + " >/dev/null 2>&1";
  ASSERT_EQ(system(command.c_str()), 0) << "openssl could not make a certificate";
  server::ServerOptions options;
  options.tls_cert_file = cert;
  options.tls_key_file = key;
  options.token_file = dir_.File("tokens");
  testing::WriteFile(options.token_file, "a-token admin\n");
  server::ServiceHost host("tls", options);
  RoleProbeGateway service(host.authorizer());
  host.AddService(&service, v1::RobotGateway::service_full_name());
  ASSERT_TRUE(host.Start().ok());

  server::ChannelOptions tls{.address = host.address(), .token = "a-token", .tls_ca_file = cert,
                             .tls_server_name = "localhost"};
  auto stub = v1::RobotGateway::NewStub(server::MakeChannel(tls));
  {
    grpc::ClientContext ctx;
    server::PrepareContext(&ctx, tls, std::chrono::seconds(10));
    v1::TeamStatus out;
    grpc::Status s = stub->GetStatus(&ctx, {}, &out);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(out.construction_grid(), "x....");
  }
  {
    auto plain = v1::RobotGateway::NewStub(
        grpc::CreateChannel(host.address(), grpc::InsecureChannelCredentials()));
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(3));
    v1::TeamStatus out;
    EXPECT_EQ(plain->GetStatus(&ctx, {}, &out).error_code(), grpc::StatusCode::UNAVAILABLE);
  }
}

TEST_F(BootstrapTest, TlsNeedsBothCertificateAndKey) {
  server::ServerOptions options;
  options.tls_cert_file = dir_.File("cert.pem");
  server::ServiceHost host("tls", options);
  Status s = host.Start();
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("TLS needs both --tls-cert and --tls-key"));
}

TEST(TokenTableTest, ParsesRolesAndSkipsCommentsAndBlankLines) {
  auto t = server::TokenTable::Parse("# c\n\nabc admin\n  def   operator  \n", "f");
  ASSERT_TRUE(t.ok()) << t.status().ToString();
  EXPECT_EQ(t->size(), 2u);
  EXPECT_EQ(t->RoleOf("abc"), server::Role::kAdmin);
  EXPECT_EQ(t->RoleOf("def"), server::Role::kOperator);
  EXPECT_EQ(t->RoleOf("ghi"), server::Role::kNone);
}

TEST(TokenTableTest, DuplicateTokenNamesTheLine) {
  auto t = server::TokenTable::Parse("a admin\na operator\n", "tok");
  EXPECT_THAT(t.status().message(), HasSubstr("tok:2: duplicate token"));
}

TEST(TokenTableTest, MalformedLineNamesTheLine) {
  auto t = server::TokenTable::Parse("a admin extra\n", "tok");
  EXPECT_THAT(t.status().message(), HasSubstr("tok:1: expected `TOKEN ROLE`"));
}

TEST(TokenTableTest, MissingFileIsNotFound) {
  auto t = server::TokenTable::Load("/nonexistent/tokens");
  EXPECT_EQ(t.status().code(), StatusCode::kNotFound);
}

TEST(StatusTranslationTest, CodesMapOneToOne) {
  for (int code = 0; code <= 16; ++code) {
    Status s(static_cast<StatusCode>(code), code == 0 ? "" : "why");
    EXPECT_EQ(server::FromGrpc(server::ToGrpc(s)), s) << code;
  }
}

TEST(EnvNameTest, PrefixesAndUppercases) {
  EXPECT_EQ(server::EnvName("DEMOSTORE", "token-file"), "ROBOTTEAM_DEMOSTORE_TOKEN_FILE");
}

// The arenas glibc's malloc has made so far: malloc_info's XML has one <heap nr="..."> each.
int MallocArenas() {
  char* text = nullptr;
  size_t size = 0;
  FILE* out = open_memstream(&text, &size);
  malloc_info(0, out);
  fclose(out);
  int heaps = 0;
  for (const char* p = text; (p = std::strstr(p, "<heap nr=")) != nullptr; ++p) ++heaps;
  free(text);
  return heaps;
}

TEST(LimitMallocArenasTest, ManyThreadsAllocatingAtOnceShareTheCappedArenas) {
  ASSERT_EQ(std::getenv("MALLOC_ARENA_MAX"), nullptr) << "the test needs glibc's default";
  // glibc fixes its arena limit when it makes its second arena, as a service's main does not
  // before LimitMallocArenas; run with other tests in one process, this one comes too late.
  if (MallocArenas() > 1) GTEST_SKIP() << "arenas were made before this test (run it alone)";
  const int cap = server::LimitMallocArenas();
  ASSERT_GE(cap, 2);
  // Sixteen threads, each allocating while all the others are too: glibc's default (eight
  // arenas per core) would give most of them an arena of their own.
  constexpr int kThreads = 16;
  std::atomic<int> ready{0};
  std::atomic<bool> go{false};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&] {
      ++ready;
      while (!go) std::this_thread::yield();
      std::vector<std::unique_ptr<char[]>> blocks;
      for (int i = 0; i < 2000; ++i) blocks.emplace_back(new char[64 + i % 512]);
      ++ready;
      while (ready < 2 * kThreads) std::this_thread::yield();  // every thread holds its blocks
    });
  }
  while (ready < kThreads) std::this_thread::yield();
  go = true;
  for (std::thread& t : threads) t.join();
  EXPECT_LE(MallocArenas(), cap);
}

// Takes two mutexes in one order, then in the other: what abseil's lock-order checking reports.
void TakeTwoLocksInBothOrders() {
  absl::Mutex a, b;
  {
    absl::MutexLock first(&a);
    absl::MutexLock second(&b);
  }
  absl::MutexLock first(&b);
  absl::MutexLock second(&a);
}

TEST(LockOrderCheckingTest, DebiansAbseilChecksEveryLockUntilTheServicesTurnItOff) {
  // Debian's abseil is built without NDEBUG: the check is on, and aborts on an inversion. (If a
  // later abseil leaves it off, there is nothing to turn off and this part is moot.)
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_DEATH(TakeTwoLocksInBothOrders(), "Potential Mutex deadlock");
  server::DisableLockOrderChecking();
  TakeTwoLocksInBothOrders();  // no check, no abort
}

}  // namespace
}  // namespace robotteam
