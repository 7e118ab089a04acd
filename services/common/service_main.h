// The entry point the services share: what every robotteam service does between `main` and
// serving, so that a service's main.cc holds only its own flags and objects.
//
//   class Demostore : public server::Service {
//    public:
//     void AddFlags(server::ServiceFlags& flags) override {
//       flags.Add("db", db_, "SQLite file or postgresql:// URI");  // also ROBOTTEAM_DEMOSTORE_DB
//     }
//     server::StartResult Setup(server::ServiceHost& host) override {
//       StatusOr<std::unique_ptr<Store>> store = Store::Open(db_);
//       if (!store.ok()) return server::StartError{"cannot open the database", store.status()};
//       ...                                  // objects the service keeps are members
//       host.AddService(service_.get(), v1::DemonstrationStore::service_full_name());
//       return std::nullopt;
//     }
//   };
//   int main(int argc, char** argv) {
//     Demostore service;
//     return server::RunService(argc, argv,
//                               {.name = "demostore", .env_prefix = "DEMOSTORE",
//                                .description = "...", .default_listen = "127.0.0.1:50051"},
//                               service);
//   }
//
// RunService, in order: blocks SIGINT and SIGTERM (so that only the final wait receives them),
// caps malloc's arenas (server.h, LimitMallocArenas), turns off abseil's lock-order checking
// (DisableLockOrderChecking), registers the common flags (AddServerFlags:
// --listen, --token-file, TLS, --log-format, --log-level, --metrics-listen, ...) and then the
// service's own, parses the command line (--help and bad flags end here, as CLI11 does), sets
// up logging, checks the network kernel path when the service runs the network, makes the
// ServiceHost, calls Setup, starts the host, calls Serving, and waits for SIGINT or SIGTERM, on
// which the host runs its shutdown hooks and drains (ServiceHost::Shutdown).
//
// Exit status: 0 after a signal (and after --help); CLI11's own non-zero code for a bad command
// line, with its message; 2 for a bad kernel path or a StartError that says 2; 1 when Setup
// fails otherwise or the host cannot start (e.g. its port is taken). Once logging is up, each
// failure is logged before the exit as "<what>: CODE: message".
#pragma once

#include <CLI/CLI.hpp>
#include <optional>
#include <string>

#include "core/status.h"
#include "services/common/server.h"

namespace robotteam::server {

// What a service is called and where it listens by default.
struct ServiceSpec {
  // "demostore": the logs' service name, the host's name and its metrics' label.
  std::string name;
  // "DEMOSTORE": every flag is overridable by ROBOTTEAM_DEMOSTORE_<FLAG> (EnvName).
  std::string env_prefix;
  // The first line of --help.
  std::string description;
  // --listen's default.
  std::string default_listen;
  // The trainer and predictor run the network: a forced kernel path (ROBOTTEAM_NN_KERNELS) that
  // this CPU lacks fails the start instead of the first job; the path is logged.
  bool runs_network = false;
};

// Why a service could not start: logged as "<what>: <status>" (just the status when `what` is
// empty); the process exits with `exit_code`.
struct StartError {
  std::string what;
  Status status;
  // 2 when the configuration is wrong (as for a bad flag), 1 when something it needs failed.
  int exit_code = 1;
};
// nullopt: the step succeeded.
using StartResult = std::optional<StartError>;

// Where a service registers its own flags; each one is also read from the environment, as
// ROBOTTEAM_<PREFIX>_<FLAG> (EnvName: "data-dir" -> ROBOTTEAM_GATEWAY_DATA_DIR).
class ServiceFlags {
 public:
  ServiceFlags(CLI::App& app, std::string env_prefix)
      : app_(app), env_prefix_(std::move(env_prefix)) {}

  // --FLAG bound to `value`; the returned option takes CLI11's checks and defaults.
  template <typename T>
  CLI::Option* Add(const std::string& flag, T& value, const std::string& help) {
    return app_.add_option("--" + flag, value, help)->envname(EnvName(env_prefix_, flag));
  }
  // --PEER and --PEER-token of a service this one calls (AddPeerFlags).
  void AddPeer(const std::string& peer, const std::string& what, ChannelOptions* options) {
    AddPeerFlags(app_, env_prefix_, peer, what, options);
  }

 private:
  CLI::App& app_;
  std::string env_prefix_;
};

// A service's own part of its process. RunService calls it from the main thread only.
class Service {
 public:
  virtual ~Service() = default;
  // Registers the service's own flags, bound to members (the common flags are there already).
  virtual void AddFlags(ServiceFlags& flags) = 0;
  // After the flags are parsed and logging is set up: opens what the service needs and adds its
  // gRPC services, gauges and shutdown hooks to `host`, which is not started yet. Whatever must
  // live while the host serves is kept in members: the host is destroyed before the Service.
  virtual StartResult Setup(ServiceHost& host) = 0;
  // Once the host serves: starts work that needs the server up, logs a summary.
  virtual void Serving(ServiceHost& /*host*/) {}
};

// Runs `service` as the process; returns main's exit status (see above).
int RunService(int argc, char** argv, const ServiceSpec& spec, Service& service);

}  // namespace robotteam::server
