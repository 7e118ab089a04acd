// Durability: the real demostore process is killed with SIGKILL in the middle of ingest and
// restarted; every demonstration whose submit returned OK must be there, intact, and the file
// must pass SQLite's integrity check.
#include <fcntl.h>
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <mutex>
#include <random>
#include <regex>
#include <sstream>
#include <thread>

#include "core/generate.h"
#include "robotteam/v1/demostore.grpc.pb.h"
#include "services/common/convert.h"
#include "storage/sqlite_store.h"
#include "storage/store.h"
#include "tests/services/grpc_test_util.h"
#include "tests/util/service_process.h"

namespace robotteam {
namespace {

namespace v1 = robotteam::v1;

// A demostore child process on an ephemeral port.
class DemostoreProcess {
 public:
  DemostoreProcess(const std::string& db, const std::string& log) {
    pid_ = fork();
    if (pid_ == 0) {
      int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      dup2(fd, STDERR_FILENO);
      execl(DEMOSTORE_BINARY, DEMOSTORE_BINARY, "--db", db.c_str(), "--listen", "127.0.0.1:0",
            static_cast<char*>(nullptr));
      _exit(127);
    }
    // The bound port is in the start-up log line.
    const std::regex serving("serving on 127\\.0\\.0\\.1:([0-9]+)");
    for (int i = 0; i < 200 && address_.empty(); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
      std::ifstream in(log);
      std::stringstream text;
      text << in.rdbuf();
      std::smatch m;
      std::string s = text.str();
      if (std::regex_search(s, m, serving)) address_ = "127.0.0.1:" + m[1].str();
    }
  }
  ~DemostoreProcess() { Signal(SIGKILL); }
  void Signal(int signal) {
    if (pid_ <= 0) return;
    kill(pid_, signal);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
  }
  const std::string& address() const { return address_; }

 private:
  pid_t pid_ = -1;
  std::string address_;
};

TEST(DemostoreCrashTest, AcknowledgedDemonstrationsSurviveSigkill) {
  testing::TempDir dir;
  const std::string db = dir.File("store.db");
  std::mt19937_64 rng(20261213);
  std::map<std::string, v1::Demonstration> acknowledged;  // name -> what was sent
  std::mutex mu;

  for (int round = 0; round < 3; ++round) {
    DemostoreProcess server(db, dir.File("log" + std::to_string(round)));
    ASSERT_FALSE(server.address().empty()) << "demostore did not start";
    auto channel = grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials());
    std::atomic<bool> stop{false};
    std::vector<std::thread> writers;
    for (int w = 0; w < 4; ++w) {
      const uint64_t seed = rng();
      writers.emplace_back([&, w, seed] {
        std::mt19937_64 local(seed);
        auto stub = v1::DemonstrationStore::NewStub(channel);
        for (int i = 0; !stop; ++i) {
          Demonstration demo;
          demo.structure = RandomValidStructure(WorkspaceSpec::Default(), local, 0.5);
          demo.actions = RandomValidOrder(demo.structure, local);
          demo.demonstrator = "crash" + std::to_string(w);
          demo.source = DemoSource::kSynthetic;
          v1::SubmitDemonstrationRequest request;
          convert::DemonstrationToProto(demo, request.mutable_demonstration());
          request.set_client_request_id("r" + std::to_string(round) + "-" + std::to_string(w) +
                                        "-" + std::to_string(i));
          grpc::ClientContext ctx;
          ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
          v1::Demonstration out;
          if (stub->SubmitDemonstration(&ctx, request, &out).ok()) {
            std::lock_guard lock(mu);
            acknowledged[out.name()] = request.demonstration();
          }
        }
      });
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(300 + rng() % 700));
    server.Signal(SIGKILL);
    stop = true;
    for (auto& t : writers) t.join();
  }
  ASSERT_GT(acknowledged.size(), 10u);

  DemostoreProcess server(db, dir.File("log-final"));
  ASSERT_FALSE(server.address().empty());
  auto stub = v1::DemonstrationStore::NewStub(
      grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
  for (const auto& [name, sent] : acknowledged) {
    grpc::ClientContext ctx;
    v1::GetDemonstrationRequest request;
    request.set_name(name);
    v1::Demonstration got;
    ASSERT_TRUE(stub->GetDemonstration(&ctx, request, &got).ok()) << name << " lost";
    EXPECT_EQ(got.grid(), sent.grid()) << name;
    ASSERT_EQ(got.actions_size(), sent.actions_size()) << name;
    for (int i = 0; i < got.actions_size(); ++i) {
      EXPECT_EQ(got.actions(i).SerializeAsString(), sent.actions(i).SerializeAsString()) << name;
    }
  }
  server.Signal(SIGTERM);
  auto store = storage::SqliteStore::Open(db);
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  Status integrity = (*store)->IntegrityCheck();
  EXPECT_TRUE(integrity.ok()) << integrity.ToString();
}

// A --db URL that cannot connect stops the start before anything serves, naming the host and
// libpq's reason; the password in it is not logged.
TEST(DemostoreStartTest, AnUnreachablePostgresUrlFailsTheStartNamingHostAndReason) {
  testing::TempDir dir;
  testing::ServiceProcess store(
      DEMOSTORE_BINARY, {"--db", "postgresql://robotteam:secret@127.0.0.1:1/robotteam"},
      dir.File("store.log"));
  EXPECT_FALSE(store.Start(std::chrono::seconds(20)));
  const std::string log = store.Log();
  EXPECT_THAT(log, ::testing::HasSubstr(
                       "cannot open the database: UNAVAILABLE: connect to "
                       "postgresql://robotteam:***@127.0.0.1:1/robotteam: connection to server at "
                       "\"127.0.0.1\", port 1 failed: Connection refused"));
  EXPECT_THAT(log, ::testing::Not(::testing::HasSubstr("serving on")));
  EXPECT_THAT(log, ::testing::Not(::testing::HasSubstr("secret")));
}

}  // namespace
}  // namespace robotteam
