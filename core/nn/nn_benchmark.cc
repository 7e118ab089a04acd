// nn_benchmark: the speed of core/nn beside Eigen's own GEMM on the same threads.
//
//   cmake -S . -B build-rel -DCMAKE_BUILD_TYPE=Release -DROBOTTEAM_UNIT_ONLY=ON
//   cmake --build build-rel -j2 --target nn_benchmark
//   build-rel/core/nn/nn_benchmark [--network paper|per-cell] [--threads 2] [--batch 64]
//                                  [--steps 300] [--pairs 5000] [--epochs 0] [--forwards 20000]
//                                  [--json FILE]
//
// Prints, for a network on the default workspace (2 block types, 90 actions): the paper's
// (default), or with --network per-cell the default search's first candidate (conv 32-32-32
// with global context, per-cell 32, 15 extra input channels, which here hold the cell's
// coordinates and random values in place of the cell features);
//   - training samples/s at the batch size, and the GFLOP/s that makes (forward + backward
//     FLOPs counted densely, padding included, as the GEMMs compute them);
//   - minor page faults per training step (should be 0: buffers are reused);
//   - one-state forward latency p50/p99 (Model::Forward with batch 1) and batch-256 inference
//     in states/s (--json writes these three to FILE, for scripts/bench-vs-pytorch.sh);
//   - Eigen's float GEMM on 1024x1024x1024, on one thread and split by columns over the same
//     threads (Eigen without OpenMP is single-threaded, so this is how its kernel would use
//     them), and the ratio of training GFLOP/s to it;
//   - with --epochs N, an N-epoch run over --pairs random (state, action) pairs in shuffled
//     minibatches, timed end to end (the goal: 5,000 pairs x 30 epochs in under 60 s).
// --steps 0 skips the training figures. Timed figures are the median of several repetitions,
// because the machine is shared.
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/generate.h"
#include "core/nn/internal/conv_kernels.h"
#include "core/nn/internal/kernel_choice.h"
#include "core/nn/kernels.h"
#include "core/nn/model.h"
#include "core/nn/thread_pool.h"
#include "core/state.h"

namespace robotteam::nn {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

long MinorFaults() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_minflt;
}

struct Options {
  std::string network = "paper";
  std::string json;
  int threads = 2;
  int batch = 64;
  int steps = 300;
  int pairs = 5000;
  int epochs = 0;
  int forwards = 20000;
  int layers = 0;  // 1: only compare the kernel paths layer by layer
};

Options Parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    const int v = std::atoi(argv[i + 1]);
    if (flag == "--network") o.network = argv[i + 1];
    else if (flag == "--json") o.json = argv[i + 1];
    else if (flag == "--threads") o.threads = std::max(1, v);
    else if (flag == "--batch") o.batch = std::max(1, v);
    else if (flag == "--steps") o.steps = v <= 0 ? 0 : std::max(10, v);
    else if (flag == "--pairs") o.pairs = std::max(1, v);
    else if (flag == "--epochs") o.epochs = std::max(0, v);
    else if (flag == "--forwards") o.forwards = std::max(100, v);
    else if (flag == "--layers") o.layers = v;
    else {
      std::fprintf(stderr, "unknown flag %s\n", flag.c_str());
      std::exit(2);
    }
  }
  if (o.network != "paper" && o.network != "per-cell") {
    std::fprintf(stderr, "--network: %s is not paper or per-cell\n", o.network.c_str());
    std::exit(2);
  }
  return o;
}

// Random (state, action) pairs from random structures and orders, like a replay set. Each
// input is the state's encoding, then `extra` channels: the cell's level, row and column
// scaled to [0, 1], then random values, half of them 0 (as a ReLU would leave them).
void MakePairs(int count, int extra, std::vector<float>* inputs, std::vector<int>* targets) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  std::mt19937_64 rng(12345);
  inputs->clear();
  targets->clear();
  const int cells = spec.cell_count();
  std::vector<float> x(static_cast<size_t>(spec.action_count() + extra * cells));
  while (static_cast<int>(targets->size()) < count) {
    Structure s = RandomValidStructure(spec, rng, 0.6);
    State state(s);
    for (const Action& a : RandomValidOrder(s, rng)) {
      if (static_cast<int>(targets->size()) == count) break;
      state.Encode(x.data());
      for (int c = 0; c < extra; ++c) {
        for (int p = 0; p < cells; ++p) {
          const Cell cell = spec.CellAt(p);
          const double coordinate[3] = {cell.level / 2.0, cell.row / 2.0, cell.col / 4.0};
          const double u = UniformDouble(rng);
          x[static_cast<size_t>(spec.action_count() + c * cells + p)] = static_cast<float>(
              c < 3 ? coordinate[c] : (u < 0.5 ? 0.0 : u));
        }
      }
      inputs->insert(inputs->end(), x.begin(), x.end());
      const int id = spec.ActionId(a);
      targets->push_back(id);
      state.ApplyUnchecked(id);
    }
  }
}

