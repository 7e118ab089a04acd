#include "tests/services/grpc_test_util.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/dynamic_message.h>
#include <grpcpp/support/sync_stream.h>
#include <stdlib.h>

#include <filesystem>
#include <fstream>
#include <stdexcept>

namespace robotteam::testing {
namespace {

namespace pb = google::protobuf;

// The reflection protocol's messages, from the descriptors the reflection library registers.
struct ReflectionTypes {
  const pb::Descriptor* request;
  const pb::Descriptor* response;
  pb::DynamicMessageFactory factory;
  ReflectionTypes()
      : request(pb::DescriptorPool::generated_pool()->FindMessageTypeByName(
            "grpc.reflection.v1alpha.ServerReflectionRequest")),
        response(pb::DescriptorPool::generated_pool()->FindMessageTypeByName(
            "grpc.reflection.v1alpha.ServerReflectionResponse")) {
    if (request == nullptr || response == nullptr) {
      throw std::runtime_error("reflection descriptors are not linked in");
    }
  }
};

// One request/response exchange on the bidirectional reflection stream.
std::unique_ptr<pb::Message> Exchange(const std::shared_ptr<grpc::Channel>& channel,
                                      ReflectionTypes& types, const std::string& field,
                                      const std::string& value, std::string* error) {
  std::unique_ptr<pb::Message> request(types.factory.GetPrototype(types.request)->New());
  request->GetReflection()->SetString(request.get(), types.request->FindFieldByName(field),
                                      value);
  std::string bytes;
  request->SerializeToString(&bytes);

  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  grpc::internal::RpcMethod method(
      "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo",
      grpc::internal::RpcMethod::BIDI_STREAMING);
  std::unique_ptr<grpc::ClientReaderWriter<grpc::ByteBuffer, grpc::ByteBuffer>> stream(
      grpc::internal::ClientReaderWriterFactory<grpc::ByteBuffer, grpc::ByteBuffer>::Create(
          channel.get(), method, &context));
  grpc::Slice slice(bytes);
  grpc::ByteBuffer out(&slice, 1);
  stream->Write(out);
  stream->WritesDone();
  grpc::ByteBuffer in;
  if (!stream->Read(&in)) {
    *error = "no reflection response: " + stream->Finish().error_message();
    return nullptr;
  }
  stream->Finish().ok();
  std::vector<grpc::Slice> slices;
  in.Dump(&slices).ok();
  std::string received;
  for (const auto& s : slices) received.append(reinterpret_cast<const char*>(s.begin()), s.size());
  std::unique_ptr<pb::Message> response(types.factory.GetPrototype(types.response)->New());
  if (!response->ParseFromString(received)) {
    *error = "unparsable reflection response";
    return nullptr;
  }
  return response;
}

}  // namespace

void WriteFile(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary | std::ios::trunc) << text;
}

std::vector<std::string> ReflectionListServices(const std::shared_ptr<grpc::Channel>& channel) {
  ReflectionTypes types;
  std::string error;
  auto response = Exchange(channel, types, "list_services", "*", &error);
  if (!response) return {"error: " + error};
  const pb::Reflection* r = response->GetReflection();
  const pb::FieldDescriptor* list_field = types.response->FindFieldByName("list_services_response");
  if (!r->HasField(*response, list_field)) return {"error: no list_services_response"};
  const pb::Message& list = r->GetMessage(*response, list_field);
  const pb::FieldDescriptor* service_field = list.GetDescriptor()->FindFieldByName("service");
  std::vector<std::string> names;
  for (int i = 0; i < list.GetReflection()->FieldSize(list, service_field); ++i) {
    const pb::Message& service = list.GetReflection()->GetRepeatedMessage(list, service_field, i);
    names.push_back(service.GetReflection()->GetString(
        service, service.GetDescriptor()->FindFieldByName("name")));
  }
  return names;
}

std::string ReflectionDescribeSymbol(const std::shared_ptr<grpc::Channel>& channel,
                                     const std::string& symbol) {
  ReflectionTypes types;
  std::string error;
  auto response = Exchange(channel, types, "file_containing_symbol", symbol, &error);
  if (!response) return error;
  const pb::Reflection* r = response->GetReflection();
  const pb::FieldDescriptor* err = types.response->FindFieldByName("error_response");
  if (r->HasField(*response, err)) {
    const pb::Message& e = r->GetMessage(*response, err);
    return e.GetReflection()->GetString(e, e.GetDescriptor()->FindFieldByName("error_message"));
  }
  if (!r->HasField(*response, types.response->FindFieldByName("file_descriptor_response"))) {
    return "no file_descriptor_response";
  }
  return "";
}

}  // namespace robotteam::testing
