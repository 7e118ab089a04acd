// Speed of the Predictor: in-process PredictNext and Plan, and PredictNext
// through gRPC on loopback at fixed open-loop rates. Prints markdown tables for
// docs/benchmarks.md; the figures are not assertions (exit 1 only when setup fails).
//
//   cmake --build build -j2 --target predictor_benchmark predictor
//   build/services/predictor/predictor_benchmark
//       --predictor-binary build/services/predictor/predictor [--duration 60]
//       [--rates 500,1000,2000,3000,4000] [--seed 1] [--epochs 3] [--artifact model.rtm]
//
// Setup, all in this process: a demonstration store on a temporary SQLite file (storage::Store
// + DemostoreService on a ServiceHost on 127.0.0.1:0) holding a synthetic data set (300
// training structures, 50 held out, 50 people, 3 demonstrations each); a model of the paper's
// size (conv 32-64, dense 256) trained here for a few epochs (its quality does not matter for
// speed) or read with --artifact, uploaded and promoted; a predictor (ModelSource +
// PredictorService on its own ServiceHost) following it.
//
// In-process figures, one thread, no gRPC: PredictorService::AnswerPredictNext called directly (a
// default ServerContext; the store-less open mode never reads it), on states of the held-out
// demonstrations sent as grid + actions so far, so the parsing and replay the service does are
// counted; NetworkPolicy::Distribution + top-5 over the valid actions on the same states (the
// model's share); planning::Plan of full 45-block structures of mixed types, greedy and beam 8.
//
// Through gRPC: an open-loop client (one sender thread issuing calls on an async stub at
// start + i / rate, completion-queue threads collecting them) at each rate for --duration
// seconds. Latency is measured from each call's scheduled time, so a client that falls behind
// shows up as latency rather than a lower rate. The server is the predictor binary run as a
// child process (--predictor-binary), an external predictor (--target HOST:PORT), or else the
// in-process predictor. A rate is held when the achieved rate is within 2 % of it, p99 is
// under 5 ms and no call failed.
#include <signal.h>
#include <stdlib.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <netinet/in.h>
#include <unistd.h>

#include <grpcpp/grpcpp.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/generate.h"
#include "core/planning/planner.h"
#include "core/replay.h"
#include "core/synth/dataset.h"
#include "core/training/training.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "robotteam/v1/predictor.grpc.pb.h"
#include "services/common/convert.h"
#include "services/common/model_artifact.h"
#include "services/common/server.h"
#include "services/common/store_client.h"
#include "services/demostore/demostore_service.h"
#include "services/predictor/model_source.h"
#include "services/predictor/predictor_service.h"
#include "storage/store.h"

namespace robotteam {
namespace {

namespace v1 = robotteam::v1;
using Clock = std::chrono::steady_clock;

double Micros(Clock::duration d) { return std::chrono::duration<double, std::micro>(d).count(); }
double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

// Nearest-rank percentile of a sorted vector; q in (0, 1].
double Percentile(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return NAN;
  size_t rank = static_cast<size_t>(std::ceil(q * static_cast<double>(sorted.size())));
  return sorted[std::clamp<size_t>(rank, 1, sorted.size()) - 1];
}

[[noreturn]] void Fail(const std::string& what) {
  fprintf(stderr, "predictor_benchmark: %s\n", what.c_str());
  exit(1);
}

std::string ReadFirstLine(const std::string& path, const std::string& prefix = "") {
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(prefix, 0) == 0) return line;
  }
  return "";
}

std::string CpuModel() {
  std::string line = ReadFirstLine("/proc/cpuinfo", "model name");
  size_t colon = line.find(':');
  return colon == std::string::npos ? "unknown" : line.substr(colon + 2);
}

std::string LoadAverage() {
  std::string line = ReadFirstLine("/proc/loadavg");
  std::istringstream in(line);
  std::string a, b, c;
  in >> a >> b >> c;
  return a + " " + b + " " + c;
}

