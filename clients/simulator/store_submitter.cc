#include "clients/simulator/store_submitter.h"

#include <memory>

#include "services/common/convert.h"
#include "services/common/store_client.h"

namespace robotteam::simulator {

Submitter MakeStoreSubmitter(const StoreOptions& options) {
  auto client = std::make_shared<server::StoreClient>(
      server::ChannelOptions{
          .address = options.address, .token = options.token, .tls_ca_file = options.tls_ca},
      options.timeout);
  return
      [client](const Demonstration& demo, const std::string& request_id) -> StatusOr<std::string> {
        v1::SubmitDemonstrationRequest request;
        convert::DemonstrationToProto(demo, request.mutable_demonstration());
        request.set_client_request_id(request_id);
        StatusOr<v1::Demonstration> stored = client->SubmitDemonstration(request);
        if (!stored.ok()) return stored.status();
        return stored->name();
      };
}

}  // namespace robotteam::simulator
