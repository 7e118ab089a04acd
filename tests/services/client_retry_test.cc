// The retry policy of MakeChannel's channels (services/common/client.h), over real loopback gRPC:
// which methods are retried is checked against the proto descriptors, and a server that answers
// UNAVAILABLE, or goes away and comes back on the same port between calls, gets a read retried
// and a non-idempotent call sent once.
#include "services/common/client.h"

#include <google/protobuf/descriptor.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "grpc/health/v1/health.grpc.pb.h"
#include "robotteam/v1/demostore.grpc.pb.h"
#include "robotteam/v1/gateway.grpc.pb.h"
#include "robotteam/v1/predictor.grpc.pb.h"
#include "robotteam/v1/robotcell.grpc.pb.h"
#include "robotteam/v1/trainer.grpc.pb.h"

namespace robotteam {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;
using server::Retry;
namespace v1 = robotteam::v1;
namespace pb = google::protobuf;

// Linked here so that the generated pool has every file (the check below fails naming a file
// that is not).
const pb::Descriptor* const kLinked[] = {
    v1::GetWorkspaceRequest::descriptor(), v1::CreateTrainingJobRequest::descriptor(),
    v1::PredictNextRequest::descriptor(), v1::BuildRequest::descriptor(),
    v1::AdvanceRequest::descriptor(), grpc::health::v1::HealthCheckRequest::descriptor()};

// Every method of every service in proto/robotteam/v1/*.proto and of the health service, as
// "package.Service/Method".
std::map<std::string, const pb::MethodDescriptor*> ProtoMethods() {
  std::vector<std::string> files = {"grpc/health/v1/health.proto"};
  for (const auto& entry :
       std::filesystem::directory_iterator(std::string(ROBOTTEAM_PROTO_DIR) + "/robotteam/v1")) {
    if (entry.path().extension() == ".proto") {
      files.push_back("robotteam/v1/" + entry.path().filename().string());
    }
  }
  std::map<std::string, const pb::MethodDescriptor*> methods;
  for (const std::string& name : files) {
    const pb::FileDescriptor* file = pb::DescriptorPool::generated_pool()->FindFileByName(name);
    EXPECT_NE(file, nullptr) << name << " is not linked into this test: add one of its messages "
                             << "to kLinked";
    if (file == nullptr) continue;
    for (int s = 0; s < file->service_count(); ++s) {
      const pb::ServiceDescriptor* service = file->service(s);
      for (int m = 0; m < service->method_count(); ++m) {
        methods[service->full_name() + "/" + service->method(m)->name()] = service->method(m);
      }
    }
  }
  return methods;
}

TEST(MethodRetriesTest, EveryMethodOfEveryServiceIsClassifiedExactlyOnce) {
  ASSERT_EQ(std::size(kLinked), 6u);
  const auto methods = ProtoMethods();
  ASSERT_GE(methods.size(), 55u);  // the four services, the robot cell and health, as of this writing
  std::map<std::string, int> classified;
  for (const server::MethodRetry& m : server::MethodRetries()) ++classified[std::string(m.method)];
  for (const auto& [name, method] : methods) {
    EXPECT_EQ(classified[name], 1)
        << name << ": every method needs exactly one entry in services/common/client.cc's "
        << "kMethodRetries (kNever unless sending it twice is harmless)";
  }
  for (const auto& [name, count] : classified) {
    EXPECT_TRUE(methods.contains(name)) << name << " is classified but no proto defines it";
  }
}

// The request's client_request_id, at the top or in a message it holds (a job to create), as
// "job.client_request_id"; empty when it has none.
std::string RequestIdField(const pb::Descriptor* request) {
  auto keyed = [](const pb::Descriptor* d) {
    const pb::FieldDescriptor* f = d->FindFieldByName("client_request_id");
    return f != nullptr && f->type() == pb::FieldDescriptor::TYPE_STRING && !f->is_repeated();
  };
  if (keyed(request)) return "client_request_id";
  for (int i = 0; i < request->field_count(); ++i) {
    const pb::FieldDescriptor* f = request->field(i);
    if (f->type() == pb::FieldDescriptor::TYPE_MESSAGE && !f->is_repeated() &&
        keyed(f->message_type())) {
      return f->name() + ".client_request_id";
    }
  }
  return "";
}

TEST(MethodRetriesTest, IdempotencyKeyIsExactlyTheUnaryRequestsThatCarryOne) {
  const auto methods = ProtoMethods();
  for (const server::MethodRetry& m : server::MethodRetries()) {
    const pb::MethodDescriptor* method = methods.at(std::string(m.method));
    const std::string key = RequestIdField(method->input_type());
    // A client stream's items carry their own (optional) ids: never retried as a whole.
    const bool keyed = !key.empty() && !method->client_streaming();
    EXPECT_EQ(m.retry == Retry::kIdempotencyKey, keyed)
        << m.method << (keyed ? ": its request has " + key + ", so it is kIdempotencyKey"
                              : ": kIdempotencyKey needs a unary request with a client_request_id");
  }
  EXPECT_EQ(RequestIdField(methods.at("robotteam.v1.Trainer/CreateTrainingJob")->input_type()),
            "job.client_request_id");
}

TEST(MethodRetriesTest, NoClientStreamIsRetried) {
  // gRPC keeps at most 256 KiB of a client stream for a retry, past which it gives up silently.
  const auto methods = ProtoMethods();
  for (const server::MethodRetry& m : server::MethodRetries()) {
    if (m.retry == Retry::kNever) continue;
    EXPECT_FALSE(methods.at(std::string(m.method))->client_streaming()) << m.method;
  }
}

TEST(MethodRetriesTest, TheServiceConfigRetriesExactlyTheSafeMethodsOnUnavailable) {
  const nlohmann::json config = nlohmann::json::parse(server::RetryServiceConfig());
  ASSERT_EQ(config["methodConfig"].size(), 1u);
  const nlohmann::json& entry = config["methodConfig"][0];
  EXPECT_EQ(entry["retryPolicy"]["maxAttempts"], 4);
  EXPECT_EQ(entry["retryPolicy"]["initialBackoff"], "0.100s");
  EXPECT_EQ(entry["retryPolicy"]["maxBackoff"], "1.000s");
  EXPECT_EQ(entry["retryPolicy"]["backoffMultiplier"], 2);
  EXPECT_EQ(entry["retryPolicy"]["retryableStatusCodes"], nlohmann::json::array({"UNAVAILABLE"}));
  std::set<std::string> named;
  for (const auto& name : entry["name"]) {
    named.insert(name["service"].get<std::string>() + "/" + name["method"].get<std::string>());
  }
  std::set<std::string> safe;
  for (const server::MethodRetry& m : server::MethodRetries()) {
    if (m.retry != Retry::kNever) safe.insert(std::string(m.method));
  }
  EXPECT_EQ(named, safe);
  EXPECT_TRUE(named.contains("robotteam.v1.DemonstrationStore/GetWorkspace"));
  EXPECT_FALSE(named.contains("robotteam.v1.DemonstrationStore/DeleteStructure"));
  EXPECT_FALSE(named.contains("robotteam.v1.RobotGateway/EmergencyStop"));
}

// A store that counts its calls and answers the next `failures` of them with `code`.
class FlakyStore final : public v1::DemonstrationStore::Service {
 public:
  void FailNext(int failures, grpc::StatusCode code = grpc::StatusCode::UNAVAILABLE) {
    std::lock_guard lock(mu_);
    failures_ = failures;
    code_ = code;
  }
  int Calls(const std::string& method) {
    std::lock_guard lock(mu_);
    return calls_[method];
  }
  std::vector<std::string> RequestIds() {
    std::lock_guard lock(mu_);
    return request_ids_;
  }

