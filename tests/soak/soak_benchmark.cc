// Load and soak: the four service binaries as child processes on loopback,
// many simulated tablets submitting demonstrations and asking for plans while training jobs run
// (each promoted, so the predictor swaps models under load) and the gateway builds, for a
// bounded time. Prints a markdown report for docs/reliability.md; exit 1 when a request failed
// or an acknowledged demonstration is not in the store exactly once. Built, not run, in CI.
//
//   cmake --build build -j2 --target soak_benchmark demostore trainer predictor gateway
//   build/tests/soak/soak_benchmark [--duration 600] [--warmup 60] [--tablets 16] [--rate 2]
//       [--out report.md]
//
// Each tablet is a thread with its own connections (as separate devices would have), paced at
// --rate iterations a second (open loop: iteration i is due at start + i / rate, so a slow
// system shows as latency and a lower achieved rate, not as a quietly lower load). An iteration
// submits a demonstration with a fresh client_request_id (one in 20 is sent twice, as a tablet
// that lost the answer would, and must come back as the same demonstration), then asks the
// predictor for a plan of a random structure. Meanwhile one thread runs training jobs back to
// back on the seed data (promoted, followed through their progress stream), one builds with the
// gateway (ResetWorkspace, Build, StreamJobEvents to the end), and one polls status as a
// dashboard would. Memory is each process's VmRSS at the end of setup, at the end of the
// warm-up and at the end; growth is judged from the warm-up on. After the load, every
// acknowledged demonstration is looked up by listing the whole store.
#include <sys/utsname.h>

#include <grpcpp/grpcpp.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/synth/dataset.h"
#include "robotteam/v1/demostore.grpc.pb.h"
#include "robotteam/v1/gateway.grpc.pb.h"
#include "robotteam/v1/predictor.grpc.pb.h"
#include "robotteam/v1/trainer.grpc.pb.h"
#include "services/common/convert.h"
#include "tests/util/service_process.h"
#include "tests/util/store_util.h"
#include "tests/util/temp_dir.h"

namespace robotteam {
namespace {

namespace v1 = robotteam::v1;
using Clock = std::chrono::steady_clock;
using testing::OwnChannel;
using testing::ServiceProcess;

[[noreturn]] void Fail(const std::string& what) {
  fprintf(stderr, "soak_benchmark: %s\n", what.c_str());
  exit(2);
}

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

void Deadline(grpc::ClientContext* ctx, std::chrono::milliseconds d = std::chrono::seconds(30)) {
  ctx->set_deadline(std::chrono::system_clock::now() + d);
}

// Latencies and failures per RPC, kept per thread and merged at the end.
struct Recorder {
  struct Rpc {
    std::vector<double> ms;
    int64_t errors = 0;
    std::string first_error;
  };
  std::map<std::string, Rpc> rpcs;
  void Ok(const std::string& rpc, Clock::time_point start) {
    rpcs[rpc].ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - start).count());
  }
  void Error(const std::string& rpc, const std::string& what) {
    Rpc& r = rpcs[rpc];
    if (r.errors++ == 0) r.first_error = what;
  }
  void Record(const std::string& rpc, Clock::time_point start, const grpc::Status& s) {
    if (s.ok()) {
      Ok(rpc, start);
    } else {
      Error(rpc, std::to_string(s.error_code()) + " " + s.error_message());
    }
  }
  void Merge(Recorder& other) {
    for (auto& [name, r] : other.rpcs) {
      Rpc& mine = rpcs[name];
      mine.ms.insert(mine.ms.end(), r.ms.begin(), r.ms.end());
      if (mine.errors == 0 && r.errors > 0) mine.first_error = r.first_error;
      mine.errors += r.errors;
    }
  }
};

double Percentile(std::vector<double>& v, double q) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  size_t rank = static_cast<size_t>(std::ceil(q * static_cast<double>(v.size())));
  return v[std::clamp<size_t>(rank, 1, v.size()) - 1];
}

int64_t RssKiB(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stoll(line.substr(6));
  }
  return -1;
}

std::string FirstLine(const std::string& path, const std::string& prefix) {
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(prefix, 0) == 0) return line;
  }
  return "";
}

