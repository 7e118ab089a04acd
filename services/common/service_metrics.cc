#include "services/common/service_metrics.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <prometheus/collectable.h>
#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <sstream>
#include <stdexcept>
#include <thread>

namespace robotteam::server {

namespace {

int listen_socket(int fd) { return ::listen(fd, 16); }

// 1 ms to 60 s: unary calls take milliseconds, replay and download streams seconds to minutes.
const prometheus::Histogram::BucketBoundaries kLatencyBuckets = {
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60};

class RpcInterceptor final : public grpc::experimental::Interceptor {
 public:
  RpcInterceptor(ServiceMetrics* metrics, std::string method)
      : metrics_(metrics), method_(std::move(method)), start_(std::chrono::steady_clock::now()) {
    metrics_->Begin(method_);
  }
  // Counted just before the status goes out, so a client that has its answer finds it counted.
  // A call that ends without sending one (cancelled, the client gone) counts as CANCELLED when
  // gRPC destroys its interceptors.
  ~RpcInterceptor() override {
    if (!ended_) End(grpc::StatusCode::CANCELLED);
  }

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (!ended_ && methods->QueryInterceptionHookPoint(
                       grpc::experimental::InterceptionHookPoints::PRE_SEND_STATUS)) {
      End(methods->GetSendStatus().error_code());
    }
    methods->Proceed();
  }

 private:
  ServiceMetrics* metrics_;
  std::string method_;
  std::chrono::steady_clock::time_point start_;
  bool ended_ = false;

  void End(grpc::StatusCode code) {
    ended_ = true;
    metrics_->End(method_, code,
                  std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count());
  }
};

class RpcInterceptorFactory final : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit RpcInterceptorFactory(ServiceMetrics* metrics) : metrics_(metrics) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override {
    return new RpcInterceptor(metrics_, info->method() != nullptr ? info->method() : "unknown");
  }

 private:
  ServiceMetrics* metrics_;
};

}  // namespace

// GET /metrics over HTTP/1.0-style connections (one request each), on one thread. Our own few
// lines rather than prometheus-cpp's civetweb exposer: civetweb formats its headers with printf,
// which crashes in a process where a library has registered printf specifiers (the gateway's).
class ServiceMetrics::Endpoint {
 public:
  Endpoint(int fd, std::function<std::string()> body) : fd_(fd), body_(std::move(body)) {
    thread_ = std::thread([this] { Loop(); });
  }
  ~Endpoint() {
    stop_ = true;
    thread_.join();
    close(fd_);
  }

 private:
  void Loop() {
    while (!stop_) {
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, 100) <= 0) continue;  // wakes every 100 ms to see stop_
      const int conn = accept(fd_, nullptr, nullptr);
      if (conn < 0) continue;
      Serve(conn);
      close(conn);
    }
  }
  void Serve(int conn) {
    timeval timeout{2, 0};  // a client that sends nothing does not hold the endpoint
    setsockopt(conn, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
    std::string request;
    char buf[1024];
    while (request.find("\r\n\r\n") == std::string::npos && request.size() < 8192) {
      const ssize_t n = read(conn, buf, sizeof buf);
      if (n <= 0) return;
      request.append(buf, static_cast<size_t>(n));
    }
    std::string status = "200 OK", content_type = "text/plain; version=0.0.4; charset=utf-8";
    std::string body;
    if (request.rfind("GET /metrics ", 0) == 0 || request.rfind("GET /metrics?", 0) == 0) {
      body = body_();
    } else {
      status = "404 Not Found";
      content_type = "text/plain";
      body = "only /metrics is served here\n";
    }
    const std::string response = "HTTP/1.1 " + status + "\r\nContent-Type: " + content_type +
                                 "\r\nContent-Length: " + std::to_string(body.size()) +
                                 "\r\nConnection: close\r\n\r\n" + body;
    for (size_t sent = 0; sent < response.size();) {
      const ssize_t n = send(conn, response.data() + sent, response.size() - sent, MSG_NOSIGNAL);
      if (n <= 0) return;
      sent += static_cast<size_t>(n);
    }
  }

  const int fd_;
  const std::function<std::string()> body_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

// The gauges read at scrape time.
class ServiceMetrics::Callbacks final : public prometheus::Collectable {
 public:
  explicit Callbacks(std::string service) : service_(std::move(service)) {}

  void Add(std::string name, std::string help, std::string label,
           std::function<std::map<std::string, double>()> read) {
    std::lock_guard<std::mutex> lock(mu_);
    entries_.push_back({std::move(name), std::move(help), std::move(label), std::move(read)});
  }

  std::vector<prometheus::MetricFamily> Collect() const override {
    std::lock_guard<std::mutex> lock(mu_);
    std::vector<prometheus::MetricFamily> out;
    for (const Entry& e : entries_) {
      prometheus::MetricFamily family;
      family.name = e.name;
      family.help = e.help;
      family.type = prometheus::MetricType::Gauge;
      for (const auto& [value, number] : e.read()) {
        prometheus::ClientMetric m;
        m.label.push_back({"service", service_});
        if (!e.label.empty()) m.label.push_back({e.label, value});
        m.gauge.value = number;
        family.metric.push_back(std::move(m));
      }
      out.push_back(std::move(family));
    }
    return out;
  }

 private:
  struct Entry {
    std::string name, help, label;
    std::function<std::map<std::string, double>()> read;
  };
  const std::string service_;
  mutable std::mutex mu_;
  std::vector<Entry> entries_;
};

ServiceMetrics::ServiceMetrics(std::string service)
    : service_(std::move(service)),
      registry_(std::make_shared<prometheus::Registry>()),
      callbacks_(std::make_shared<Callbacks>(service_)) {
  const prometheus::Labels labels = {{"service", service_}};
  requests_ = &prometheus::BuildCounter()
                   .Name("robotteam_rpc_requests_total")
                   .Help("RPCs ended, by method and status code")
                   .Labels(labels)
                   .Register(*registry_);
  durations_ = &prometheus::BuildHistogram()
                    .Name("robotteam_rpc_duration_seconds")
                    .Help("RPC latency from the request's arrival to its status, by method")
                    .Labels(labels)
                    .Register(*registry_);
  in_flight_ = &prometheus::BuildGauge()
                    .Name("robotteam_rpc_in_flight")
                    .Help("RPCs in progress (open streams included), by method")
                    .Labels(labels)
                    .Register(*registry_);
}

ServiceMetrics::~ServiceMetrics() = default;

Status ServiceMetrics::Serve(const std::string& listen) {
  const size_t colon = listen.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == listen.size() ||
      listen.find_first_not_of("0123456789", colon + 1) != std::string::npos) {
    return Status::InvalidArgument("--metrics-listen \"" + listen + "\" is not HOST:PORT");
  }
  const std::string host = listen.substr(0, colon);
  const std::string port = listen.substr(colon + 1);
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  addrinfo* found = nullptr;
  if (int rc = getaddrinfo(host.c_str(), port.c_str(), &hints, &found); rc != 0) {
    return Status::InvalidArgument("--metrics-listen " + listen + ": " + gai_strerror(rc));
  }
  const int fd = socket(found->ai_family, SOCK_STREAM | SOCK_CLOEXEC, 0);
  // No SO_REUSEADDR: a port in use must fail here, as --listen does.
  const bool bound =
      fd >= 0 && bind(fd, found->ai_addr, found->ai_addrlen) == 0 && listen_socket(fd) == 0;
  const int error = errno;
  freeaddrinfo(found);
  if (!bound) {
    if (fd >= 0) close(fd);
    return Status::Unavailable(
        "--metrics-listen " + listen + ": cannot listen on port " + port +
        (error == EADDRINUSE ? " (in use)" : " (" + std::string(std::strerror(error)) + ")"));
  }
  sockaddr_storage addr{};
  socklen_t len = sizeof addr;
  getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  port_ = ntohs(addr.ss_family == AF_INET6 ? reinterpret_cast<sockaddr_in6*>(&addr)->sin6_port
                                           : reinterpret_cast<sockaddr_in*>(&addr)->sin_port);
  endpoint_ = std::make_unique<Endpoint>(fd, [this] {
    std::vector<prometheus::MetricFamily> families = registry_->Collect();
    std::vector<prometheus::MetricFamily> gauges = callbacks_->Collect();
    families.insert(families.end(), gauges.begin(), gauges.end());
    std::ostringstream out;
    prometheus::TextSerializer().Serialize(out, families);
    return out.str();
  });
  return Status::Ok();
}

