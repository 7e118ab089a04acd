// A robotteam service binary run as a child process on loopback, for tests and benchmarks that
// must kill, stop or restart a real process.
//
//   ServiceProcess store(DEMOSTORE_BINARY, {"--db", db}, dir.File("store.log"));
//   if (!store.Start()) ...                 // waits for the "serving on" line (port 0 by default)
//   store.address();                        // "127.0.0.1:41237"
//   store.Signal(SIGKILL);                  // returns the wait status
//   store.Start();                          // again, on the same port as before
//
// The child gets --listen 127.0.0.1:PORT (0 the first time, then the port it bound, so that a
// restarted service is found where its peers expect it), its stderr goes to the log file, and
// it is killed with the parent (PR_SET_PDEATHSIG) and by the destructor. The parent-death signal
// follows the thread that called Start: call it from a thread that outlives the child (the
// main thread), never from a short-lived helper thread.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace robotteam::testing {

class ServiceProcess {
 public:
  ServiceProcess(std::string binary, std::vector<std::string> args, std::string log)
      : binary_(std::move(binary)), args_(std::move(args)), log_(std::move(log)) {}
  ~ServiceProcess() { Signal(SIGKILL); }
  ServiceProcess(const ServiceProcess&) = delete;
  ServiceProcess& operator=(const ServiceProcess&) = delete;

  // Starts the binary and waits up to `timeout` for its "serving on" line. False if it did not
  // come (the process is then killed).
  bool Start(std::chrono::milliseconds timeout = std::chrono::seconds(20)) {
    if (pid_ > 0) return false;
    std::vector<std::string> argv = {binary_};
    argv.insert(argv.end(), args_.begin(), args_.end());
    argv.push_back("--listen");
    argv.push_back("127.0.0.1:" + std::to_string(port_));
    const std::streamoff log_start = LogSize();
    pid_ = fork();
    if (pid_ < 0) return false;
    if (pid_ == 0) {
      prctl(PR_SET_PDEATHSIG, SIGKILL);  // never outlive the test
      int fd = open(log_.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      if (fd >= 0) dup2(fd, STDERR_FILENO);
      std::vector<char*> c_argv;
      for (auto& a : argv) c_argv.push_back(a.data());
      c_argv.push_back(nullptr);
      execv(binary_.c_str(), c_argv.data());
      _exit(127);
    }
    const std::regex serving("serving on 127\\.0\\.0\\.1:([0-9]+)");
    const auto give_up = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < give_up) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      std::string text = Log().substr(static_cast<size_t>(log_start));
      std::smatch m;
      if (std::regex_search(text, m, serving)) {
        port_ = std::stoi(m[1].str());
        return true;
      }
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {  // it exited before serving
        pid_ = -1;
        return false;
      }
    }
    Signal(SIGKILL);
    return false;
  }

  // Sends `signal` and waits for the process to end; returns its wait status (-1 if none ran).
  int Signal(int signal) {
    if (pid_ <= 0) return -1;
    kill(pid_, signal);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    return status;
  }
  // Sends `signal` without waiting (Wait collects the end).
  void Send(int signal) const {
    if (pid_ > 0) kill(pid_, signal);
  }
  // Waits up to `timeout` for the process to end; its wait status, or -1 on timeout.
  int Wait(std::chrono::milliseconds timeout) {
    const auto give_up = std::chrono::steady_clock::now() + timeout;
    while (pid_ > 0 && std::chrono::steady_clock::now() < give_up) {
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return status;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return -1;
  }

  bool running() const { return pid_ > 0; }
  pid_t pid() const { return pid_; }
  int port() const { return port_; }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  std::string Log() const {
    std::ifstream in(log_);
    std::stringstream text;
    text << in.rdbuf();
    return text.str();
  }

 private:
  std::streamoff LogSize() const {
    std::ifstream in(log_, std::ios::ate | std::ios::binary);
    return in ? static_cast<std::streamoff>(in.tellg()) : 0;
  }

  std::string binary_;
  std::vector<std::string> args_;
  std::string log_;
  pid_t pid_ = -1;
  int port_ = 0;
};

}  // namespace robotteam::testing
