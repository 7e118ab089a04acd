#include "services/common/client.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>
#include <grpcpp/support/client_interceptor.h>

#include <array>
#include <cstdio>
#include <fstream>
#include <map>
#include <random>
#include <sstream>

namespace robotteam::server {
namespace {

using enum Retry;

// One line a method; a test enumerates every method of the proto services and checks that each
// is here exactly once, and that kIdempotencyKey is exactly the methods whose request carries a
// client_request_id.
constexpr std::array kMethodRetries = {
    MethodRetry{"robotteam.v1.DemonstrationStore/GetWorkspace", kNoSideEffects},
    MethodRetry{"robotteam.v1.DemonstrationStore/ListWorkspaces", kNoSideEffects},
    MethodRetry{"robotteam.v1.DemonstrationStore/CreateWorkspace", kSameResult},
    MethodRetry{"robotteam.v1.DemonstrationStore/CreateStructure", kSameResult},
    MethodRetry{"robotteam.v1.DemonstrationStore/GetStructure", kNoSideEffects},
    MethodRetry{"robotteam.v1.DemonstrationStore/ListStructures", kNoSideEffects},
    // A repeat after the first succeeded would answer NOT_FOUND.
    MethodRetry{"robotteam.v1.DemonstrationStore/DeleteStructure", kNever},
    MethodRetry{"robotteam.v1.DemonstrationStore/SubmitDemonstration", kIdempotencyKey},
    // Its items' ids are optional (rtctl import sends none), and gRPC keeps only 256 KiB of a
    // client stream for a retry anyway.
    MethodRetry{"robotteam.v1.DemonstrationStore/BatchSubmitDemonstrations", kNever},
    MethodRetry{"robotteam.v1.DemonstrationStore/GetDemonstration", kNoSideEffects},
    MethodRetry{"robotteam.v1.DemonstrationStore/ListDemonstrations", kNoSideEffects},
    MethodRetry{"robotteam.v1.DemonstrationStore/DeleteDemonstration", kNever},
    MethodRetry{"robotteam.v1.DemonstrationStore/StreamReplay", kNoSideEffects},
    // Every upload is a new version.
    MethodRetry{"robotteam.v1.DemonstrationStore/UploadModel", kNever},
    MethodRetry{"robotteam.v1.DemonstrationStore/GetModel", kNoSideEffects},
    MethodRetry{"robotteam.v1.DemonstrationStore/DownloadModel", kNoSideEffects},
    MethodRetry{"robotteam.v1.DemonstrationStore/ListModels", kNoSideEffects},
    // A late repeat could undo a promotion made in between.
    MethodRetry{"robotteam.v1.DemonstrationStore/PromoteModel", kNever},
    MethodRetry{"robotteam.v1.DemonstrationStore/WatchProductionModel", kNoSideEffects},
    MethodRetry{"robotteam.v1.DemonstrationStore/GetStatistics", kNoSideEffects},

    MethodRetry{"robotteam.v1.Trainer/CreateTrainingJob", kIdempotencyKey},
    MethodRetry{"robotteam.v1.Trainer/GetTrainingJob", kNoSideEffects},
    MethodRetry{"robotteam.v1.Trainer/ListTrainingJobs", kNoSideEffects},
    MethodRetry{"robotteam.v1.Trainer/StreamTrainingProgress", kNoSideEffects},
    MethodRetry{"robotteam.v1.Trainer/CancelTrainingJob", kSameResult},
    MethodRetry{"robotteam.v1.Trainer/EvaluateModel", kNoSideEffects},

    MethodRetry{"robotteam.v1.Predictor/PredictNext", kNoSideEffects},
    MethodRetry{"robotteam.v1.Predictor/BatchPredictNext", kNoSideEffects},
    MethodRetry{"robotteam.v1.Predictor/Plan", kNoSideEffects},
    MethodRetry{"robotteam.v1.Predictor/ScorePlan", kNoSideEffects},
    MethodRetry{"robotteam.v1.Predictor/GetServingModel", kNoSideEffects},

    MethodRetry{"robotteam.v1.RobotGateway/Build", kIdempotencyKey},
    MethodRetry{"robotteam.v1.RobotGateway/ExecutePlan", kIdempotencyKey},
    MethodRetry{"robotteam.v1.RobotGateway/GetJob", kNoSideEffects},
    MethodRetry{"robotteam.v1.RobotGateway/ListJobs", kNoSideEffects},
    MethodRetry{"robotteam.v1.RobotGateway/StreamJobEvents", kNoSideEffects},
    MethodRetry{"robotteam.v1.RobotGateway/CancelJob", kSameResult},
    // A repeat of a pause or resume that was applied answers FAILED_PRECONDITION.
    MethodRetry{"robotteam.v1.RobotGateway/PauseJob", kNever},
    MethodRetry{"robotteam.v1.RobotGateway/ResumeJob", kNever},
    // A late repeat of either could undo the other, sent in between by someone else.
    MethodRetry{"robotteam.v1.RobotGateway/EmergencyStop", kNever},
    MethodRetry{"robotteam.v1.RobotGateway/ClearEmergencyStop", kNever},
    MethodRetry{"robotteam.v1.RobotGateway/GetStatus", kNoSideEffects},
    MethodRetry{"robotteam.v1.RobotGateway/GetCameraFrame", kNoSideEffects},
    MethodRetry{"robotteam.v1.RobotGateway/ResetWorkspace", kNever},
    MethodRetry{"robotteam.v1.RobotGateway/Restock", kNever},
    MethodRetry{"robotteam.v1.RobotGateway/InjectFault", kNever},
    MethodRetry{"robotteam.v1.RobotGateway/StartManualSession", kNever},
    MethodRetry{"robotteam.v1.RobotGateway/SendManualCommand", kNever},
    MethodRetry{"robotteam.v1.RobotGateway/GetManualSession", kNoSideEffects},
    MethodRetry{"robotteam.v1.RobotGateway/ListManualSessions", kNoSideEffects},
    MethodRetry{"robotteam.v1.RobotGateway/EndManualSession", kNever},
    // A robot cell's commands act, and Advance moves time: none of them may be sent twice.
    MethodRetry{"robotteam.v1.RobotCell/ResetCell", kNever},
    MethodRetry{"robotteam.v1.RobotCell/CommandMobile", kNever},
    MethodRetry{"robotteam.v1.RobotCell/CommandArm", kNever},
    MethodRetry{"robotteam.v1.RobotCell/ChangeBlock", kNever},
    MethodRetry{"robotteam.v1.RobotCell/Advance", kNever},

    MethodRetry{"grpc.health.v1.Health/Check", kNoSideEffects},
    MethodRetry{"grpc.health.v1.Health/Watch", kNoSideEffects},
};

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

std::string Seconds(std::chrono::milliseconds ms) {
  char text[32];
  std::snprintf(text, sizeof text, "%.3fs", static_cast<double>(ms.count()) / 1000);
  return text;
}

std::string BuildServiceConfig() {
  std::string names;
  for (const MethodRetry& m : kMethodRetries) {
    if (m.retry == kNever) continue;
    const size_t slash = m.method.find('/');
    if (!names.empty()) names += ",";
    names += "{\"service\":\"" + std::string(m.method.substr(0, slash)) + "\",\"method\":\"" +
             std::string(m.method.substr(slash + 1)) + "\"}";
  }
  char policy[256];
  std::snprintf(policy, sizeof policy,
                "{\"maxAttempts\":%d,\"initialBackoff\":\"%s\",\"maxBackoff\":\"%s\","
                "\"backoffMultiplier\":%g,\"retryableStatusCodes\":[\"UNAVAILABLE\"]}",
                kRetryPolicy.max_attempts, Seconds(kRetryPolicy.initial_backoff).c_str(),
                Seconds(kRetryPolicy.max_backoff).c_str(), kRetryPolicy.backoff_multiplier);
  return "{\"methodConfig\":[{\"name\":[" + names + "],\"retryPolicy\":" + policy + "}]}";
}

// A fresh id for a request that carries none: 128 random bits, so two calls never share one.
std::string AutoRequestId() {
  thread_local std::mt19937_64 rng{(static_cast<uint64_t>(std::random_device{}()) << 32) ^
                                   std::random_device{}()};
  char id[64];
  std::snprintf(id, sizeof id, "rt-auto-%016llx%016llx", static_cast<unsigned long long>(rng()),
                static_cast<unsigned long long>(rng()));
  return id;
}

// Where a request carries its client_request_id: at the top, or in the message it creates
// (CreateTrainingJobRequest.job). Null fields when it has none.
struct RequestIdPath {
  const google::protobuf::FieldDescriptor* parent = nullptr;  // null: at the top
  const google::protobuf::FieldDescriptor* key = nullptr;
};

RequestIdPath FindRequestId(const google::protobuf::Descriptor* request) {
  using google::protobuf::FieldDescriptor;
  auto string_key = [](const google::protobuf::Descriptor* d) -> const FieldDescriptor* {
    const FieldDescriptor* f = d->FindFieldByName("client_request_id");
    return f != nullptr && f->type() == FieldDescriptor::TYPE_STRING && !f->is_repeated() ? f
                                                                                         : nullptr;
  };
  if (const FieldDescriptor* key = string_key(request)) return {nullptr, key};
  for (int i = 0; i < request->field_count(); ++i) {
    const FieldDescriptor* f = request->field(i);
    if (f->type() != FieldDescriptor::TYPE_MESSAGE || f->is_repeated()) continue;
    if (const FieldDescriptor* key = string_key(f->message_type())) return {f, key};
  }
  return {};
}

// Gives a kIdempotencyKey request without a client_request_id one, before gRPC keeps the
// serialized request for its retries, so that every attempt carries the same id.
class RequestIdInterceptor : public grpc::experimental::Interceptor {
 public:
  RequestIdInterceptor(const google::protobuf::Message* prototype, RequestIdPath path)
      : prototype_(prototype), path_(path) {}

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::PRE_SEND_MESSAGE)) {
      if (grpc::ByteBuffer* buffer = methods->GetSerializedSendMessage()) FillRequestId(buffer);
    }
    methods->Proceed();
  }

 private:
  void FillRequestId(grpc::ByteBuffer* buffer) const {
    grpc::Slice bytes;
    if (!buffer->DumpToSingleSlice(&bytes).ok()) return;
    std::unique_ptr<google::protobuf::Message> request(prototype_->New());
    if (!request->ParseFromArray(bytes.begin(), static_cast<int>(bytes.size()))) return;
    google::protobuf::Message* holder = request.get();
    if (path_.parent != nullptr) {
      holder = request->GetReflection()->MutableMessage(request.get(), path_.parent);
    }
    const google::protobuf::Reflection* reflection = holder->GetReflection();
    if (!reflection->GetString(*holder, path_.key).empty()) return;
    reflection->SetString(holder, path_.key, AutoRequestId());
    const std::string serialized = request->SerializeAsString();
    grpc::Slice slice(serialized);
    *buffer = grpc::ByteBuffer(&slice, 1);
  }

  const google::protobuf::Message* prototype_;
  RequestIdPath path_;
};

