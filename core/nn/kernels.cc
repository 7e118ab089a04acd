#include "core/nn/kernels.h"

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <string>

#include "core/nn/internal/kernel_choice.h"

namespace robotteam::nn {
namespace {

constexpr const char* kVariable = "ROBOTTEAM_NN_KERNELS";

struct Choice {
  Status status;
  KernelPath path = KernelPath::kPortable;
};

const Choice& ProcessChoice() {
  static const Choice choice = [] {
    const char* value = std::getenv(kVariable);
    StatusOr<KernelPath> path =
        ChooseKernelPath(value == nullptr ? "" : value, CpuFeatures::Detect());
    if (!path.ok()) return Choice{path.status(), KernelPath::kPortable};
    return Choice{Status::Ok(), *path};
  }();
  return choice;
}

}  // namespace

std::string_view KernelPathName(KernelPath path) {
  switch (path) {
    case KernelPath::kPortable:
      return "portable";
    case KernelPath::kAvx2:
      return "avx2";
    case KernelPath::kAvx512:
      return "avx512";
  }
  return "portable";
}

CpuFeatures CpuFeatures::Detect() {
  CpuFeatures f;
#if defined(__x86_64__) || defined(__i386__)
  __builtin_cpu_init();
  f.avx2 = __builtin_cpu_supports("avx2");
  f.fma = __builtin_cpu_supports("fma");
  f.avx512f = __builtin_cpu_supports("avx512f");
#endif
  return f;
}

std::string CpuFeatures::ToString() const {
  std::string s;
  auto add = [&s](bool has, const char* name) {
    if (!has) return;
    if (!s.empty()) s += ", ";
    s += name;
  };
  add(avx2, "AVX2");
  add(fma, "FMA");
  add(avx512f, "AVX-512F");
  return s.empty() ? "none of AVX2, FMA, AVX-512F" : s;
}

StatusOr<KernelPath> ChooseKernelPath(std::string_view requested, const CpuFeatures& cpu) {
  const std::string named = std::string(kVariable) + "=" + std::string(requested);
  const bool has_avx2 = cpu.avx2 && cpu.fma;
  if (requested.empty() || requested == "auto") {
    if (cpu.avx512f && has_avx2) return KernelPath::kAvx512;
    if (has_avx2) return KernelPath::kAvx2;
    return KernelPath::kPortable;
  }
  if (requested == "portable") return KernelPath::kPortable;
  if (requested == "avx2") {
    if (!has_avx2) {
      return Status::FailedPrecondition(named + ": this CPU lacks " +
                                        (cpu.avx2 ? "FMA" : "AVX2") + " (it has " +
                                        cpu.ToString() + ")");
    }
    return KernelPath::kAvx2;
  }
  if (requested == "avx512") {
    if (!cpu.avx512f || !has_avx2) {
      return Status::FailedPrecondition(named + ": this CPU lacks " +
                                        (cpu.avx512f ? "AVX2 or FMA" : "AVX-512F") +
                                        " (it has " + cpu.ToString() + ")");
    }
    return KernelPath::kAvx512;
  }
  return Status::InvalidArgument(named + ": not one of auto, avx512, avx2, portable");
}

Status ConfigureKernels() { return ProcessChoice().status; }

KernelPath ActiveKernelPath() {
  const Choice& choice = ProcessChoice();
  if (!choice.status.ok()) {
    // A program that did not call ConfigureKernels at start: stop here, with the reason,
    // rather than run on a path the user did not ask for.
    std::fprintf(stderr, "%s\n", choice.status.ToString().c_str());
    std::abort();
  }
  return choice.path;
}

namespace internal {
namespace {
std::atomic<int> override_path{-1};  // a KernelPath, or -1 for none
}  // namespace

void OverrideKernelPathForTesting(std::optional<KernelPath> path) {
  override_path.store(path ? static_cast<int>(*path) : -1);
}

const ConvKernelTable* ActiveConvKernels() {
  const int forced = override_path.load(std::memory_order_relaxed);
  switch (forced >= 0 ? static_cast<KernelPath>(forced) : ActiveKernelPath()) {
    case KernelPath::kAvx512:
      return &Avx512ConvKernels();
    case KernelPath::kAvx2:
      return &Avx2ConvKernels();
    case KernelPath::kPortable:
      return nullptr;
  }
  return nullptr;
}

}  // namespace internal
}  // namespace robotteam::nn
