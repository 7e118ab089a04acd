// The Predictor gRPC service: next actions, whole plans and plan scores from the model the
// ModelSource serves (or a version a request pins). The planning itself is core/planning's.
//
//   ModelSource models(store, options);
//   PredictorService service(models, host.authorizer());
//   host.AddService(&service, v1::Predictor::service_full_name());
//
// PredictNext, the call a client makes per step and the one that has to keep up with many
// clients, is served on gRPC's callback API: it is answered on gRPC's own event threads (one
// network pass, tens of microseconds, never waiting on anything), not handed to the synchronous
// server's workers, which that server starts and retires as the load changes and which could
// not keep up at 5,000 calls a second (docs/benchmarks.md, "Predictor"). The other methods,
// which can plan for a long time, stay synchronous.
//
// Thread safety: gRPC calls the handlers from many threads at once; each takes its own
// snapshot of the model it runs on.
#pragma once

#include "robotteam/v1/predictor.grpc.pb.h"
#include "services/common/server.h"
#include "services/predictor/model_source.h"

namespace robotteam::predictor {

struct PredictorLimits {
  int max_batch = 1024;
  int max_beam_width = 64;
};

class PredictorService final
    : public v1::Predictor::WithCallbackMethod_PredictNext<v1::Predictor::Service> {
 public:
  PredictorService(ModelSource& models, const server::Authorizer& auth,
                   PredictorLimits limits = {});

  grpc::ServerUnaryReactor* PredictNext(grpc::CallbackServerContext*,
                                        const v1::PredictNextRequest*,
                                        v1::PredictNextResponse*) override;
  // PredictNext's answer, for callers in this process (the benchmark) as for gRPC's.
  grpc::Status AnswerPredictNext(const grpc::ServerContextBase& context,
                                 const v1::PredictNextRequest& request,
                                 v1::PredictNextResponse* response);
  grpc::Status BatchPredictNext(grpc::ServerContext*, const v1::BatchPredictNextRequest*,
                                v1::BatchPredictNextResponse*) override;
  grpc::Status Plan(grpc::ServerContext*, const v1::PlanRequest*, v1::PlanResponse*) override;
  grpc::Status ScorePlan(grpc::ServerContext*, const v1::ScorePlanRequest*,
                         v1::ScorePlanResponse*) override;
  grpc::Status GetServingModel(grpc::ServerContext*, const v1::GetServingModelRequest*,
                               v1::ServingModel*) override;

 private:
  // Answers requests[i] into responses[i], running each model's states as one batch. Errors
  // name the request's index when there is more than one.
  Status Predict(const std::vector<const v1::PredictNextRequest*>& requests,
                 std::vector<v1::PredictNextResponse*>& responses);

  ModelSource& models_;
  const server::Authorizer& auth_;
  const PredictorLimits limits_;
};

}  // namespace robotteam::predictor
