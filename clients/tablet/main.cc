// tablet: the AR tablet's command-line front end.
//
//   tablet --gateway 127.0.0.1:50054 manual --grid "xx.../...../....." --as p07 < commands
//     commands, one a line: "fetch CUBE [mobile-1]", "place LEVEL ROW COL", "status", "end"
//   tablet --gateway 127.0.0.1:50054 build "xxxxx/x...x/xxxxx"
//
// Exit codes: 0 done (manual: the session was submitted or ended as a draft by "end"; build:
// the construction equals the structure), 1 the gateway refused or the build failed, 2 usage,
// 3 the gateway could not be reached.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>
#include <sstream>

#include "clients/tablet/tablet_client.h"

namespace {

using namespace robotteam;

int ExitCode(const Status& s) {
  return s.code() == StatusCode::kUnavailable || s.code() == StatusCode::kDeadlineExceeded ? 3 : 1;
}

void Show(const v1::ManualSession& s) {
  printf("%s  %s  %d placed  construction %s\n  %s\n", s.name().c_str(),
         v1::ManualSession::State_Name(s.state()).c_str(), s.actions_size(),
         s.construction_grid().c_str(), s.last_message().c_str());
  fflush(stdout);
}

int Manual(tablet::TabletClient& tablet, const std::string& grid, const std::string& person) {
  StatusOr<v1::ManualSession> session = tablet.StartManual(grid, person);
  if (!session.ok()) {
    fprintf(stderr, "tablet: %s\n", session.status().ToString().c_str());
    return ExitCode(session.status());
  }
  Show(*session);
  const std::string name = session->name();
  std::string line;
  for (int n = 1; std::getline(std::cin, line); ++n) {
    std::istringstream words(line);
    std::string verb;
    if (!(words >> verb) || verb[0] == '#') continue;
    StatusOr<v1::ManualSession> result = Status::InvalidArgument("unknown command");
    if (verb == "fetch") {
      std::string block, robot;
      words >> block >> robot;
      result = tablet.Fetch(name, block, robot);
    } else if (verb == "place") {
      Cell c;
      if (!(words >> c.level >> c.row >> c.col)) {
        result = Status::InvalidArgument("place takes LEVEL ROW COL");
      } else {
        result = tablet.Place(name, c);
      }
    } else if (verb == "status") {
      StatusOr<v1::TeamStatus> st = tablet.Status();
      if (st.ok()) {
        printf("construction %s\n", st->construction_grid().c_str());
        // A build waiting for material says so: the person sees why nothing moves.
        if (!st->material().waiting_for().empty()) {
          printf("material %s\n", st->material().waiting_for().c_str());
        }
      }
      continue;
    } else if (verb == "end") {
      result = tablet.End(name);
    }
    if (!result.ok()) {
      // The person sees why and may try something else; nothing was recorded.
      printf("line %d: %s: refused: %s\n", n, line.c_str(), result.status().ToString().c_str());
      fflush(stdout);
      continue;
    }
    Show(*result);
    if (result->state() != v1::ManualSession::ACTIVE) return 0;
  }
  // Input ended without "end": the session stays a draft on the gateway, never submitted.
  StatusOr<v1::ManualSession> ended = tablet.End(name);
  if (ended.ok()) Show(*ended);
  return ended.ok() ? 0 : ExitCode(ended.status());
}

int Build(tablet::TabletClient& tablet, const std::string& grid, const std::string& person) {
  StatusOr<v1::Job> job = tablet.Build(
      grid,
      [](const v1::JobEvent& e) {
        if (e.has_block() && e.block().kind() == v1::BlockEvent::PLACED) {
          printf("t=%7.1fs placed %-8s at (%d,%d,%d)  construction %s\n", e.sim_time_s(),
                 e.block().action().block().c_str(), e.block().action().level(),
                 e.block().action().row(), e.block().action().col(), e.construction_grid().c_str());
        } else if (e.has_error()) {
          printf("t=%7.1fs %s\n", e.sim_time_s(), e.error().c_str());
        } else if (e.has_material()) {
          printf("t=%7.1fs %s\n", e.sim_time_s(), e.material().message().c_str());
        }
        fflush(stdout);
      },
      person);
  if (!job.ok()) {
    fprintf(stderr, "tablet: %s\n", job.status().ToString().c_str());
    return ExitCode(job.status());
  }
  printf("%s %s%s\n", job->name().c_str(), v1::Job::State_Name(job->state()).c_str(),
         job->error().empty() ? "" : (": " + job->error()).c_str());
  return job->state() == v1::Job::SUCCEEDED && job->construction_grid() == job->grid() ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"tablet: the AR tablet's client (manual and autonomous mode) on the command line"};
  app.require_subcommand(1);
  server::ChannelOptions options{.address = "127.0.0.1:50054"};
  app.add_option("--gateway", options.address, "Robot gateway address")
      ->envname("ROBOTTEAM_GATEWAY")->capture_default_str();
  app.add_option("--token", options.token, "Bearer token (an operator's)")->envname("ROBOTTEAM_TOKEN");
  app.add_option("--tls-ca", options.tls_ca_file, "CA bundle: TLS")->envname("ROBOTTEAM_TLS_CA");
  std::string grid, person;
  auto* manual = app.add_subcommand("manual", "Command the robots step by step (commands on stdin)");
  manual->add_option("--grid", grid, "The structure to build")->required();
  manual->add_option("--as", person, "Who is building (the demonstrator)")->required();
  auto* build = app.add_subcommand("build", "Send a final structure and watch the team build it");
  build->add_option("grid", grid, "The structure")->required();
  build->add_option("--as", person, "Plan as this person would");
  CLI11_PARSE(app, argc, argv);
  tablet::TabletClient tablet(options);
  return manual->parsed() ? Manual(tablet, grid, person) : Build(tablet, grid, person);
}
