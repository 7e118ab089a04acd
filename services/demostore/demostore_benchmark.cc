// Ingest and replay rates of the DemonstrationStore through gRPC on loopback: in-process against
// a real SQLite file in a temporary folder, a fresh one per repetition, or (--address) against a
// store already running, e.g. a demostore on PostgreSQL or replicas behind a balancer (its data
// then accumulates over the repetitions, and the replay reads all of it). Prints medians over
// repetitions (the machine is shared).
//
//   build/services/demostore/demostore_benchmark [--reps 5] [--batch 1000] [--demos 20000]
//   build/services/demostore/demostore_benchmark --address 127.0.0.1:50051
//   build/services/demostore/demostore_benchmark --address 127.0.0.1:50051 --demos 0 --no-replay
//       (single submits alone, e.g. to measure each process's CPU per submit)
#include <grpcpp/grpcpp.h>
#include <stdlib.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <random>
#include <thread>

#include "core/generate.h"
#include "robotteam/v1/demostore.grpc.pb.h"
#include "services/common/convert.h"
#include "services/common/server.h"
#include "services/demostore/demostore_service.h"
#include "storage/store.h"

namespace robotteam {
namespace {

namespace v1 = robotteam::v1;
using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

std::vector<v1::Demonstration> Generate(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<v1::Demonstration> out(n);
  for (int i = 0; i < n; ++i) {
    Demonstration d;
    d.structure = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.4);
    d.actions = RandomValidOrder(d.structure, rng);
    d.demonstrator = "p" + std::to_string(i % 50);
    d.source = DemoSource::kSynthetic;
    convert::DemonstrationToProto(d, &out[i]);
  }
  return out;
}

struct Server {
  // A store running elsewhere.
  explicit Server(const std::string& address, bool) {
    grpc::ChannelArguments args;
    args.SetMaxReceiveMessageSize(64 << 20);
    stub = v1::DemonstrationStore::NewStub(
        grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args));
  }
  explicit Server(const std::string& db) {
    store = std::move(*storage::Store::Open(db));
    server::ServerOptions options;
    options.max_message_bytes = 64 << 20;
    host = std::make_unique<server::ServiceHost>("bench", options);
    service = std::make_unique<demostore::DemostoreService>(*store, host->authorizer());
    host->AddService(service.get(), v1::DemonstrationStore::service_full_name());
    host->OnShutdown([this] { service->Shutdown(); });
    if (!host->Start().ok()) abort();
    grpc::ChannelArguments args;
    args.SetMaxReceiveMessageSize(64 << 20);
    stub = v1::DemonstrationStore::NewStub(
        grpc::CreateCustomChannel(host->address(), grpc::InsecureChannelCredentials(), args));
  }
  ~Server() {
    if (host != nullptr) host->Shutdown();
  }
  std::unique_ptr<storage::Store> store;
  std::unique_ptr<server::ServiceHost> host;
  std::unique_ptr<demostore::DemostoreService> service;
  std::unique_ptr<v1::DemonstrationStore::Stub> stub;
};