// GFLOP/s of C = A * B for n x n x n, each of `threads` threads computing its share of C's
// columns with Eigen's single-threaded GEMM.
double EigenGemm(int n, int threads, ThreadPool& pool) {
  using M = Eigen::MatrixXf;
  M a = M::Random(n, n), b = M::Random(n, n), c(n, n);
  auto once = [&] {
    pool.Run(threads, [&](int t) {
      const int begin = n * t / threads, end = n * (t + 1) / threads;
      c.middleCols(begin, end - begin).noalias() = a * b.middleCols(begin, end - begin);
    });
  };
  once();
  std::vector<double> rates;
  for (int rep = 0; rep < 7; ++rep) {
    const auto t0 = Clock::now();
    once();
    rates.push_back(2.0 * n * n * n / Seconds(t0, Clock::now()) / 1e9);
  }
  return Median(rates);
}

// The FMA peak of one kernel path on `threads` threads, in GFLOP/s.
double FmaPeak(const internal::ConvKernelTable& table, int threads, ThreadPool& pool) {
  constexpr int64_t kIterations = 20'000'000;
  std::vector<double> rates;
  for (int rep = 0; rep < 5; ++rep) {
    double flops[2] = {0, 0};
    const auto t0 = Clock::now();
    pool.Run(threads, [&](int t) { flops[t] = table.fma_peak_loop(kIterations); });
    rates.push_back((flops[0] + flops[1]) / Seconds(t0, Clock::now()) / 1e9);
  }
  return Median(rates);
}

void CompareDensePaths(const std::vector<KernelPath>& paths);

