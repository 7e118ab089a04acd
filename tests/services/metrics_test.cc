// Prometheus metrics over real HTTP: a service's RPCs counted by method and code and timed, the
// store's database size, the flag on the demostore binary, and a taken port refused at start.
#include <arpa/inet.h>
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <string>
#include <thread>

#include "robotteam/v1/demostore.grpc.pb.h"
#include "services/common/server.h"
#include "services/demostore/demostore_service.h"
#include "storage/store.h"
#include "tests/util/service_process.h"
#include "tests/util/temp_dir.h"

namespace robotteam {
namespace {

using ::testing::HasSubstr;
using ::testing::MatchesRegex;

// GET http://127.0.0.1:PORT/metrics: the body, or "" when nothing answers.
std::string Scrape(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    close(fd);
    return "";
  }
  const std::string request = "GET /metrics HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n";
  if (write(fd, request.data(), request.size()) != static_cast<ssize_t>(request.size())) {
    close(fd);
    return "";
  }
  std::string response;
  char buf[4096];
  for (ssize_t n; (n = read(fd, buf, sizeof buf)) > 0;) {
    response.append(buf, static_cast<size_t>(n));
  }
  close(fd);
  const size_t body = response.find("\r\n\r\n");
  return body == std::string::npos ? "" : response.substr(body + 4);
}

class MetricsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto store = storage::Store::Open(dir_.File("store.db"));
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    store_ = std::move(*store);
    server::ServerOptions options;
    options.metrics_listen = "127.0.0.1:0";
    host_ = std::make_unique<server::ServiceHost>("demostore", options);
    service_ = std::make_unique<demostore::DemostoreService>(*store_, host_->authorizer());
    host_->AddService(service_.get(), v1::DemonstrationStore::service_full_name());
    host_->metrics().AddGauge("robotteam_store_database_bytes", "Size of the database in bytes",
                              [this] { return static_cast<double>(*store_->DatabaseBytes()); });
    ASSERT_TRUE(host_->Start().ok());
    stub_ = v1::DemonstrationStore::NewStub(
        grpc::CreateChannel(host_->address(), grpc::InsecureChannelCredentials()));
  }
  void TearDown() override { host_->Shutdown(); }

  testing::TempDir dir_;
  std::unique_ptr<storage::Store> store_;
  std::unique_ptr<server::ServiceHost> host_;
  std::unique_ptr<demostore::DemostoreService> service_;
  std::unique_ptr<v1::DemonstrationStore::Stub> stub_;
};

TEST_F(MetricsTest, RpcsAreCountedByMethodAndCodeAndTimed) {
  ASSERT_GT(host_->metrics().port(), 0);
  for (int i = 0; i < 3; ++i) {
    grpc::ClientContext ctx;
    v1::GetWorkspaceRequest request;
    request.set_name("workspaces/default");
    v1::Workspace out;
    ASSERT_TRUE(stub_->GetWorkspace(&ctx, request, &out).ok());
  }
  {
    grpc::ClientContext ctx;
    v1::GetWorkspaceRequest request;
    request.set_name("workspaces/nope");
    v1::Workspace out;
    EXPECT_EQ(stub_->GetWorkspace(&ctx, request, &out).error_code(), grpc::StatusCode::NOT_FOUND);
  }
  const std::string text = Scrape(host_->metrics().port());
  const std::string method = "method=\"/robotteam.v1.DemonstrationStore/GetWorkspace\"";
  const std::string service = "service=\"demostore\",";
  EXPECT_THAT(text, HasSubstr("robotteam_rpc_requests_total{" + service + "code=\"OK\"," +
                              method + "} 3"));
  EXPECT_THAT(text, HasSubstr("robotteam_rpc_requests_total{" + service + "code=\"NOT_FOUND\"," +
                              method + "} 1"));
  EXPECT_THAT(text,
              HasSubstr("robotteam_rpc_duration_seconds_count{" + service + method + "} 4"));
  EXPECT_THAT(text, HasSubstr("robotteam_rpc_duration_seconds_bucket{" + service + method +
                              ",le=\"+Inf\"} 4"));
  EXPECT_THAT(text, HasSubstr("robotteam_rpc_in_flight{" + service + method + "} 0"));
  EXPECT_THAT(text, HasSubstr("# TYPE robotteam_store_database_bytes gauge"));
  // A fresh SQLite file of the schema: a few pages of 4 KiB.
  EXPECT_THAT(text, MatchesRegex("(.|\n)*robotteam_store_database_bytes\\{service=\"demostore\"\\} "
                                 "[1-9][0-9]{4,}(.|\n)*"));
}

TEST_F(MetricsTest, AnOpenStreamIsInFlight) {
  grpc::ClientContext ctx;
  auto reader = stub_->WatchProductionModel(&ctx, {});
  const std::string watch =
      "robotteam_rpc_in_flight{service=\"demostore\",method=\"/robotteam.v1.DemonstrationStore/"
      "WatchProductionModel\"} 1";
  std::string text;
  for (int i = 0; i < 100 && text.find(watch) == std::string::npos; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    text = Scrape(host_->metrics().port());
  }
  EXPECT_THAT(text, HasSubstr(watch));
  ctx.TryCancel();
  reader->Finish().ok();
}

TEST_F(MetricsTest, AMetricsPortInUseFailsTheStartNamingIt) {
  const int taken = host_->metrics().port();
  server::ServerOptions options;
  options.metrics_listen = "127.0.0.1:" + std::to_string(taken);
  server::ServiceHost second("demostore", options);
  storage::Store& store = *store_;
  demostore::DemostoreService service(store, second.authorizer());
  second.AddService(&service, v1::DemonstrationStore::service_full_name());
  EXPECT_EQ(second.Start(), Status::Unavailable("--metrics-listen 127.0.0.1:" +
                                                std::to_string(taken) + ": cannot listen on port " +
                                                std::to_string(taken) + " (in use)"));
  EXPECT_EQ(second.port(), 0);  // nothing serves
}

// The flag on the binary, from the environment like every other flag.
TEST(MetricsProcessTest, DemostoreServesMetricsFromTheEnvironmentsAddress) {
  testing::TempDir dir;
  // A free port: bind one, note it, let it go.
  const int probe = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(bind(probe, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  socklen_t len = sizeof addr;
  getsockname(probe, reinterpret_cast<sockaddr*>(&addr), &len);
  const int port = ntohs(addr.sin_port);
  close(probe);
  setenv("ROBOTTEAM_DEMOSTORE_METRICS_LISTEN", ("127.0.0.1:" + std::to_string(port)).c_str(), 1);
  testing::ServiceProcess store(DEMOSTORE_BINARY, {"--db", dir.File("store.db")},
                                dir.File("store.log"));
  const bool started = store.Start();
  unsetenv("ROBOTTEAM_DEMOSTORE_METRICS_LISTEN");
  ASSERT_TRUE(started) << store.Log();
  EXPECT_THAT(store.Log(), HasSubstr("metrics on http://127.0.0.1:" + std::to_string(port)));
  const std::string text = Scrape(port);
  EXPECT_THAT(text, HasSubstr("robotteam_store_database_bytes{service=\"demostore\"}"));
}

}  // namespace
}  // namespace robotteam