// Busy and total jiffies of the whole machine (all CPUs), from /proc/stat.
struct MachineCpu {
  uint64_t busy = 0, total = 0;
};
MachineCpu ReadMachineCpu() {
  std::istringstream in(ReadFirstLine("/proc/stat", "cpu "));
  std::string cpu;
  in >> cpu;
  uint64_t v, i = 0;
  MachineCpu m;
  while (in >> v) {
    m.total += v;
    if (i != 3 && i != 4) m.busy += v;  // idle and iowait
    ++i;
  }
  return m;
}

// Microseconds during which some runnable task waited for a CPU (PSI), or NaN without PSI.
double CpuPressureMicros() {
  std::string line = ReadFirstLine("/proc/pressure/cpu", "some");
  size_t at = line.find("total=");
  return at == std::string::npos ? NAN : std::stod(line.substr(at + 6));
}

// CPU seconds (user + system) of a process: this one (pid 0) or a child.
double ProcessCpuSeconds(pid_t pid) {
  if (pid == 0) {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
  }
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string all((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  size_t paren = all.rfind(')');
  if (paren == std::string::npos) return NAN;
  std::istringstream rest(all.substr(paren + 2));
  std::string field;
  double utime = 0, stime = 0;
  for (int f = 3; f <= 15 && rest >> field; ++f) {  // fields 14 and 15: utime, stime
    if (f == 14) utime = std::stod(field);
    if (f == 15) stime = std::stod(field);
  }
  return (utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

int FreePort() {
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  socklen_t len = sizeof(addr);
  if (fd < 0 || bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 ||
      getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
    Fail("cannot find a free port");
  }
  close(fd);
  return ntohs(addr.sin_port);
}

// ---- Setup ----

std::vector<training::TrainingExample> Examples(const std::vector<Demonstration>& demos) {
  std::vector<training::TrainingExample> examples;
  for (size_t i = 0; i < demos.size(); ++i) {
    auto pairs = Replay(demos[i]);
    if (!pairs.ok()) Fail("replay: " + pairs.status().ToString());
    for (auto& p : *pairs) {
      examples.push_back({std::move(p.state), p.action, static_cast<int64_t>(i)});
    }
  }
  return examples;
}

// One state of a held-out demonstration: the request the client sends and the state it names.
struct Sample {
  v1::PredictNextRequest request;
  State state;
};

std::vector<Sample> Samples(const std::vector<Demonstration>& demos, uint64_t seed) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  std::vector<Sample> out;
  for (const Demonstration& d : demos) {
    const std::string grid = d.structure.ToText();
    State state(d.structure);
    v1::PredictNextRequest request;
    request.set_grid(grid);
    request.set_top_k(5);
    for (const Action& a : d.actions) {
      out.push_back({request, state});
      if (!state.Apply(a).ok()) Fail("a held-out demonstration does not replay");
      convert::ActionToProto(spec, a, request.add_actions_so_far());
    }
  }
  std::mt19937_64 rng(seed);
  std::shuffle(out.begin(), out.end(), rng);
  return out;
}

// ---- In-process figures ----

struct Spread {
  double p50 = 0, p90 = 0, p99 = 0, max = 0;
  size_t n = 0;
};
Spread Summarize(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return {Percentile(v, 0.50), Percentile(v, 0.90), Percentile(v, 0.99), v.empty() ? NAN : v.back(),
          v.size()};
}

Spread TimeHandler(predictor::PredictorService& service, const std::vector<Sample>& samples,
                   int calls) {
  grpc::ServerContext ctx;
  std::vector<double> us;
  us.reserve(calls);
  for (int i = -500; i < calls; ++i) {  // the first 500: warm-up
    const Sample& s = samples[static_cast<size_t>(i + 500) % samples.size()];
    v1::PredictNextResponse response;
    auto start = Clock::now();
    grpc::Status status = service.AnswerPredictNext(ctx, s.request, &response);
    auto end = Clock::now();
    if (!status.ok()) Fail("PredictNext in process: " + status.error_message());
    if (response.actions_size() == 0) Fail("PredictNext in process: no action");
    if (i >= 0) us.push_back(Micros(end - start));
  }
  return Summarize(std::move(us));
}

// BatchPredictNext's handler on `batch` states at a time: the time per call, for `calls` calls.
Spread TimeBatch(predictor::PredictorService& service, const std::vector<Sample>& samples,
                 int batch, int calls) {
  grpc::ServerContext ctx;
  std::vector<double> us;
  us.reserve(calls);
  size_t next = 0;
  for (int i = -50; i < calls; ++i) {  // the first 50: warm-up
    v1::BatchPredictNextRequest request;
    for (int k = 0; k < batch; ++k) *request.add_requests() = samples[next++ % samples.size()].request;
    v1::BatchPredictNextResponse response;
    auto start = Clock::now();
    grpc::Status status = service.BatchPredictNext(&ctx, &request, &response);
    auto end = Clock::now();
    if (!status.ok()) Fail("BatchPredictNext in process: " + status.error_message());
    if (i >= 0) us.push_back(Micros(end - start));
  }
  return Summarize(std::move(us));
}

Spread TimePolicy(const training::NextActionPolicy& policy, const std::vector<Sample>& samples,
                  int calls) {
  const int actions = WorkspaceSpec::Default().action_count();
  std::vector<float> probs(actions);
  std::vector<int> valid;
  valid.reserve(actions);
  std::vector<double> us;
  us.reserve(calls);
  int64_t checksum = 0;
  for (int i = -500; i < calls; ++i) {
    const State& state = samples[static_cast<size_t>(i + 500) % samples.size()].state;
    auto start = Clock::now();
    policy.Distribution(state, {}, /*masked=*/true, probs.data());
    valid.clear();
    state.AppendValidActionIds(&valid);
    const size_t keep = std::min<size_t>(5, valid.size());
    std::partial_sort(valid.begin(), valid.begin() + keep, valid.end(), [&](int x, int y) {
      return probs[x] > probs[y] || (probs[x] == probs[y] && x < y);
    });
    auto end = Clock::now();
    checksum += valid.empty() ? 0 : valid[0];
    if (i >= 0) us.push_back(Micros(end - start));
  }
  if (checksum < 0) Fail("impossible");
  return Summarize(std::move(us));
}

Spread TimePlans(const training::NextActionPolicy& policy, int beam, int runs, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<double> ms;
  for (int i = -3; i < runs; ++i) {  // the first 3: warm-up
    Structure full = RandomValidStructure(WorkspaceSpec::Default(), rng, 1.0);
    if (full.block_count() != 45) Fail("a full structure without 45 blocks");
    auto start = Clock::now();
    StatusOr<planning::PlanResult> plan = planning::Plan(policy, full, {.beam_width = beam});
    auto end = Clock::now();
    if (!plan.ok()) Fail("Plan: " + plan.status().ToString());
    if (plan->actions.size() != 45) Fail("Plan: not 45 steps");
    if (i >= 0) ms.push_back(Micros(end - start) / 1000);
  }
  return Summarize(std::move(ms));
}

// ---- The load client ----

struct LoadResult {
  double rate = 0;
  double achieved = 0;
  int64_t sent = 0, ok = 0, errors = 0, dropped = 0;
  std::map<std::string, int64_t> error_codes;
  Spread latency_ms;
  double server_cores = NAN, client_cores = 0, machine_cores = 0;
  double cpu_pressure = NAN;  // share of the time some task waited for a CPU
  bool held = false;
};

struct AsyncCall {
  grpc::ClientContext ctx;
  v1::PredictNextResponse response;
  grpc::Status status;
  Clock::time_point scheduled;
  std::unique_ptr<grpc::ClientAsyncResponseReader<v1::PredictNextResponse>> reader;
};

struct LoadOptions {
  double duration = 60;
  int cq_threads = 1;
  int max_in_flight = 2000;
  double timeout = 1.0;
  std::string token;
  pid_t server_pid = 0;  // 0: the server is in this process or elsewhere
};

LoadResult RunRate(v1::Predictor::Stub& stub, const std::vector<Sample>& samples, double rate,
                   const LoadOptions& o) {
  grpc::CompletionQueue cq;
  std::atomic<int64_t> in_flight{0};
  std::atomic<int64_t> ok{0}, errors{0};
  std::mutex codes_mu;
  std::map<std::string, int64_t> codes;
  std::vector<std::vector<double>> latencies(o.cq_threads);
  std::vector<std::thread> collectors;
  Clock::time_point last_done = Clock::now();
  std::mutex last_mu;
  for (int t = 0; t < o.cq_threads; ++t) {
    latencies[t].reserve(static_cast<size_t>(rate * o.duration / o.cq_threads * 1.1) + 16);
    collectors.emplace_back([&, t] {
      void* tag;
      bool got;
      while (cq.Next(&tag, &got)) {
        auto* call = static_cast<AsyncCall*>(tag);
        const auto now = Clock::now();
        if (call->status.ok()) {
          latencies[t].push_back(Micros(now - call->scheduled) / 1000);
          ok.fetch_add(1, std::memory_order_relaxed);
        } else {
          errors.fetch_add(1, std::memory_order_relaxed);
          std::lock_guard<std::mutex> lock(codes_mu);
          ++codes[std::to_string(call->status.error_code()) + " " +
                  call->status.error_message().substr(0, 60)];
        }
        {
          std::lock_guard<std::mutex> lock(last_mu);
          last_done = std::max(last_done, now);
        }
        delete call;
        in_flight.fetch_sub(1, std::memory_order_release);
      }
    });
  }

  const double cpu_self0 = ProcessCpuSeconds(0);
  const double cpu_server0 = o.server_pid ? ProcessCpuSeconds(o.server_pid) : NAN;
  const MachineCpu machine0 = ReadMachineCpu();
  const double pressure0 = CpuPressureMicros();
  const auto start = Clock::now() + std::chrono::milliseconds(10);
  const int64_t total = static_cast<int64_t>(std::llround(rate * o.duration));
  int64_t dropped = 0;
  for (int64_t i = 0; i < total; ++i) {
    const auto scheduled =
        start + std::chrono::nanoseconds(static_cast<int64_t>(1e9 * static_cast<double>(i) / rate));
    if (Clock::now() < scheduled) std::this_thread::sleep_until(scheduled);
    if (in_flight.load(std::memory_order_acquire) >= o.max_in_flight) {
      ++dropped;  // the server is not keeping up; counted as an error
      continue;
    }
    auto* call = new AsyncCall;
    call->scheduled = scheduled;
    call->ctx.set_deadline(std::chrono::system_clock::now() +
                           std::chrono::microseconds(static_cast<int64_t>(o.timeout * 1e6)));
    if (!o.token.empty()) call->ctx.AddMetadata("authorization", "Bearer " + o.token);
    in_flight.fetch_add(1, std::memory_order_relaxed);
    call->reader = stub.AsyncPredictNext(&call->ctx, samples[static_cast<size_t>(i) % samples.size()].request, &cq);
    call->reader->Finish(&call->response, &call->status, call);
  }
  const auto sent_end = Clock::now();
  while (in_flight.load(std::memory_order_acquire) > 0) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  const double cpu_self1 = ProcessCpuSeconds(0);
  const double cpu_server1 = o.server_pid ? ProcessCpuSeconds(o.server_pid) : NAN;
  const MachineCpu machine1 = ReadMachineCpu();
  const double pressure1 = CpuPressureMicros();
  cq.Shutdown();
  for (auto& c : collectors) c.join();

  LoadResult r;
  r.rate = rate;
  r.sent = total - dropped;
  r.dropped = dropped;
  r.ok = ok.load();
  r.errors = errors.load() + dropped;
  r.error_codes = std::move(codes);
  if (dropped > 0) r.error_codes["client: over --max-in-flight"] = dropped;
  std::vector<double> all;
  for (auto& v : latencies) all.insert(all.end(), v.begin(), v.end());
  r.latency_ms = Summarize(std::move(all));
  const double window = Seconds(std::max(sent_end, last_done) - start);
  r.achieved = static_cast<double>(r.ok) / window;
  r.client_cores = (cpu_self1 - cpu_self0) / window;
  if (o.server_pid) r.server_cores = (cpu_server1 - cpu_server0) / window;
  const double ncpu = static_cast<double>(std::thread::hardware_concurrency());
  r.machine_cores = machine1.total > machine0.total
                        ? ncpu * static_cast<double>(machine1.busy - machine0.busy) /
                              static_cast<double>(machine1.total - machine0.total)
                        : NAN;
  r.cpu_pressure = (pressure1 - pressure0) / (window * 1e6);
  r.held = r.errors == 0 && r.achieved >= 0.98 * rate && r.latency_ms.p99 < 5.0;
  return r;
}

// ---- The predictor as a child process ----

class ChildPredictor {
 public:
  ChildPredictor(const std::string& binary, const std::string& store_address) {
    port_ = FreePort();
    const std::string listen = "127.0.0.1:" + std::to_string(port_);
    std::vector<std::string> args = {binary, "--store", store_address, "--listen", listen,
                                     "--log-level", "warn"};
    pid_ = fork();
    if (pid_ < 0) Fail("fork failed");
    if (pid_ == 0) {
      prctl(PR_SET_PDEATHSIG, SIGTERM);  // never outlive the benchmark
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(binary.c_str(), argv.data());
      perror("execv");
      _exit(127);
    }
  }
  ~ChildPredictor() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      int status;
      waitpid(pid_, &status, 0);
    }
  }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  pid_t pid() const { return pid_; }
  bool exited() {
    int status;
    return waitpid(pid_, &status, WNOHANG) == pid_ ? (pid_ = -1, true) : false;
  }

 private:
  pid_t pid_ = -1;
  int port_ = 0;
};

// Waits (up to `seconds`) until the predictor at `channel` reports SERVING.
bool WaitServing(const std::shared_ptr<grpc::Channel>& channel, double seconds,
                 ChildPredictor* child) {
  auto health = grpc::health::v1::Health::NewStub(channel);
  const auto until = Clock::now() + std::chrono::milliseconds(static_cast<int64_t>(seconds * 1000));
  while (Clock::now() < until) {
    if (child && child->exited()) return false;
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(500));
    grpc::health::v1::HealthCheckRequest request;
    request.set_service(v1::Predictor::service_full_name());
    grpc::health::v1::HealthCheckResponse response;
    if (health->Check(&ctx, request, &response).ok() &&
        response.status() == grpc::health::v1::HealthCheckResponse::SERVING) {
      return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

std::vector<double> ParseRates(const std::string& text) {
  std::vector<double> rates;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    double r = std::stod(item);
    if (r <= 0) Fail("--rates: " + item + " is not positive");
    rates.push_back(r);
  }
  if (rates.empty()) Fail("--rates: empty");
  return rates;
}

int Run(int argc, char** argv) {
  uint64_t seed = 1;
  int epochs = 3, train_threads = 2, calls = 10000, plans = 50;
  std::string artifact_path, save_artifact, predictor_binary, target, rates_text = "500,1000,2000,3000,4000";
  LoadOptions load;
  bool skip_load = false;
  CLI::App app{"predictor benchmark: in-process PredictNext and Plan; PredictNext through gRPC"};
  app.add_option("--seed", seed, "Seed of the synthetic data, the states and the structures")
      ->capture_default_str();
  app.add_option("--epochs", epochs, "Training epochs for the benchmark's model")->capture_default_str();
  app.add_option("--train-threads", train_threads)->capture_default_str();
  app.add_option("--artifact", artifact_path, "Serve this model artifact file instead of training one");
  app.add_option("--save-artifact", save_artifact, "Write the trained model's artifact here");
  app.add_option("--calls", calls, "In-process PredictNext calls")->capture_default_str();
  app.add_option("--plans", plans, "Plans of full structures, each strategy")->capture_default_str();
  app.add_option("--rates", rates_text, "PredictNext/s through gRPC, comma-separated")
      ->capture_default_str();
  app.add_option("--duration", load.duration, "Seconds each rate is held")->capture_default_str();
  app.add_option("--cq-threads", load.cq_threads, "Client completion-queue threads")
      ->capture_default_str();
  app.add_option("--max-in-flight", load.max_in_flight,
                 "Calls outstanding at most; a call over it is counted as an error")
      ->capture_default_str();
  app.add_option("--timeout", load.timeout, "Deadline of each call, seconds")->capture_default_str();
  app.add_option("--predictor-binary", predictor_binary,
                 "Run the load against this predictor binary as a child process");
  app.add_option("--target", target, "Run the load against a predictor at HOST:PORT");
  app.add_option("--token", load.token, "Bearer token for --target");
  app.add_flag("--skip-load", skip_load, "Only the in-process figures");
  CLI11_PARSE(app, argc, argv);
  if (!predictor_binary.empty() && !target.empty()) Fail("give --predictor-binary or --target, not both");
  if (load.cq_threads < 1 || calls < 1 || plans < 1 || load.duration <= 0) Fail("bad flag value");
  const std::vector<double> rates = ParseRates(rates_text);
  server::InitLogging("bench", "text", "warn").ok();
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  const std::string load_before = LoadAverage();

  // The store on a temporary file, with the synthetic data set.
  char pattern[] = "/tmp/rt-predictor-bench-XXXXXX";
  if (!mkdtemp(pattern)) Fail("mkdtemp failed");
  const std::string dir = pattern;
  struct Cleanup {
    std::string dir;
    ~Cleanup() { std::filesystem::remove_all(dir); }
  } cleanup{dir};
  auto store = storage::Store::Open(dir + "/store.db");
  if (!store.ok()) Fail("store: " + store.status().ToString());
  server::ServerOptions store_options;
  store_options.max_message_bytes = 64 << 20;
  server::ServiceHost store_host("demostore", store_options);
  demostore::DemostoreService store_service(**store, store_host.authorizer());
  store_host.AddService(&store_service, v1::DemonstrationStore::service_full_name());
  store_host.OnShutdown([&] { store_service.Shutdown(); });
  if (Status s = store_host.Start(); !s.ok()) Fail("store host: " + s.ToString());

  auto setup_start = Clock::now();
  const synth::SynthDataset data = synth::GenerateDataset(
      spec, {.structures = 300, .test_structures = 50, .demonstrators = 50,
             .demos_per_structure = 3, .seed = seed});
  {
    std::vector<storage::Store::BatchItem> items;
    for (size_t i = 0; i < data.train.size(); ++i) {
      items.push_back({data.train[i], "bench-" + std::to_string(i), static_cast<int64_t>(i + 1)});
    }
    auto outcome = (*store)->SubmitBatch("", items, /*all_or_nothing=*/true);
    if (!outcome.ok()) Fail("submit: " + outcome.status().ToString());
  }
  fprintf(stderr, "data: %zu training and %zu held-out demonstrations (%.1f s)\n",
          data.train.size(), data.test.size(), Seconds(Clock::now() - setup_start));

  // The model: trained here or read from a file; uploaded and promoted.
  server::StoreClient store_client({.address = store_host.address(), .max_message_bytes = 64 << 20},
                                   std::chrono::seconds(60));
  std::string artifact_bytes;
  std::string model_origin;
  if (!artifact_path.empty()) {
    std::ifstream in(artifact_path, std::ios::binary);
    if (!in) Fail("cannot read " + artifact_path);
    artifact_bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    model_origin = "read from " + artifact_path;
  } else {
    auto train_start = Clock::now();
    const auto examples = Examples(data.train);
    training::TrainingOptions options;  // the paper's network: conv 32-64, dense 256
    options.epochs = epochs;
    options.seed = seed;
    options.threads = train_threads;
    auto outcome = training::Train(spec, examples, {}, options, {});
    if (!outcome.ok()) Fail("train: " + outcome.status().ToString());
    auto bytes = artifact::SerializeModelArtifact(outcome->model, spec, {});
    if (!bytes.ok()) Fail("serialize: " + bytes.status().ToString());
    artifact_bytes = std::move(*bytes);
    char buf[160];
    snprintf(buf, sizeof buf, "trained here: %zu pairs, %d epochs, validation top-1 %.3f, %.1f s",
             examples.size(), epochs, outcome->best_validation_top1,
             Seconds(Clock::now() - train_start));
    model_origin = buf;
    if (!save_artifact.empty()) {
      std::ofstream out(save_artifact, std::ios::binary);
      out << artifact_bytes;
      if (!out) Fail("cannot write " + save_artifact);
    }
  }
  fprintf(stderr, "model: %s\n", model_origin.c_str());
  auto stored = store_client.UploadModel(artifact_bytes, {}, /*promote=*/true);
  if (!stored.ok()) Fail("upload: " + stored.status().ToString());

  // The predictor in this process.
  server::StoreClient predictor_store({.address = store_host.address(), .max_message_bytes = 64 << 20});
  predictor::ModelSource models(predictor_store, {});
  server::ServiceHost predictor_host("predictor", server::ServerOptions{});
  predictor::PredictorService service(models, predictor_host.authorizer());
  predictor_host.AddService(&service, v1::Predictor::service_full_name());
  predictor_host.SetServing(v1::Predictor::service_full_name(), false);
  models.OnServingChanged([&](const predictor::ServedModel&) {
    predictor_host.SetServing(v1::Predictor::service_full_name(), true);
  });
  predictor_host.OnShutdown([&] { models.Shutdown(); });
  if (Status s = predictor_host.Start(); !s.ok()) Fail("predictor host: " + s.ToString());
  models.Start();
  std::shared_ptr<const predictor::ServedModel> served;
  for (int i = 0; i < 6000 && !(served = models.Serving()); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  if (!served || served->name != stored->name()) Fail("the predictor did not load " + stored->name());
  const nn::Model& net = served->loaded.model;
  fprintf(stderr, "serving %s: %s, %lld parameters\n", served->name.c_str(),
          net.architecture().ToString().c_str(), static_cast<long long>(net.parameter_count()));

  const std::vector<Sample> samples = Samples(data.test, seed);
  fprintf(stderr, "%zu held-out states\n", samples.size());

  // In-process figures.
  fprintf(stderr, "in-process PredictNext ...\n");
  const Spread handler = TimeHandler(service, samples, calls);
  const Spread policy = TimePolicy(served->policy, samples, calls);
  std::vector<std::pair<int, Spread>> batches;
  for (int b : {8, 32}) batches.emplace_back(b, TimeBatch(service, samples, b, std::max(1, calls / b)));
  fprintf(stderr, "plans ...\n");
  const Spread greedy = TimePlans(served->policy, 1, plans, seed + 100);
  const Spread beam = TimePlans(served->policy, 8, plans, seed + 100);

  // Through gRPC.
  std::vector<LoadResult> results;
  std::string server_desc;
  if (!skip_load) {
    std::unique_ptr<ChildPredictor> child;
    std::string address;
    if (!predictor_binary.empty()) {
      child = std::make_unique<ChildPredictor>(predictor_binary, store_host.address());
      address = child->address();
      load.server_pid = child->pid();
      server_desc = "the predictor binary (" + predictor_binary + ") as a child process";
    } else if (!target.empty()) {
      address = target;
      server_desc = "an external predictor at " + target;
    } else {
      address = predictor_host.address();
      server_desc = "the predictor in the benchmark's own process";
    }
    grpc::ChannelArguments args;
    args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
    auto channel = grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
    if (!WaitServing(channel, 60, child.get())) Fail("the predictor at " + address + " is not serving");
    auto stub = v1::Predictor::NewStub(channel);
    // Warm-up: 2 s at the lowest rate, not reported.
    LoadOptions warm = load;
    warm.duration = 2;
    RunRate(*stub, samples, rates.front(), warm);
    for (double rate : rates) {
      fprintf(stderr, "%.0f/s for %.0f s ...\n", rate, load.duration);
      results.push_back(RunRate(*stub, samples, rate, load));
      const LoadResult& r = results.back();
      fprintf(stderr, "  achieved %.0f/s, p50 %.2f ms, p99 %.2f ms, max %.2f ms, errors %lld\n",
              r.achieved, r.latency_ms.p50, r.latency_ms.p99, r.latency_ms.max,
              static_cast<long long>(r.errors));
      for (const auto& [code, n] : r.error_codes) {
        fprintf(stderr, "    %lld x %s\n", static_cast<long long>(n), code.c_str());
      }
    }
  }
  const std::string load_after = LoadAverage();

  // The report.
  printf("## Predictor benchmark\n\n");
  printf("machine: %u hardware threads (nproc), %s; load average %s at the start, %s at the end\n",
         std::thread::hardware_concurrency(), CpuModel().c_str(), load_before.c_str(),
         load_after.c_str());
  printf("model: %s (%s, %lld parameters), %s\n", served->name.c_str(),
         net.architecture().ToString().c_str(), static_cast<long long>(net.parameter_count()),
         model_origin.c_str());
  printf("states: %zu of the %zu held-out demonstrations (seed %llu), top_k 5, sent as grid + "
         "actions_so_far\n\n",
         samples.size(), data.test.size(), static_cast<unsigned long long>(seed));
  printf("| in process, one thread | calls | p50 | p90 | p99 | goal |\n|---|---|---|---|---|---|\n");
  printf("| PredictorService::AnswerPredictNext (parse, replay, forward, top-5, response) | %zu | %.0f us | %.0f us | %.0f us | p50 <= 100 us |\n",
         handler.n, handler.p50, handler.p90, handler.p99);
  printf("| NetworkPolicy::Distribution + top-5 of the valid actions | %zu | %.0f us | %.0f us | %.0f us | |\n",
         policy.n, policy.p50, policy.p90, policy.p99);
  for (const auto& [b, t] : batches) {
    printf("| BatchPredictNext handler, %d states a call (per state: p50 %.0f us) | %zu | %.0f us | %.0f us | %.0f us | |\n",
           b, t.p50 / b, t.n, t.p50, t.p90, t.p99);
  }
  printf("| Plan, full 45-block structure, greedy | %zu | %.2f ms | %.2f ms | %.2f ms | <= 5 ms |\n",
         greedy.n, greedy.p50, greedy.p90, greedy.p99);
  printf("| Plan, full 45-block structure, beam 8 | %zu | %.2f ms | %.2f ms | %.2f ms | |\n\n",
         beam.n, beam.p50, beam.p90, beam.p99);
  if (!results.empty()) {
    printf("PredictNext through gRPC on loopback, open loop, %.0f s per rate, against %s; "
           "%d completion-queue thread(s), deadline %g s; latency from each call's scheduled "
           "time. CPU in cores (CPU seconds per second of wall time)%s; CPU pressure: the share of the time some runnable task on the machine waited for a CPU (/proc/pressure/cpu).\n\n",
           load.duration, server_desc.c_str(), load.cq_threads, load.timeout,
           load.server_pid ? "" : "; the benchmark process's CPU includes the server's");
    printf("| target /s | achieved /s | calls | p50 ms | p99 ms | max ms | errors | server CPU | benchmark process CPU | machine CPU (all processes) | CPU pressure | held |\n");
    printf("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    double best = 0;
    for (const LoadResult& r : results) {
      char server_cpu[32] = "-";
      if (!std::isnan(r.server_cores)) snprintf(server_cpu, sizeof server_cpu, "%.2f", r.server_cores);
      printf("| %.0f | %.0f | %lld | %.2f | %.2f | %.1f | %lld | %s | %.2f | %.2f | %.0f %% | %s |\n",
             r.rate, r.achieved, static_cast<long long>(r.ok), r.latency_ms.p50, r.latency_ms.p99,
             r.latency_ms.max, static_cast<long long>(r.errors), server_cpu, r.client_cores,
             r.machine_cores, 100 * r.cpu_pressure, r.held ? "yes" : "no");
      if (r.held) best = std::max(best, r.rate);
    }
    printf("\nheadline: the highest rate held (achieved within 2 %%, p99 < 5 ms, no error): ");
    if (best > 0) printf("%.0f PredictNext/s (goal: >= 5,000/s on 2 cores, p99 <= 5 ms)\n", best);
    else printf("none of the rates tried (goal: >= 5,000/s on 2 cores, p99 <= 5 ms)\n");
  }
  predictor_host.Shutdown();
  store_host.Shutdown();
  return 0;
}

}  // namespace
}  // namespace robotteam

int main(int argc, char** argv) { return robotteam::Run(argc, argv); }