void ServiceMetrics::AddGauge(const std::string& name, const std::string& help,
                              std::function<double()> read) {
  callbacks_->Add(name, help, "", [read = std::move(read)] {
    return std::map<std::string, double>{{"", read()}};
  });
}

void ServiceMetrics::AddGauges(const std::string& name, const std::string& help,
                               const std::string& label,
                               std::function<std::map<std::string, double>()> read) {
  callbacks_->Add(name, help, label, std::move(read));
}

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
ServiceMetrics::InterceptorFactory() {
  return std::make_unique<RpcInterceptorFactory>(this);
}

void ServiceMetrics::Begin(const std::string& method) {
  in_flight_->Add({{"method", method}}).Increment();
}

void ServiceMetrics::End(const std::string& method, grpc::StatusCode code, double seconds) {
  in_flight_->Add({{"method", method}}).Decrement();
  requests_->Add({{"method", method}, {"code", GrpcCodeName(code)}}).Increment();
  durations_->Add({{"method", method}}, kLatencyBuckets).Observe(seconds);
}

std::map<std::string, double> ZeroPerValue(const google::protobuf::EnumDescriptor* values) {
  std::map<std::string, double> zero;
  for (int i = 0; i < values->value_count(); ++i) {
    if (values->value(i)->number() != 0) zero[values->value(i)->name()] = 0;
  }
  return zero;
}

std::string GrpcCodeName(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
      return "OK";
    case grpc::StatusCode::CANCELLED:
      return "CANCELLED";
    case grpc::StatusCode::UNKNOWN:
      return "UNKNOWN";
    case grpc::StatusCode::INVALID_ARGUMENT:
      return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND:
      return "NOT_FOUND";
    case grpc::StatusCode::ALREADY_EXISTS:
      return "ALREADY_EXISTS";
    case grpc::StatusCode::PERMISSION_DENIED:
      return "PERMISSION_DENIED";
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::FAILED_PRECONDITION:
      return "FAILED_PRECONDITION";
    case grpc::StatusCode::ABORTED:
      return "ABORTED";
    case grpc::StatusCode::OUT_OF_RANGE:
      return "OUT_OF_RANGE";
    case grpc::StatusCode::UNIMPLEMENTED:
      return "UNIMPLEMENTED";
    case grpc::StatusCode::INTERNAL:
      return "INTERNAL";
    case grpc::StatusCode::UNAVAILABLE:
      return "UNAVAILABLE";
    case grpc::StatusCode::DATA_LOSS:
      return "DATA_LOSS";
    case grpc::StatusCode::UNAUTHENTICATED:
      return "UNAUTHENTICATED";
    default:
      return "CODE_" + std::to_string(static_cast<int>(code));
  }
}

}  // namespace robotteam::server
