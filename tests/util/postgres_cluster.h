// A throwaway PostgreSQL cluster for tests (tests/storage/postgres_cluster.sh), and a fresh
// database in it per test.
//
//   std::string skip;
//   PostgresCluster* cluster = PostgresCluster::Shared(&skip);
//   if (cluster == nullptr) GTEST_SKIP() << skip;     // "no PostgreSQL server installed (...)"
//   std::string uri = cluster->CreateDatabase();        // postgresql://postgres@/rt_123_1?host=...
//   ...
//   cluster->DropDatabase(uri);
//
// Shared() is the one cluster of the process: CTest's fixture cluster when
// ROBOTTEAM_TEST_POSTGRES_URI_FILE names its file (one server for the whole run), otherwise one
// started on first use and stopped when the process exits. Start() gives a private one (a test
// that stops and restarts its server). The script's path comes from the build
// (ROBOTTEAM_POSTGRES_CLUSTER_SCRIPT). Header-only; links libpq.
#pragma once

#include <libpq-fe.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>

#include "tests/util/temp_dir.h"

#ifndef ROBOTTEAM_POSTGRES_CLUSTER_SCRIPT
#error \
    "define ROBOTTEAM_POSTGRES_CLUSTER_SCRIPT (tests/storage/postgres_cluster.sh) for this target"
#endif

namespace robotteam::testing {

class PostgresCluster {
 public:
  // A new cluster of this process's own (stopped by the destructor); nullptr with *error set
  // when it cannot start (e.g. "no PostgreSQL server installed (...)").
  static std::unique_ptr<PostgresCluster> Start(std::string* error) {
    auto dir = std::make_shared<TempDir>();
    const std::string uri_file = dir->File("uri");
    const std::string log = dir->File("start.log");
    const int rc = Script("start", uri_file, log);
    if (rc != 0) {
      *error = Trim(ReadAll(log));
      if (error->rfind("postgres_cluster: ", 0) == 0) *error = error->substr(18);
      if (error->empty())
        *error = "postgres_cluster.sh start failed (exit " + std::to_string(rc) + ")";
      return nullptr;
    }
    auto cluster = std::unique_ptr<PostgresCluster>(new PostgresCluster(Trim(ReadAll(uri_file))));
    cluster->uri_file_ = uri_file;
    cluster->owned_dir_ = std::move(dir);
    return cluster;
  }

  // The process's shared cluster; nullptr with *skip_reason set when there is none.
  static PostgresCluster* Shared(std::string* skip_reason) {
    static std::once_flag once;
    static std::unique_ptr<PostgresCluster> shared;
    static std::string reason;
    std::call_once(once, [] {
      if (const char* file = std::getenv("ROBOTTEAM_TEST_POSTGRES_URI_FILE")) {
        const std::string text = Trim(ReadAll(file));
        if (text.rfind("skip: ", 0) == 0) {
          reason = text.substr(6);
        } else if (text.empty()) {
          reason = std::string("the CTest fixture's cluster did not start (") + file + " is empty)";
        } else {
          shared = std::unique_ptr<PostgresCluster>(new PostgresCluster(text));
        }
        return;
      }
      shared = Start(&reason);
    });
    if (shared == nullptr) *skip_reason = reason;
    return shared.get();
  }

  ~PostgresCluster() {
    if (owned_dir_ != nullptr) Script("stop", uri_file_, "/dev/null");
  }
  PostgresCluster(const PostgresCluster&) = delete;
  PostgresCluster& operator=(const PostgresCluster&) = delete;

  // The URI of the cluster's "postgres" database.
  const std::string& uri() const { return uri_; }

  // A new empty database, named after the process and a counter; its URI.
  std::string CreateDatabase() {
    static std::atomic<int> counter{0};
    const std::string name =
        "rt_" + std::to_string(getpid()) + "_" + std::to_string(counter.fetch_add(1) + 1);
    Exec(uri_, "CREATE DATABASE " + name);
    return DatabaseUri(name);
  }
  void DropDatabase(const std::string& database_uri) {
    const size_t at = database_uri.find("@/") + 2;
    const std::string name = database_uri.substr(at, database_uri.find('?') - at);
    Exec(uri_, "DROP DATABASE IF EXISTS " + name + " WITH (FORCE)");
  }

  // The server stops (keeping its data), as in an outage, and starts again. Private clusters
  // only: the shared one serves other tests.
  bool Halt() { return owned_dir_ != nullptr && Script("halt", uri_file_, "/dev/null") == 0; }
  bool Resume() { return owned_dir_ != nullptr && Script("resume", uri_file_, "/dev/null") == 0; }

  // Runs SQL (without results) as the superuser on `database_uri`; "" on success, else the error.
  static std::string Exec(const std::string& database_uri, const std::string& sql) {
    PGconn* conn = PQconnectdb(database_uri.c_str());
    std::string error;
    if (PQstatus(conn) != CONNECTION_OK) {
      error = PQerrorMessage(conn);
    } else {
      PGresult* res = PQexec(conn, sql.c_str());
      const ExecStatusType st = PQresultStatus(res);
      if (st != PGRES_COMMAND_OK && st != PGRES_TUPLES_OK) error = PQresultErrorMessage(res);
      PQclear(res);
    }
    PQfinish(conn);
    return error;
  }

 private:
  explicit PostgresCluster(std::string uri) : uri_(std::move(uri)) {}

  std::string DatabaseUri(const std::string& name) const {
    std::string out = uri_;
    const size_t at = out.find("@/") + 2;
    out.replace(at, out.find('?') - at, name);
    return out;
  }

  static int Script(const std::string& command, const std::string& uri_file,
                    const std::string& log) {
    const std::string line = std::string("sh '") + ROBOTTEAM_POSTGRES_CLUSTER_SCRIPT + "' " +
                             command + " '" + uri_file + "' >'" + log + "' 2>&1";
    const int rc = std::system(line.c_str());
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : 1;
  }
  static std::string ReadAll(const std::string& path) {
    std::ifstream in(path);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }
  static std::string Trim(std::string s) {
    while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
    return s;
  }

  std::string uri_;
  std::string uri_file_;
  std::shared_ptr<TempDir> owned_dir_;  // set for a cluster this process started
};

}  // namespace robotteam::testing