// The kIdempotencyKey methods linked into this program, by gRPC path ("/pkg.Service/Method"),
// with their request's prototype and where its key is; found once, for every channel.
using KeyedMethods =
    std::map<std::string, std::pair<const google::protobuf::Message*, RequestIdPath>, std::less<>>;

const KeyedMethods& FindKeyedMethods() {
  static const KeyedMethods* const methods = [] {
    auto* found = new KeyedMethods;
    const auto* pool = google::protobuf::DescriptorPool::generated_pool();
    for (const MethodRetry& m : kMethodRetries) {
      if (m.retry != kIdempotencyKey) continue;
      std::string dotted(m.method);
      dotted[dotted.find('/')] = '.';
      const google::protobuf::MethodDescriptor* method = pool->FindMethodByName(dotted);
      if (method == nullptr) continue;  // its service is not linked into this program
      const RequestIdPath path = FindRequestId(method->input_type());
      if (path.key == nullptr) continue;  // a test keeps kIdempotencyKey to keyed requests
      (*found)["/" + std::string(m.method)] = {
          google::protobuf::MessageFactory::generated_factory()->GetPrototype(
              method->input_type()),
          path};
    }
    return found;
  }();
  return *methods;
}

class RequestIdInterceptorFactory : public grpc::experimental::ClientInterceptorFactoryInterface {
 public:
  grpc::experimental::Interceptor* CreateClientInterceptor(
      grpc::experimental::ClientRpcInfo* info) override {
    const KeyedMethods& methods = FindKeyedMethods();
    auto it = methods.find(info->method());
    if (it == methods.end()) return nullptr;
    return new RequestIdInterceptor(it->second.first, it->second.second);
  }
};

}  // namespace