  grpc::Status GetWorkspace(grpc::ServerContext*, const v1::GetWorkspaceRequest* request,
                            v1::Workspace* out) override {
    out->set_name(request->name());
    return Answer("GetWorkspace");
  }
  grpc::Status DeleteStructure(grpc::ServerContext*, const v1::DeleteStructureRequest*,
                               pb::Empty*) override {
    return Answer("DeleteStructure");
  }
  grpc::Status ListStructures(grpc::ServerContext*, const v1::ListStructuresRequest*,
                              v1::ListStructuresResponse* out) override {
    out->add_structures()->set_name("structures/1");
    return Answer("ListStructures");
  }
  grpc::Status PromoteModel(grpc::ServerContext*, const v1::PromoteModelRequest* request,
                            v1::Model* out) override {
    out->set_name(request->name());
    return Answer("PromoteModel");
  }
  grpc::Status SubmitDemonstration(grpc::ServerContext*,
                                   const v1::SubmitDemonstrationRequest* request,
                                   v1::Demonstration* out) override {
    {
      std::lock_guard lock(mu_);
      request_ids_.push_back(request->client_request_id());
    }
    out->set_client_request_id(request->client_request_id());
    return Answer("SubmitDemonstration");
  }

 private:
  grpc::Status Answer(const std::string& method) {
    std::lock_guard lock(mu_);
    ++calls_[method];
    if (failures_ == 0) return grpc::Status::OK;
    --failures_;
    return grpc::Status(code_, "flaky store: " + method + " refused");
  }

