// Prometheus metrics of one service (the metric types and text format of Debian's
// prometheus-cpp), served over HTTP at /metrics when the service runs with --metrics-listen
// HOST:PORT (off by default). The host counts every RPC; a service's main adds gauges of its own,
// read at each scrape.
//
//   ServiceHost host("demostore", options);          // options.metrics_listen = "127.0.0.1:9101"
//   host.metrics().AddGauge("robotteam_store_database_bytes", "Size of the database",
//                           [&] { return static_cast<double>(*store->DatabaseBytes()); });
//   host.Start();                                     // fails naming the port if it is taken
//
// Every metric carries the label service="<name>". The RPC metrics (labels method =
// "/robotteam.v1.DemonstrationStore/SubmitDemonstration", code = "OK", "INVALID_ARGUMENT", ...):
//   robotteam_rpc_requests_total{method,code}    counter: calls ended
//   robotteam_rpc_duration_seconds{method}      histogram: call latency, streams included
//   robotteam_rpc_in_flight{method}             gauge: calls (and open streams) in progress
//
// Thread safety: everything may be called from any thread; gauge callbacks run on the scrape's
// thread, so they must be thread-safe themselves and quick.
#pragma once

#include <google/protobuf/descriptor.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/support/server_interceptor.h>

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "core/status.h"

#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>

namespace prometheus {
class Registry;
}  // namespace prometheus

namespace robotteam::server {

class ServiceMetrics {
 public:
  explicit ServiceMetrics(std::string service);
  ~ServiceMetrics();
  ServiceMetrics(const ServiceMetrics&) = delete;
  ServiceMetrics& operator=(const ServiceMetrics&) = delete;

  // Serves /metrics on HOST:PORT (port 0 picks a free one; port() says which). UNAVAILABLE
  // "--metrics-listen 127.0.0.1:9101: cannot listen on port 9101 (in use)"; INVALID_ARGUMENT
  // for an address that is not HOST:PORT.
  Status Serve(const std::string& listen);
  // The port /metrics is served on; 0 when not serving.
  int port() const { return port_; }

  // A gauge whose value `read` gives at each scrape.
  void AddGauge(const std::string& name, const std::string& help, std::function<double()> read);
  // A gauge family with one label: `read` gives each label value's number at each scrape
  // (e.g. jobs by state: {"RUNNING": 1, "QUEUED": 3}).
  void AddGauges(const std::string& name, const std::string& help, const std::string& label,
                 std::function<std::map<std::string, double>()> read);

  // The interceptor that counts and times every RPC (ServiceHost installs it).
  std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> InterceptorFactory();

  // For the interceptor: a call starts, and ends with its code after `seconds`.
  void Begin(const std::string& method);
  void End(const std::string& method, grpc::StatusCode code, double seconds);

 private:
  class Callbacks;
  class Endpoint;

  const std::string service_;
  std::shared_ptr<prometheus::Registry> registry_;
  std::shared_ptr<Callbacks> callbacks_;
  std::unique_ptr<Endpoint> endpoint_;  // after registry_ and callbacks_: stops before they go
  prometheus::Family<prometheus::Counter>* requests_;
  prometheus::Family<prometheus::Histogram>* durations_;
  prometheus::Family<prometheus::Gauge>* in_flight_;
  int port_ = 0;
};

// "OK", "INVALID_ARGUMENT", ... as gRPC names them.
std::string GrpcCodeName(grpc::StatusCode code);

// Every value of a protobuf enum but its unspecified 0, each with a count of 0, for a gauge
// family by state to start from: then every state has a series before the first record in it
// (an alert on FAILED needs one).
//   std::map<std::string, double> by_state = ZeroPerValue(v1::Job::State_descriptor());
std::map<std::string, double> ZeroPerValue(const google::protobuf::EnumDescriptor* values);

// Calls visit(record) on every record of a paged listing, newest first, until visit returns
// false. `list(after, limit, &next)` pages as the services' List calls do: after 0 starts at the
// newest, and next 0 marks the last page.
template <typename List, typename Visit>
void ForEachListed(const List& list, const Visit& visit) {
  int64_t after = 0, next = 0;
  do {
    for (const auto& record : list(after, 1000, &next)) {
      if (!visit(record)) return;
    }
    after = next;
  } while (next != 0);
}

}  // namespace robotteam::server