std::string Machine() {
  std::string cpu = FirstLine("/proc/cpuinfo", "model name");
  cpu = cpu.substr(std::min(cpu.size(), cpu.find(':') + 2));
  std::string mem = FirstLine("/proc/meminfo", "MemTotal:");
  std::istringstream m(mem.substr(std::min(mem.size(), size_t{9})));
  int64_t kib = 0;
  m >> kib;
  utsname u{};
  uname(&u);
  std::ostringstream out;
  out << std::thread::hardware_concurrency() << " vCPUs (" << cpu << "), "
      << (kib + (1 << 19)) / (1 << 20) << " GiB, Linux " << u.release;
  return out.str();
}

std::string LoadAverage() {
  std::ifstream in("/proc/loadavg");
  std::string a, b, c;
  in >> a >> b >> c;
  return a + " " + b + " " + c;
}

v1::TrainingConfig SoakConfig(int epochs) {
  v1::TrainingConfig c;
  c.mutable_architecture()->add_conv_channels(8);
  c.mutable_architecture()->add_dense_units(32);
  c.set_epochs(epochs);
  c.set_batch_size(64);
  c.set_seed(11);
  c.set_threads(1);
  return c;
}

struct Options {
  double duration = 600, warmup = 60, rate = 2;
  int tablets = 16, seed_structures = 60, epochs = 15;
  double speed = 200;
  std::string out, work_dir, demostore, trainer, predictor, gateway;
};