  std::mutex mu_;
  int failures_ = 0;
  grpc::StatusCode code_ = grpc::StatusCode::UNAVAILABLE;
  std::map<std::string, int> calls_;
  std::vector<std::string> request_ids_;
};

// A gRPC server on 127.0.0.1 serving `service`, on `port` (0: a free one).
class Server {
 public:
  Server(grpc::Service* service, int port) {
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:" + std::to_string(port),
                             grpc::InsecureServerCredentials(), &port_);
    builder.RegisterService(service);
    server_ = builder.BuildAndStart();
    if (server_ == nullptr || port_ == 0) throw std::runtime_error("cannot listen");
  }
  ~Server() {
    server_->Shutdown(std::chrono::system_clock::now());
    server_->Wait();
  }
  int port() const { return port_; }

 private:
  int port_ = 0;
  std::unique_ptr<grpc::Server> server_;
};

class ClientRetryTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = std::make_unique<Server>(&store_, 0);
    port_ = server_->port();
    stub_ = v1::DemonstrationStore::NewStub(server::MakeChannel({.address = Address()}));
  }
  std::string Address() const { return "127.0.0.1:" + std::to_string(port_); }

  grpc::Status GetWorkspace(v1::DemonstrationStore::Stub& stub) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    v1::GetWorkspaceRequest request;
    request.set_name("workspaces/default");
    v1::Workspace out;
    grpc::Status s = stub.GetWorkspace(&ctx, request, &out);
    if (s.ok()) {
      EXPECT_EQ(out.name(), "workspaces/default");
    }
    return s;
  }
  grpc::Status DeleteStructure(v1::DemonstrationStore::Stub& stub) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    v1::DeleteStructureRequest request;
    request.set_name("structures/1");
    pb::Empty out;
    return stub.DeleteStructure(&ctx, request, &out);
  }
  grpc::Status Submit(const std::string& request_id, std::string* stored_id) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    v1::SubmitDemonstrationRequest request;
    request.mutable_demonstration()->set_grid("x..../...../.....|...../...../.....|...../...../.....");
    request.set_client_request_id(request_id);
    v1::Demonstration out;
    grpc::Status s = stub_->SubmitDemonstration(&ctx, request, &out);
    *stored_id = out.client_request_id();
    return s;
  }
  // Stops the server, and starts `next` on the same port after `gap` on another thread.
  std::thread RestartAfter(FlakyStore* next, std::chrono::milliseconds gap) {
    server_.reset();
    return std::thread([this, next, gap] {
      std::this_thread::sleep_for(gap);
      server_ = std::make_unique<Server>(next, port_);
    });
  }

  FlakyStore store_;
  std::unique_ptr<Server> server_;
  int port_ = 0;
  std::unique_ptr<v1::DemonstrationStore::Stub> stub_;
};