int Run(int argc, char** argv) {
  int reps = 5, batch = 1000, demos = 20000, singles = 1000, threads = 4, chunk = 1024;
  std::string address;
  bool no_replay = false;
  CLI::App app{"demostore ingest and replay benchmark"};
  app.add_option("--address", address,
                 "Load a store running at HOST:PORT instead of an in-process one on SQLite");
  app.add_option("--reps", reps)->capture_default_str();
  app.add_option("--batch", batch, "Demonstrations per batch")->capture_default_str();
  app.add_option("--demos", demos, "Demonstrations ingested batched per repetition")
      ->capture_default_str();
  app.add_option("--singles", singles, "Single submits per repetition")->capture_default_str();
  app.add_option("--threads", threads, "Concurrent single-submit clients")->capture_default_str();
  app.add_option("--chunk", chunk, "Replay pairs per chunk")->capture_default_str();
  app.add_flag("--no-replay", no_replay, "Skip the replay stream (it reads everything stored)");
  CLI11_PARSE(app, argc, argv);
  server::InitLogging("bench", "text", "warn").ok();

  std::vector<double> batched_rate, single_rate, replay_rate;
  int64_t pairs_streamed = 0;
  for (int rep = 0; rep < reps; ++rep) {
    char pattern[] = "/tmp/rt-bench-XXXXXX";
    std::string dir = mkdtemp(pattern);
    {
      std::unique_ptr<Server> server = address.empty()
                                           ? std::make_unique<Server>(dir + "/store.db")
                                           : std::make_unique<Server>(address, true);
      Server& s = *server;
      auto data = Generate(demos, 1000 + rep);

      // Batched: client streams of `batch` items, one transaction each.
      auto start = Clock::now();
      for (int offset = 0; offset < demos; offset += batch) {
        grpc::ClientContext ctx;
        v1::BatchSubmitDemonstrationsResponse response;
        auto writer = s.stub->BatchSubmitDemonstrations(&ctx, &response);
        for (int i = offset; i < std::min(demos, offset + batch); ++i) {
          v1::BatchSubmitDemonstrationsRequest r;
          *r.mutable_item()->mutable_demonstration() = data[i];
          writer->Write(r);
        }
        writer->WritesDone();
        if (grpc::Status st = writer->Finish(); !st.ok()) {
          fprintf(stderr, "batch: %s\n", st.error_message().c_str());
          abort();
        }
      }
      batched_rate.push_back(demos / Seconds(start));

      // Single submits from concurrent clients, each its own transaction (fsync each).
      auto more = Generate(singles, 5000 + rep);
      start = Clock::now();
      std::vector<std::thread> workers;
      for (int t = 0; t < threads; ++t) {
        workers.emplace_back([&, t] {
          for (int i = t; i < singles; i += threads) {
            grpc::ClientContext ctx;
            v1::SubmitDemonstrationRequest r;
            *r.mutable_demonstration() = more[i];
            v1::Demonstration out;
            if (!s.stub->SubmitDemonstration(&ctx, r, &out).ok()) abort();
          }
        });
      }
      for (auto& w : workers) w.join();
      single_rate.push_back(singles / Seconds(start));

      // Replay of everything stored.
      if (!no_replay) {
        start = Clock::now();
        grpc::ClientContext ctx;
        v1::StreamReplayRequest request;
        request.set_chunk_size(chunk);
        auto reader = s.stub->StreamReplay(&ctx, request);
        v1::StreamReplayResponse m;
        int64_t pairs = 0;
        while (reader->Read(&m)) {
          for (const auto& group : m.chunk().demonstrations()) pairs += group.pairs_size();
        }
        if (!reader->Finish().ok()) abort();
        replay_rate.push_back(pairs / Seconds(start));
        pairs_streamed = pairs;
      }
    }
    std::filesystem::remove_all(dir);
  }
  printf("machine: %u hardware threads; %d repetitions; medians; store: %s\n",
         std::thread::hardware_concurrency(), reps,
         address.empty() ? "in-process, SQLite" : address.c_str());
  if (demos > 0) {
    printf("batched ingest   %8.0f demonstrations/s  (%d per batch, %d per repetition)\n",
           Median(batched_rate), batch, demos);
  }
  printf("single submits   %8.0f demonstrations/s  (%d clients, a durable commit each)\n",
         Median(single_rate), threads);
  if (!no_replay) {
    printf("replay stream    %8.0f pairs/s           (%lld pairs per repetition, chunks of %d)\n",
           Median(replay_rate), static_cast<long long>(pairs_streamed), chunk);
  }
  return 0;
}

}  // namespace
}  // namespace robotteam

int main(int argc, char** argv) { return robotteam::Run(argc, argv); }