// Each path's convolutions on the shapes that matter, timed in turns (so that a change in the
// machine's load hits every path alike), on one thread, as each training thread runs them: the
// in-bounds GFLOP/s and its share of the path's FMA peak on one thread.
void CompareKernelPaths(ThreadPool& pool) {
  const CpuFeatures cpu = CpuFeatures::Detect();
  std::vector<KernelPath> paths = {KernelPath::kPortable};
  for (KernelPath p : {KernelPath::kAvx2, KernelPath::kAvx512}) {
    if (ChooseKernelPath(KernelPathName(p), cpu).ok()) paths.push_back(p);
  }
  std::printf("cpu: %s; active kernels: %s\n", cpu.ToString().c_str(),
              KernelPathName(ActiveKernelPath()).data());
  for (KernelPath p : paths) {
    if (p == KernelPath::kPortable) continue;
    const auto& table = p == KernelPath::kAvx2 ? internal::Avx2ConvKernels()
                                               : internal::Avx512ConvKernels();
    std::printf("FMA peak, %s: %.1f GFLOP/s on 1 thread, %.1f on 2\n",
                KernelPathName(p).data(), FmaPeak(table, 1, pool), FmaPeak(table, 2, pool));
  }
  struct Layer {
    const char* name;
    Conv3dShape shape;
  };
  const Layer layers[] = {{"paper conv1 32->64", {32, 64, 3, 3, 5}},
                          {"per-cell conv 64->32", {64, 32, 3, 3, 5}},
                          {"paper conv0 2->32", {2, 32, 3, 3, 5}}};
  const int batch = 64;
  std::mt19937_64 rng(5);
  for (const Layer& layer : layers) {
    Conv3d<float> conv(layer.shape);
    std::vector<float> x(static_cast<size_t>(batch * conv.input_size()));
    std::vector<float> w(static_cast<size_t>(layer.shape.kernel_size()));
    std::vector<float> b(static_cast<size_t>(layer.shape.out_channels));
    std::vector<float> y(static_cast<size_t>(batch * conv.output_size()));
    std::vector<float> dy(y.size()), dw(w.size()), db(b.size()), dx(x.size());
    std::vector<float> scratch(static_cast<size_t>(conv.ScratchSize(batch)));
    for (auto* v : {&x, &w, &dy}) {
      for (float& e : *v) e = static_cast<float>(UniformDouble(rng) - 0.5);
    }
    const bool first = layer.shape.in_channels <= 2;  // the first layer needs no input gradient
    std::vector<std::vector<double>> fwd(paths.size()), bwd(paths.size());
    for (int rep = 0; rep < 15; ++rep) {
      for (size_t i = 0; i < paths.size(); ++i) {
        internal::OverrideKernelPathForTesting(paths[i]);
        auto t0 = Clock::now();
        for (int j = 0; j < 5; ++j) conv.Forward(x.data(), batch, w.data(), b.data(), y.data(), scratch.data());
        auto t1 = Clock::now();
        for (int j = 0; j < 5; ++j) {
          conv.Backward(x.data(), dy.data(), batch, w.data(), dw.data(), db.data(),
                        first ? nullptr : dx.data(), scratch.data());
        }
        auto t2 = Clock::now();
        fwd[i].push_back(Seconds(t0, t1) / 5);
        bwd[i].push_back(Seconds(t1, t2) / 5);
      }
    }
    internal::OverrideKernelPathForTesting(std::nullopt);
    const double in_bounds = layer.shape.InBoundsFlops() * batch;
    for (size_t i = 0; i < paths.size(); ++i) {
      const double f = Median(fwd[i]), g = Median(bwd[i]);
      std::printf("%s, batch %d, %s: forward %.0f us (%.1f GFLOP/s in bounds), backward %.0f us "
                  "(%.1f)\n",
                  layer.name, batch, KernelPathName(paths[i]).data(), f * 1e6, in_bounds / f / 1e9,
                  g * 1e6, (first ? 1 : 2) * in_bounds / g / 1e9);
    }
  }
  CompareDensePaths(paths);
}

// The paper's dense layers on each path, timed in turns as the convolutions are.
void CompareDensePaths(const std::vector<KernelPath>& paths) {
  struct Layer {
    const char* name;
    int in, out, rows;
  };
  const Layer layers[] = {{"paper dense 2880->256", 2880, 256, 64},
                          {"paper logits 256->90", 256, 90, 64},
                          {"per-cell dense 64->32", 64, 32, 64 * 45}};
  std::mt19937_64 rng(6);
  for (const Layer& layer : layers) {
    Dense<float> dense(layer.in, layer.out);
    auto random = [&](int64_t n) {
      std::vector<float> v(static_cast<size_t>(n));
      for (float& e : v) e = static_cast<float>(UniformDouble(rng) - 0.5);
      return v;
    };
    const std::vector<float> x = random(int64_t{layer.rows} * layer.in);
    const std::vector<float> w = random(int64_t{layer.in} * layer.out);
    const std::vector<float> b = random(layer.out), dy = random(int64_t{layer.rows} * layer.out);
    std::vector<float> y(dy.size()), dw(w.size()), db(b.size()), dx(x.size());
    std::vector<std::vector<double>> fwd(paths.size()), bwd(paths.size());
    for (int rep = 0; rep < 15; ++rep) {
      for (size_t i = 0; i < paths.size(); ++i) {
        internal::OverrideKernelPathForTesting(paths[i]);
        auto t0 = Clock::now();
        for (int j = 0; j < 5; ++j) dense.Forward(x.data(), layer.rows, w.data(), b.data(), y.data());
        auto t1 = Clock::now();
        for (int j = 0; j < 5; ++j) {
          dense.Backward(x.data(), dy.data(), layer.rows, w.data(), dw.data(), db.data(), dx.data());
        }
        auto t2 = Clock::now();
        fwd[i].push_back(Seconds(t0, t1) / 5);
        bwd[i].push_back(Seconds(t1, t2) / 5);
      }
    }
    internal::OverrideKernelPathForTesting(std::nullopt);
    const double flops = dense.Flops() * layer.rows;
    for (size_t i = 0; i < paths.size(); ++i) {
      const double f = Median(fwd[i]), g = Median(bwd[i]);
      std::printf("%s, %d rows, %s: forward %.0f us (%.1f GFLOP/s), backward %.0f us (%.1f)\n",
                  layer.name, layer.rows, KernelPathName(paths[i]).data(), f * 1e6,
                  flops / f / 1e9, g * 1e6, 2 * flops / g / 1e9);
    }
  }
}