TEST_F(ClientRetryTest, AReadAnsweredUnavailableIsRetriedUntilItSucceeds) {
  store_.FailNext(2);
  grpc::Status s = GetWorkspace(*stub_);
  EXPECT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(store_.Calls("GetWorkspace"), 3);
}

TEST_F(ClientRetryTest, AReadGivesUpAfterFourAttemptsWithTheLastStatus) {
  store_.FailNext(100);
  const auto start = std::chrono::steady_clock::now();
  grpc::Status s = GetWorkspace(*stub_);
  const auto took = std::chrono::steady_clock::now() - start;
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(s.error_message(), "flaky store: GetWorkspace refused");
  EXPECT_EQ(store_.Calls("GetWorkspace"), 4);
  // Backoffs of 100, 200 and 400 ms, each +-20%.
  EXPECT_GE(took, std::chrono::milliseconds(500));
  EXPECT_LT(took, std::chrono::milliseconds(3000));
}

TEST_F(ClientRetryTest, OtherCodesAreNotRetried) {
  store_.FailNext(1, grpc::StatusCode::INTERNAL);
  grpc::Status s = GetWorkspace(*stub_);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INTERNAL);
  EXPECT_EQ(store_.Calls("GetWorkspace"), 1);
}

TEST_F(ClientRetryTest, ANonIdempotentCallAnsweredUnavailableIsSentOnce) {
  store_.FailNext(1);
  grpc::Status s = DeleteStructure(*stub_);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(s.error_message(), "flaky store: DeleteStructure refused");
  EXPECT_EQ(store_.Calls("DeleteStructure"), 1);
}

TEST_F(ClientRetryTest, AKeyedSubmitIsRetriedWithOneRequestIdForAllItsAttempts) {
  store_.FailNext(2);
  std::string stored;
  grpc::Status s = Submit("", &stored);
  ASSERT_TRUE(s.ok()) << s.error_message();
  std::vector<std::string> ids = store_.RequestIds();
  ASSERT_EQ(ids.size(), 3u);
  EXPECT_THAT(ids[0], StartsWith("rt-auto-"));
  EXPECT_EQ(ids[0].size(), 8u + 32u);
  EXPECT_EQ(ids[1], ids[0]);
  EXPECT_EQ(ids[2], ids[0]);
  EXPECT_EQ(stored, ids[0]);
  // A call of its own gets an id of its own; a caller's id is kept.
  ASSERT_TRUE(Submit("", &stored).ok());
  EXPECT_THAT(stored, StartsWith("rt-auto-"));
  EXPECT_NE(stored, ids[0]);
  ASSERT_TRUE(Submit("tablet-7", &stored).ok());
  EXPECT_EQ(stored, "tablet-7");
}