int Run(int argc, char** argv) {
  Options o;
  o.demostore = DEMOSTORE_BINARY;
  o.trainer = TRAINER_BINARY;
  o.predictor = PREDICTOR_BINARY;
  o.gateway = GATEWAY_BINARY;
  CLI::App app{"soak: the four services under many tablets, a training job and a build"};
  app.add_option("--duration", o.duration, "Seconds of load, warm-up included")->capture_default_str();
  app.add_option("--warmup", o.warmup, "Seconds before memory is taken as the baseline")
      ->capture_default_str();
  app.add_option("--tablets", o.tablets, "Simulated tablets (threads)")->capture_default_str();
  app.add_option("--rate", o.rate, "Iterations per second per tablet (a submit and a plan)")
      ->capture_default_str();
  app.add_option("--seed-structures", o.seed_structures, "Structures of the seed data set")
      ->capture_default_str();
  app.add_option("--epochs", o.epochs, "Epochs of each training job")->capture_default_str();
  app.add_option("--speed", o.speed, "The gateway's simulation speed")->capture_default_str();
  app.add_option("--out", o.out, "Also write the report here");
  app.add_option("--work-dir", o.work_dir,
                 "Keep the database and the services' logs here (default: a temporary folder)");
  app.add_option("--demostore", o.demostore)->capture_default_str();
  app.add_option("--trainer", o.trainer)->capture_default_str();
  app.add_option("--predictor", o.predictor)->capture_default_str();
  app.add_option("--gateway", o.gateway)->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  if (o.warmup >= o.duration) Fail("--warmup must be shorter than --duration");

  testing::TempDir temp;
  struct Dir {
    std::string path;
    std::string File(const std::string& name) const { return path + "/" + name; }
  } dir{o.work_dir.empty() ? temp.path() : o.work_dir};
  if (!o.work_dir.empty()) std::filesystem::create_directories(o.work_dir);
  const std::string load_before = LoadAverage();
  ServiceProcess store(o.demostore, {"--db", dir.File("store.db")}, dir.File("demostore.log"));
  if (!store.Start()) Fail("demostore did not start: " + store.Log());
  ServiceProcess trainer(o.trainer, {"--store", store.address(), "--data-dir", dir.File("trainer")},
                         dir.File("trainer.log"));
  ServiceProcess predictor(o.predictor, {"--store", store.address()}, dir.File("predictor.log"));
  if (!trainer.Start()) Fail("trainer did not start: " + trainer.Log());
  if (!predictor.Start()) Fail("predictor did not start: " + predictor.Log());
  ServiceProcess gateway(o.gateway,
                         {"--store", store.address(), "--predictor", predictor.address(),
                          "--data-dir", dir.File("gateway"), "--speed", std::to_string(o.speed)},
                         dir.File("gateway.log"));
  if (!gateway.Start()) Fail("gateway did not start: " + gateway.Log());

  // Seed data and a first model, so that the predictor serves.
  const WorkspaceSpec spec = WorkspaceSpec::Default();
  synth::SynthDataset data = synth::GenerateDataset(
      spec, {.structures = o.seed_structures, .test_structures = 20, .demonstrators = 8,
             .demos_per_structure = 2, .seed = 9});
  {
    auto stub = v1::DemonstrationStore::NewStub(OwnChannel(store.address()));
    for (const Demonstration& d : data.train) {
      grpc::ClientContext ctx;
      Deadline(&ctx);
      v1::SubmitDemonstrationRequest r;
      convert::DemonstrationToProto(d, r.mutable_demonstration());
      v1::Demonstration out;
      grpc::Status s = stub->SubmitDemonstration(&ctx, r, &out);
      if (!s.ok()) Fail("seed submit: " + s.error_message());
    }
  }
  std::vector<std::string> seed_people;
  for (const Demonstration& d : data.train) seed_people.push_back(d.demonstrator);
  std::sort(seed_people.begin(), seed_people.end());
  seed_people.erase(std::unique(seed_people.begin(), seed_people.end()), seed_people.end());
  auto trainer_stub = v1::Trainer::NewStub(OwnChannel(trainer.address()));
  auto train_once = [&](Recorder& rec) -> bool {
    v1::CreateTrainingJobRequest request;
    *request.mutable_job()->mutable_config() = SoakConfig(o.epochs);
    request.mutable_job()->set_promote(true);
    // The seed people only: the job's size stays the same while the tablets add data.
    for (const auto& p : seed_people) request.mutable_job()->mutable_data_filter()->add_demonstrators(p);
    v1::TrainingJob job;
    {
      grpc::ClientContext ctx;
      Deadline(&ctx);
      auto start = Clock::now();
      grpc::Status s = trainer_stub->CreateTrainingJob(&ctx, request, &job);
      rec.Record("Trainer.CreateTrainingJob", start, s);
      if (!s.ok()) return false;
    }
    grpc::ClientContext ctx;
    Deadline(&ctx, std::chrono::minutes(30));
    v1::StreamTrainingProgressRequest follow;
    follow.set_name(job.name());
    auto start = Clock::now();
    auto reader = trainer_stub->StreamTrainingProgress(&ctx, follow);
    v1::TrainingProgress p;
    bool done = false;
    while (reader->Read(&p)) done = done || p.phase() == v1::TrainingProgress::DONE;
    grpc::Status s = reader->Finish();
    rec.Record("Trainer.StreamTrainingProgress (whole job)", start, s);
    if (s.ok() && !done) rec.Error("training job", job.name() + " ended without DONE");
    return s.ok() && done;
  };
  {
    Recorder setup;
    if (!train_once(setup)) Fail("the first training job failed: " + trainer.Log());
    auto predictor_stub = v1::Predictor::NewStub(OwnChannel(predictor.address()));
    bool serving = false;
    for (int i = 0; i < 600 && !serving; ++i) {
      grpc::ClientContext ctx;
      Deadline(&ctx);
      v1::ServingModel m;
      serving = predictor_stub->GetServingModel(&ctx, {}, &m).ok() && !m.model().empty();
      if (!serving) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    if (!serving) Fail("the predictor serves no model: " + predictor.Log());
  }

  struct Process {
    std::string name;
    const ServiceProcess* p;
    int64_t setup = 0, warm = 0, end = 0;
  };
  std::vector<Process> processes = {
      {"demostore", &store}, {"trainer", &trainer}, {"predictor", &predictor}, {"gateway", &gateway}};
  for (auto& p : processes) p.setup = RssKiB(p.p->pid());

  // Structures the tablets plan: the held-out ones. Builds: ones the material area can supply.
  std::vector<std::string> plan_grids, build_grids;
  for (const auto& g : data.test_structures) plan_grids.push_back(g.structure.ToText());
  for (const auto& g : data.test_structures) {
    int counts[2] = {0, 0};
    const std::string text = g.structure.ToText();
    for (char c : text) {
      if (c == 'x') ++counts[0];
      if (c == 'o') ++counts[1];
    }
    if (counts[0] <= 12 && counts[1] <= 12 && counts[0] + counts[1] >= 3) build_grids.push_back(text);
  }
  if (build_grids.empty()) Fail("no buildable structure among the held-out ones");

  std::mutex mu;
  Recorder total;
  std::map<std::string, std::string> acknowledged;  // demonstration name -> client_request_id
  int64_t iterations_due = 0, iterations_done = 0, trainings = 0, builds = 0, duplicates_sent = 0;
  int64_t build_failures = 0;
  std::string first_build_failure;
  const auto start = Clock::now();
  const auto end = start + std::chrono::milliseconds(static_cast<int64_t>(o.duration * 1000));

  std::vector<std::thread> threads;
  for (int t = 0; t < o.tablets; ++t) {
    threads.emplace_back([&, t] {
      Recorder rec;
      std::map<std::string, std::string> mine;
      auto store_stub = v1::DemonstrationStore::NewStub(OwnChannel(store.address()));
      auto predictor_stub = v1::Predictor::NewStub(OwnChannel(predictor.address()));
      std::mt19937_64 rng(1000 + t);
      int64_t i = 0, resent = 0;
      const auto period = std::chrono::duration<double>(1.0 / o.rate);
      // Tablets start spread over one period, not all at once.
      auto first = start + std::chrono::duration_cast<Clock::duration>(period * t / o.tablets);
      for (;; ++i) {
        const auto due = first + std::chrono::duration_cast<Clock::duration>(period * i);
        if (due >= end) break;
        std::this_thread::sleep_until(due);
        const v1::SubmitDemonstrationRequest submit = testing::RandomSubmission(
            rng, 0.4, "tablet" + std::to_string(t),
            "soak-" + std::to_string(t) + "-" + std::to_string(i), DemoSource::kArTablet);
        const int sends = rng() % 20 == 0 ? 2 : 1;
        std::string first_name;
        for (int k = 0; k < sends; ++k) {
          grpc::ClientContext ctx;
          Deadline(&ctx);
          v1::Demonstration out;
          auto begin = Clock::now();
          grpc::Status s = store_stub->SubmitDemonstration(&ctx, submit, &out);
          rec.Record("DemonstrationStore.SubmitDemonstration", begin, s);
          if (!s.ok()) continue;
          if (first_name.empty()) {
            first_name = out.name();
            mine[out.name()] = submit.client_request_id();
          } else if (out.name() != first_name) {
            rec.Error("idempotent resubmit", out.name() + " != " + first_name);
          }
          if (k == 1) ++resent;
        }
        grpc::ClientContext ctx;
        Deadline(&ctx);
        v1::PlanRequest plan;
        plan.set_grid(plan_grids[rng() % plan_grids.size()]);
        v1::PlanResponse planned;
        auto begin = Clock::now();
        grpc::Status s = predictor_stub->Plan(&ctx, plan, &planned);
        rec.Record("Predictor.Plan", begin, s);
      }
      std::lock_guard lock(mu);
      total.Merge(rec);
      acknowledged.insert(mine.begin(), mine.end());
      iterations_done += i;
      duplicates_sent += resent;
    });
    iterations_due += static_cast<int64_t>(o.duration * o.rate);
  }
  threads.emplace_back([&] {
    Recorder rec;
    int64_t n = 0;
    while (Clock::now() < end - std::chrono::seconds(5)) {
      if (train_once(rec)) ++n;
    }
    std::lock_guard lock(mu);
    total.Merge(rec);
    trainings += n;
  });
  threads.emplace_back([&] {
    Recorder rec;
    auto stub = v1::RobotGateway::NewStub(OwnChannel(gateway.address()));
    std::mt19937_64 rng(77);
    int64_t n = 0;
    std::string request_grid;
    while (Clock::now() < end - std::chrono::seconds(5)) {
      {
        grpc::ClientContext ctx;
        Deadline(&ctx);
        v1::TeamStatus out;
        auto begin = Clock::now();
        rec.Record("RobotGateway.ResetWorkspace", begin, stub->ResetWorkspace(&ctx, {}, &out));
      }
      v1::Job job;
      {
        grpc::ClientContext ctx;
        Deadline(&ctx);
        v1::BuildRequest request;
        request_grid = build_grids[rng() % build_grids.size()];
        request.set_grid(request_grid);
        auto begin = Clock::now();
        grpc::Status s = stub->Build(&ctx, request, &job);
        rec.Record("RobotGateway.Build", begin, s);
        if (!s.ok()) {
          std::this_thread::sleep_for(std::chrono::seconds(1));
          continue;
        }
      }
      grpc::ClientContext ctx;
      Deadline(&ctx, std::chrono::minutes(10));
      v1::StreamJobEventsRequest follow;
      follow.set_name(job.name());
      auto begin = Clock::now();
      auto reader = stub->StreamJobEvents(&ctx, follow);
      v1::JobEvent e;
      v1::Job::State state = v1::Job::STATE_UNSPECIFIED;
      while (reader->Read(&e)) {
        if (e.kind_case() == v1::JobEvent::kJobState) state = e.job_state();
      }
      grpc::Status s = reader->Finish();
      rec.Record("RobotGateway.StreamJobEvents (whole build)", begin, s);
      if (s.ok() && state == v1::Job::SUCCEEDED) {
        ++n;
      } else if (s.ok()) {
        // The simulated team failed the build: not a failed request, but counted and shown.
        grpc::ClientContext get_ctx;
        Deadline(&get_ctx);
        v1::GetJobRequest get;
        get.set_name(job.name());
        v1::Job ended;
        (void)stub->GetJob(&get_ctx, get, &ended);
        std::lock_guard lock(mu);
        if (build_failures++ == 0) {
          first_build_failure = job.name() + " (" + request_grid + ") ended " +
                                v1::Job::State_Name(state) + ": " + ended.error();
        }
      }
    }
    std::lock_guard lock(mu);
    total.Merge(rec);
    builds += n;
  });
  threads.emplace_back([&] {
    Recorder rec;
    auto gateway_stub = v1::RobotGateway::NewStub(OwnChannel(gateway.address()));
    auto store_stub = v1::DemonstrationStore::NewStub(OwnChannel(store.address()));
    while (Clock::now() < end) {
      {
        grpc::ClientContext ctx;
        Deadline(&ctx);
        v1::TeamStatus out;
        auto begin = Clock::now();
        rec.Record("RobotGateway.GetStatus", begin, gateway_stub->GetStatus(&ctx, {}, &out));
      }
      {
        grpc::ClientContext ctx;
        Deadline(&ctx);
        v1::ListDemonstrationsRequest request;
        request.mutable_filter()->set_workspace("workspaces/default");
        request.set_page_size(50);
        v1::ListDemonstrationsResponse out;
        auto begin = Clock::now();
        rec.Record("DemonstrationStore.ListDemonstrations", begin,
                   store_stub->ListDemonstrations(&ctx, request, &out));
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(500));
    }
    std::lock_guard lock(mu);
    total.Merge(rec);
  });
  // Memory at the end of the warm-up, then once a minute, to tell a bound being reached from a
  // leak.
  std::this_thread::sleep_until(start + std::chrono::milliseconds(static_cast<int64_t>(o.warmup * 1000)));
  for (auto& p : processes) p.warm = RssKiB(p.p->pid());
  std::vector<std::pair<double, std::vector<int64_t>>> samples;
  for (auto at = Clock::now() + std::chrono::seconds(60); at < end; at += std::chrono::seconds(60)) {
    std::this_thread::sleep_until(at);
    std::vector<int64_t> rss;
    for (auto& p : processes) rss.push_back(RssKiB(p.p->pid()));
    samples.emplace_back(Seconds(Clock::now() - start), std::move(rss));
  }
  for (auto& t : threads) t.join();
  const double elapsed = Seconds(Clock::now() - start);
  for (auto& p : processes) p.end = RssKiB(p.p->pid());
  const std::string load_after = LoadAverage();

  // Every acknowledged demonstration, exactly once, by name and by idempotency key.
  testing::StoreCensus census;
  if (grpc::Status s = testing::TakeCensus(store.address(), &census); !s.ok()) {
    Fail("listing the store: " + s.error_message());
  }
  const testing::CensusVerdict verdict = census.Check(acknowledged);
  const int64_t listed = census.listed, missing = verdict.missing, twice = verdict.not_once;

  std::ostringstream r;
  r << "Machine: " << Machine() << "; load average " << load_before << " before, " << load_after
    << " after.\n\n";
  r << "Run: " << elapsed << " s (warm-up " << o.warmup << " s), " << o.tablets << " tablets at "
    << o.rate << " iterations/s each (a submit and a plan), training jobs of " << o.epochs
    << " epochs back to back (promoted), builds at speed " << o.speed << ".\n\n";
  int64_t errors = 0;
  r << "| RPC | calls | calls/s | p50 ms | p99 ms | max ms | errors |\n|---|---|---|---|---|---|---|\n";
  for (auto& [name, rpc] : total.rpcs) {
    char line[256];
    const double n = static_cast<double>(rpc.ms.size());
    const double max = rpc.ms.empty() ? NAN : *std::max_element(rpc.ms.begin(), rpc.ms.end());
    snprintf(line, sizeof line, "| %s | %zu | %.1f | %.1f | %.1f | %.1f | %lld |\n", name.c_str(),
             rpc.ms.size(), n / elapsed, Percentile(rpc.ms, 0.5), Percentile(rpc.ms, 0.99), max,
             static_cast<long long>(rpc.errors));
    r << line;
    errors += rpc.errors;
  }
  r << "\nTablet iterations: " << iterations_done << " of " << iterations_due << " due ("
    << 100.0 * static_cast<double>(iterations_done) / static_cast<double>(iterations_due)
    << " % of the target rate held); training jobs finished: " << trainings
    << "; builds succeeded: " << builds << ", failed by the simulated team: " << build_failures
    << (build_failures ? " (first: " + first_build_failure + ")" : std::string()) << ".\n\n";
  r << "| process | VmRSS after setup | after warm-up | at the end | growth from warm-up |\n"
       "|---|---|---|---|---|\n";
  for (const auto& p : processes) {
    char line[256];
    snprintf(line, sizeof line, "| %s | %.1f MiB | %.1f MiB | %.1f MiB | %+.1f %% |\n",
             p.name.c_str(), p.setup / 1024.0, p.warm / 1024.0, p.end / 1024.0,
             100.0 * static_cast<double>(p.end - p.warm) / static_cast<double>(p.warm));
    r << line;
  }
  r << "\nVmRSS (MiB) through the run:\n\n| s |";
  for (const auto& p : processes) r << " " << p.name << " |";
  r << "\n|---|";
  for (size_t i = 0; i < processes.size(); ++i) r << "---|";
  r << "\n";
  for (const auto& [at, rss] : samples) {
    char cell[64];
    snprintf(cell, sizeof cell, "| %.0f |", at);
    r << cell;
    for (int64_t kib : rss) {
      snprintf(cell, sizeof cell, " %.1f |", kib / 1024.0);
      r << cell;
    }
    r << "\n";
  }
  r << "\nStore after the run: " << listed << " demonstrations listed; " << acknowledged.size()
    << " acknowledged to tablets (" << duplicates_sent << " sent twice), " << missing
    << " of them missing, " << twice << " not present exactly once by client_request_id.\n";
  for (auto& [name, rpc] : total.rpcs) {
    if (rpc.errors > 0) r << "\nFirst error of " << name << ": " << rpc.first_error << "\n";
  }
  printf("%s", r.str().c_str());
  if (!o.out.empty()) std::ofstream(o.out) << r.str();
  for (ServiceProcess* p : {&gateway, &predictor, &trainer, &store}) p->Signal(SIGTERM);
  return errors == 0 && missing == 0 && twice == 0 ? 0 : 1;
}

}  // namespace
}  // namespace robotteam

int main(int argc, char** argv) { return robotteam::Run(argc, argv); }