int Main(int argc, char** argv) {
  const Options o = Parse(argc, argv);
  if (Status s = ConfigureKernels(); !s.ok()) {
    std::fprintf(stderr, "%s\n", s.ToString().c_str());
    return 2;
  }
  if (o.layers) {
    ThreadPool pool(2);
    CompareKernelPaths(pool);
    return 0;
  }
  const bool per_cell = o.network == "per-cell";
  const int extra = per_cell ? 15 : 0;
  Architecture arch = Architecture::ForWorkspace(WorkspaceSpec::Default(), extra);
  if (per_cell) {
    arch.conv_channels = {32, 32, 32};
    arch.dense_units = {32};
    arch.head = Head::kPerCell;
    arch.global_context = true;
  }
  StatusOr<Model> created = Model::Create(arch, 1);
  if (!created.ok()) {
    std::fprintf(stderr, "%s\n", created.status().ToString().c_str());
    return 1;
  }
  Model model = *std::move(created);
  model.set_threads(o.threads);
#if defined(__AVX512F__)
  const char* isa = "AVX-512";
#elif defined(__AVX2__)
  const char* isa = "AVX2+FMA";
#else
  const char* isa = "SSE";
#endif
  double load[1] = {0};
  if (getloadavg(load, 1) != 1) load[0] = -1;
  std::printf("model: %s, %lld parameters, %.3f MFLOP forward / %.3f MFLOP forward+backward a sample\n",
              arch.ToString().c_str(), static_cast<long long>(model.parameter_count()),
              model.ForwardFlops() / 1e6, model.TrainingFlops() / 1e6);
  std::printf("threads: %d, Eigen SIMD: %s, load average before: %.2f\n", o.threads, isa, load[0]);

  std::vector<float> inputs;
  std::vector<int> targets;
  MakePairs(std::max({o.pairs, o.batch, 256}), extra, &inputs, &targets);
  const int n_pairs = static_cast<int>(targets.size());
  const size_t in = static_cast<size_t>(model.input_size());

  // Training throughput at a fixed batch size.
  Adam adam;
  std::mt19937_64 rng(1);
  const int batches = n_pairs / o.batch;
  auto step = [&](int i) {
    const int b = i % batches;
    model.TrainStep(inputs.data() + static_cast<size_t>(b) * o.batch * in,
                    targets.data() + static_cast<size_t>(b) * o.batch, o.batch, adam, rng);
  };
  double train_gflops = 0;
  if (o.steps > 0) {
    for (int i = 0; i < 20; ++i) step(i);  // warm-up: buffers, caches, Adam state
    const int reps = 5;
    const int per_rep = std::max(1, o.steps / reps);
    std::vector<double> step_times;
    const long faults0 = MinorFaults();
    for (int r = 0; r < reps; ++r) {
      const auto t0 = Clock::now();
      for (int i = 0; i < per_rep; ++i) step(i);
      step_times.push_back(Seconds(t0, Clock::now()) / per_rep);
    }
    const double faults_per_step = static_cast<double>(MinorFaults() - faults0) / (reps * per_rep);
    const double t_step = Median(step_times);
    train_gflops = model.TrainingFlops() * o.batch / t_step / 1e9;
    std::printf("training: batch %d, %.2f ms/step, %.0f samples/s, %.1f GFLOP/s, %.2f minor page "
                "faults/step\n",
                o.batch, t_step * 1e3, o.batch / t_step, train_gflops, faults_per_step);
  }

  // One-state forward latency.
  std::vector<float> logits(90);
  std::vector<double> lat;
  lat.reserve(static_cast<size_t>(o.forwards));
  for (int i = 0; i < 200; ++i) model.Forward(inputs.data() + (i % n_pairs) * in, 1, logits.data());
  for (int i = 0; i < o.forwards; ++i) {
    const float* x = inputs.data() + static_cast<size_t>(i % n_pairs) * in;
    const auto t0 = Clock::now();
    model.Forward(x, 1, logits.data());
    lat.push_back(Seconds(t0, Clock::now()) * 1e6);
  }
  std::sort(lat.begin(), lat.end());
  const double p50 = lat[lat.size() / 2], p99 = lat[lat.size() * 99 / 100];
  std::printf("forward, one state: p50 %.1f us, p99 %.1f us (%d calls)\n", p50, p99, o.forwards);

  // Inference in batches of 256 (the predictor's BatchPredictNext path).
  std::vector<float> batch_logits(256 * 90);
  std::vector<double> rates;
  for (int rep = 0; rep < 7; ++rep) {
    const auto t0 = Clock::now();
    for (int i = 0; i < 20; ++i) model.Forward(inputs.data(), 256, batch_logits.data());
    rates.push_back(20 * 256 / Seconds(t0, Clock::now()));
  }
  const double batch_rate = Median(rates);
  std::printf("forward, batch 256: %.0f states/s\n", batch_rate);
  if (!o.json.empty()) {
    std::FILE* f = std::fopen(o.json.c_str(), "w");
    if (f == nullptr) {
      std::fprintf(stderr, "--json: cannot write %s\n", o.json.c_str());
      return 1;
    }
    std::fprintf(f,
                 "{\"network\": \"%s\", \"forward1_p50_us\": %.2f, \"forward1_p99_us\": %.2f, "
                 "\"batch256_states_per_second\": %.0f}\n",
                 o.network.c_str(), p50, p99, batch_rate);
    std::fclose(f);
  }
  if (o.steps == 0) return 0;

  // Eigen's own large GEMM on the same threads.
  ThreadPool pool(o.threads);
  const double gemm1 = EigenGemm(1024, 1, pool);
  const double gemm_n = o.threads > 1 ? EigenGemm(1024, o.threads, pool) : gemm1;
  std::printf("Eigen float GEMM 1024^3: %.1f GFLOP/s on 1 thread, %.1f GFLOP/s on %d threads\n",
              gemm1, gemm_n, o.threads);
  std::printf("training / GEMM on %d threads: %.0f %%\n", o.threads, 100 * train_gflops / gemm_n);

  if (o.epochs > 0) {
    StatusOr<Model> fresh = Model::Create(arch, 2);
    Model m = *std::move(fresh);
    m.set_threads(o.threads);
    Adam opt;
    std::mt19937_64 shuffle_rng(3);
    std::vector<int> order(static_cast<size_t>(n_pairs));
    std::vector<float> bx(static_cast<size_t>(o.batch) * in);
    std::vector<int> by(static_cast<size_t>(o.batch));
    double last_loss = 0;
    const auto t0 = Clock::now();
    for (int e = 0; e < o.epochs; ++e) {
      for (int i = 0; i < n_pairs; ++i) order[static_cast<size_t>(i)] = i;
      for (int i = n_pairs - 1; i > 0; --i) std::swap(order[i], order[UniformInt(shuffle_rng, i + 1)]);
      double sum = 0;
      int count = 0;
      for (int b0 = 0; b0 < n_pairs; b0 += o.batch) {
        const int n = std::min(o.batch, n_pairs - b0);
        for (int j = 0; j < n; ++j) {
          const int src = order[static_cast<size_t>(b0 + j)];
          std::memcpy(bx.data() + j * in, inputs.data() + static_cast<size_t>(src) * in,
                      in * sizeof(float));
          by[j] = targets[src];
        }
        sum += m.TrainStep(bx.data(), by.data(), n, opt, rng) * n;
        count += n;
      }
      last_loss = sum / count;
    }
    std::printf("run: %d pairs x %d epochs (batch %d) in %.1f s, last epoch's mean loss %.3f\n",
                n_pairs, o.epochs, o.batch, Seconds(t0, Clock::now()), last_loss);
  }
  if (getloadavg(load, 1) == 1) std::printf("load average after: %.2f\n", load[0]);
  return 0;
}

}  // namespace
}  // namespace robotteam::nn

int main(int argc, char** argv) { return robotteam::nn::Main(argc, argv); }
