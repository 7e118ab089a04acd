// rtctl: the command line for people and scripts over the robotteam services.
//
//   rtctl health                          # is every configured service serving?
//   rtctl import demos.jsonl              # all or nothing; prints how many were stored
//   rtctl train --wait --promote          # trains on the store's data, progress live
//   rtctl plan "xxxxx/x...x/xxxxx"        # the plan as a sequence of grids (Fig. 9)
//   rtctl stats --json                    # proto3 JSON (field names as in the protos)
//
// The commands live in *_commands.cc, one file per service; exit codes in rtctl.h.
#include <CLI/CLI.hpp>
#include <cstdio>

#include "clients/rtctl/rtctl.h"

namespace robotteam::rtctl {
namespace {

int Run(int argc, char** argv) {
  Globals g;
  CLI::App app{"rtctl: the robotteam command line"};
  app.require_subcommand(1);
  // Global flags (--json, addresses, --token) may also come after the subcommand.
  app.fallthrough();
  app.footer(
      "Exit codes: 0 ok; 1 the service failed the request; 2 usage; 3 service unreachable; "
      "4 invalid input; 5 not found; 6 unauthenticated or permission denied.\n"
      "Addresses and the token may also come from ROBOTTEAM_STORE, ROBOTTEAM_TRAINER, "
      "ROBOTTEAM_PREDICTOR, ROBOTTEAM_GATEWAY and ROBOTTEAM_TOKEN.");
  app.add_option("--store", g.store, "Demonstration store address")
      ->envname("ROBOTTEAM_STORE")->capture_default_str();
  app.add_option("--trainer", g.trainer, "Trainer address")
      ->envname("ROBOTTEAM_TRAINER")->capture_default_str();
  app.add_option("--predictor", g.predictor, "Predictor address")
      ->envname("ROBOTTEAM_PREDICTOR")->capture_default_str();
  app.add_option("--gateway", g.gateway, "Robot gateway address")
      ->envname("ROBOTTEAM_GATEWAY")->capture_default_str();
  app.add_option("--token", g.token, "Bearer token")->envname("ROBOTTEAM_TOKEN");
  app.add_option("--tls-ca", g.tls_ca, "PEM CA bundle: use TLS and verify servers against it")
      ->envname("ROBOTTEAM_TLS_CA");
  app.add_option("--timeout", g.timeout_s, "Deadline of each call, seconds")->capture_default_str();
  app.add_flag("--json", g.json, "Machine-readable output (proto3 JSON, proto field names)");

  Client client(g);
  Runner run(client);

  AddStoreCommands(app, run);
  AddTrainerCommands(app, run);
  AddPredictorCommands(app, run);
  AddGatewayCommands(app, run);
  AddCameraCommands(app, run);

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return kUsage;
  }
  if (run.action) run.action();
  if (run.failure) {
    fprintf(stderr, "rtctl: %s\n", run.failure->message.c_str());
    return run.failure->code;
  }
  return kOk;
}

}  // namespace
}  // namespace robotteam::rtctl

int main(int argc, char** argv) { return robotteam::rtctl::Run(argc, argv); }
