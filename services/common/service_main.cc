#include "services/common/service_main.h"

#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdio>

#include "core/nn/kernels.h"

namespace robotteam::server {
namespace {

int Fail(const StartError& error) {
  if (error.what.empty()) {
    spdlog::error("{}", error.status.ToString());
  } else {
    spdlog::error("{}: {}", error.what, error.status.ToString());
  }
  return error.exit_code;
}

}  // namespace

int RunService(int argc, char** argv, const ServiceSpec& spec, Service& service) {
  // Before any thread starts: threads inherit the signal mask, and glibc fixes the arena cap
  // when it makes its second arena.
  BlockTerminationSignals();
  LimitMallocArenas();
  DisableLockOrderChecking();

  CLI::App app{spec.description};
  ServerOptions options;
  options.listen = spec.default_listen;
  AddServerFlags(app, spec.env_prefix, &options);
  ServiceFlags flags(app, spec.env_prefix);
  service.AddFlags(flags);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }

  if (Status s = InitLogging(spec.name, options.log_format, options.log_level); !s.ok()) {
    // No logger yet.
    std::fprintf(stderr, "%s: %s\n", spec.name.c_str(), s.ToString().c_str());
    return 2;
  }
  if (spec.runs_network) {
    if (Status s = nn::ConfigureKernels(); !s.ok()) return Fail({"", s, 2});
    spdlog::info("network kernels: {}", nn::KernelPathName(nn::ActiveKernelPath()));
  }

  ServiceHost host(spec.name, options);
  if (StartResult failed = service.Setup(host)) return Fail(*failed);
  if (Status s = host.Start(); !s.ok()) return Fail({"cannot start", s});
  service.Serving(host);
  WaitForTerminationSignal(host);
  return 0;
}

}  // namespace robotteam::server
