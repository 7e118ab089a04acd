// A load of single submits through the balancer with a replica killed part way (the replica
// test, tests/deploy/replicas_test.sh), sent on the product's channel (server::MakeChannel):
// its retry policy (services/common/client.h) sends a submit answered UNAVAILABLE again, with
// the same client_request_id, so the store keeps it once. The load itself never retries: any
// failure it sees is an error.
//
//   replica_load --store HOST:PORT --file IN.jsonl --acked OUT.txt
//       [--kill-pid PID --kill-after N] [--threads T] [--timeout S] [--request-prefix P]
//
// Submits every demonstration of IN.jsonl (interchange JSONL of the default workspace, `rtctl
// synth`) with SubmitDemonstration from T clients at once (default 4) on one channel, the i-th
// (from 0) with client_request_id "P-i". After N acknowledged submits it sends SIGKILL to PID (a
// demostore replica), so the kill lands in the middle of the load with other calls in flight.
// OUT.txt gets "REQUEST_ID NAME" per acknowledged submit. The last line on standard output is
// "acked A errors E killed K seconds S"; the exit status is 0 when E is 0.
#include <signal.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <mutex>
#include <thread>
#include <vector>

#include "core/jsonl.h"
#include "robotteam/v1/demostore.grpc.pb.h"
#include "services/common/client.h"
#include "services/common/convert.h"
#include "services/common/server.h"

namespace robotteam {
namespace {

int Run(int argc, char** argv) {
  CLI::App app{"single submits through the balancer, a replica killed part way"};
  std::string store, file, acked_path, prefix = "replica-load";
  int kill_pid = 0, kill_after = 0, threads = 4;
  double timeout_s = 10;
  app.add_option("--store", store)->required();
  app.add_option("--file", file)->required();
  app.add_option("--acked", acked_path)->required();
  app.add_option("--kill-pid", kill_pid);
  app.add_option("--kill-after", kill_after);
  app.add_option("--threads", threads)->check(CLI::Range(1, 64));
  app.add_option("--timeout", timeout_s)->check(CLI::PositiveNumber);
  app.add_option("--request-prefix", prefix);
  CLI11_PARSE(app, argc, argv);

  std::ifstream in(file);
  if (!in) {
    fprintf(stderr, "cannot read %s\n", file.c_str());
    return 2;
  }
  std::vector<v1::SubmitDemonstrationRequest> requests;
  JsonlReader reader(in, WorkspaceSpec::Default());
  Demonstration demo;
  while (true) {
    StatusOr<bool> next = reader.Next(&demo);
    if (!next.ok()) {
      fprintf(stderr, "%s: %s\n", file.c_str(), next.status().ToString().c_str());
      return 2;
    }
    if (!*next) break;
    v1::SubmitDemonstrationRequest& r = requests.emplace_back();
    convert::DemonstrationToProto(demo, r.mutable_demonstration());
    r.set_client_request_id(prefix + "-" + std::to_string(requests.size() - 1));
  }
  std::ofstream acked_out(acked_path);
  auto stub = v1::DemonstrationStore::NewStub(server::MakeChannel({.address = store}));

  std::mutex mu;
  size_t next_index = 0;
  int acked = 0, errors = 0, killed = 0;
  auto worker = [&] {
    while (true) {
      size_t i;
      {
        std::lock_guard lock(mu);
        if (next_index == requests.size()) return;
        i = next_index++;
        if (kill_pid != 0 && killed == 0 && acked >= kill_after) {
          ::kill(kill_pid, SIGKILL);
          killed = 1;
          printf("killed pid %d after %d acknowledged submits\n", kill_pid, acked);
          fflush(stdout);
        }
      }
      grpc::ClientContext ctx;
      server::PrepareContext(&ctx, {.address = store},
                             std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1000)));
      v1::Demonstration stored;
      grpc::Status s = stub->SubmitDemonstration(&ctx, requests[i], &stored);
      std::lock_guard lock(mu);
      if (s.ok()) {
        acked_out << requests[i].client_request_id() << " " << stored.name() << "\n";
        ++acked;
      } else {
        ++errors;
        printf("error %s: %s\n", requests[i].client_request_id().c_str(),
               server::FromGrpc(s).ToString().c_str());
        fflush(stdout);
      }
    }
  };
  const auto start = std::chrono::steady_clock::now();
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
  for (std::thread& t : pool) t.join();
  acked_out.close();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  printf("acked %d errors %d killed %d seconds %.2f\n", acked, errors, killed, seconds);
  return errors == 0 && acked_out ? 0 : 1;
}

}  // namespace
}  // namespace robotteam

int main(int argc, char** argv) { return robotteam::Run(argc, argv); }