std::span<const MethodRetry> MethodRetries() { return kMethodRetries; }

const std::string& RetryServiceConfig() {
  static const std::string config = BuildServiceConfig();
  return config;
}

std::shared_ptr<grpc::Channel> MakeChannel(const ChannelOptions& options) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options.max_message_bytes);
  args.SetMaxSendMessageSize(options.max_message_bytes);
  // gRPC's reconnect backoff grows to 120 s by default, so a peer back after a restart could
  // stay unreachable for minutes; services on one site retry sooner (200 ms doubling to 2 s).
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 200);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 200);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 2000);
  // The retry policy is ours, whatever a resolver might offer.
  args.SetInt(GRPC_ARG_ENABLE_RETRIES, 1);
  args.SetServiceConfigJSON(RetryServiceConfig());
  args.SetInt(GRPC_ARG_SERVICE_CONFIG_DISABLE_RESOLUTION, 1);
  std::shared_ptr<grpc::ChannelCredentials> credentials;
  if (!options.tls_ca_file.empty()) {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = ReadAll(options.tls_ca_file);
    if (!options.tls_cert_file.empty()) ssl.pem_cert_chain = ReadAll(options.tls_cert_file);
    if (!options.tls_key_file.empty()) ssl.pem_private_key = ReadAll(options.tls_key_file);
    if (!options.tls_server_name.empty()) {
      args.SetSslTargetNameOverride(options.tls_server_name);
    }
    credentials = grpc::SslCredentials(ssl);
  } else {
    credentials = grpc::InsecureChannelCredentials();
  }
  std::vector<std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>> interceptors;
  interceptors.push_back(std::make_unique<RequestIdInterceptorFactory>());
  return grpc::experimental::CreateCustomChannelWithInterceptors(
      options.address, credentials, args, std::move(interceptors));
}

void PrepareContext(grpc::ClientContext* context, const ChannelOptions& options,
                    std::chrono::milliseconds timeout) {
  context->set_deadline(std::chrono::system_clock::now() + timeout);
  if (!options.token.empty()) context->AddMetadata("authorization", "Bearer " + options.token);
}

}  // namespace robotteam::server