// rtctl (its own process) against the flaky store: its channels have the same policy.
int Rtctl(int port, const std::string& args) {
  const std::string command = std::string(RTCTL_BINARY) + " --store 127.0.0.1:" +
                              std::to_string(port) + " " + args + " >/dev/null 2>&1";
  const int status = std::system(command.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST_F(ClientRetryTest, RtctlRetriesAReadAndSendsAPromotionOnce) {
  store_.FailNext(2);
  EXPECT_EQ(Rtctl(port_, "structures list"), 0);
  EXPECT_EQ(store_.Calls("ListStructures"), 3);

  store_.FailNext(1);
  EXPECT_EQ(Rtctl(port_, "models promote 3"), 3);  // UNAVAILABLE: exit 3, unreachable
  EXPECT_EQ(store_.Calls("PromoteModel"), 1);
  EXPECT_EQ(Rtctl(port_, "models promote 3"), 0);
  EXPECT_EQ(store_.Calls("PromoteModel"), 2);
}

// A trainer whose first CreateTrainingJob answers UNAVAILABLE; it records each attempt's id.
class FlakyTrainer final : public v1::Trainer::Service {
 public:
  grpc::Status CreateTrainingJob(grpc::ServerContext*, const v1::CreateTrainingJobRequest* request,
                                 v1::TrainingJob* out) override {
    std::lock_guard lock(mu_);
    ids_.push_back(request->job().client_request_id());
    *out = request->job();
    return ids_.size() == 1 ? grpc::Status(grpc::StatusCode::UNAVAILABLE, "flaky trainer")
                            : grpc::Status::OK;
  }
  std::vector<std::string> ids() {
    std::lock_guard lock(mu_);
    return ids_;
  }

 private:
  std::mutex mu_;
  std::vector<std::string> ids_;
};

TEST(ClientRetryTrainerTest, ATrainingJobWithoutAnIdGetsOneInItsJobForAllAttempts) {
  FlakyTrainer trainer;
  Server host(&trainer, 0);
  auto stub = v1::Trainer::NewStub(
      server::MakeChannel({.address = "127.0.0.1:" + std::to_string(host.port())}));
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  v1::CreateTrainingJobRequest request;
  request.mutable_job()->set_test_fraction(0.25);
  v1::TrainingJob job;
  grpc::Status s = stub->CreateTrainingJob(&ctx, request, &job);
  ASSERT_TRUE(s.ok()) << s.error_message();
  const std::vector<std::string> ids = trainer.ids();
  ASSERT_EQ(ids.size(), 2u);
  EXPECT_THAT(ids[0], StartsWith("rt-auto-"));
  EXPECT_EQ(ids[1], ids[0]);
  EXPECT_EQ(job.client_request_id(), ids[0]);
  EXPECT_EQ(job.test_fraction(), 0.25);  // the rest of the request is untouched
}

TEST_F(ClientRetryTest, AReadSucceedsAcrossAServerRestartedOnTheSamePort) {
  ASSERT_TRUE(GetWorkspace(*stub_).ok());
  FlakyStore again;
  std::thread restart = RestartAfter(&again, std::chrono::milliseconds(150));
  grpc::Status s = GetWorkspace(*stub_);
  restart.join();
  EXPECT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(again.Calls("GetWorkspace"), 1);

  // The same with a channel that does not retry fails: the test can tell the two apart.
  auto plain = v1::DemonstrationStore::NewStub(
      grpc::CreateChannel(Address(), grpc::InsecureChannelCredentials()));
  ASSERT_TRUE(GetWorkspace(*plain).ok());
  FlakyStore third;
  restart = RestartAfter(&third, std::chrono::milliseconds(150));
  s = GetWorkspace(*plain);
  restart.join();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(third.Calls("GetWorkspace"), 0);
}

TEST_F(ClientRetryTest, ANonIdempotentCallFailsAtOnceWhileTheServerRestarts) {
  ASSERT_TRUE(DeleteStructure(*stub_).ok());
  FlakyStore again;
  std::thread restart = RestartAfter(&again, std::chrono::milliseconds(1000));
  const auto start = std::chrono::steady_clock::now();
  grpc::Status s = DeleteStructure(*stub_);
  const auto took = std::chrono::steady_clock::now() - start;
  restart.join();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_LT(took, std::chrono::milliseconds(1000));  // no attempt waited for the restart
  EXPECT_EQ(again.Calls("DeleteStructure"), 0);
  EXPECT_EQ(store_.Calls("DeleteStructure"), 1);
  // Once it is back, the next call goes through.
  for (int i = 0; i < 50 && !DeleteStructure(*stub_).ok(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_GE(again.Calls("DeleteStructure"), 1);
}

}  // namespace
}  // namespace robotteam
