// Fuzzes the trainer's config validation (services/trainer/training_config.h) with a
// TrainingConfig built from the fuzzer's bytes, as CreateTrainingJob receives it. Properties:
// OptionsFromConfig and Candidates refuse with INVALID_ARGUMENT or UNIMPLEMENTED naming a
// "config" field, and agree with each other; accepted options written back as a config
// (ConfigFromOptions) are accepted again as the same options, and every real-valued option is
// finite (a NaN or infinite rate would train a network of NaNs for hours).
#include <cmath>

#include "services/trainer/training_config.h"
#include "tests/fuzz/fuzz_check.h"
#include "tests/fuzz/fuzz_proto.h"

using namespace robotteam;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fuzz::QuietProtobuf();
  v1::TrainingConfig config;
  if (!config.ParseFromArray(data, static_cast<int>(size))) return 0;
  StatusOr<training::TrainingOptions> options = trainer::OptionsFromConfig(config);
  StatusOr<trainer::CandidateSet> candidates = trainer::Candidates(config);
  if (!candidates.ok()) {
    fuzz::CheckRefusal(candidates.status());
    FUZZ_CHECK(candidates.status().message().starts_with("config"));
  } else {
    const size_t n = candidates->candidates.size();
    FUZZ_CHECK(n > 0);
    FUZZ_CHECK(candidates->is_default || n == (config.search_size() == 0 ? 1u : size_t(config.search_size())));
    FUZZ_CHECK(candidates->budget_seconds >= 0);
  }
  if (!options.ok()) {
    fuzz::CheckRefusal(options.status());
    FUZZ_CHECK(options.status().message().starts_with("config"));
    return 0;
  }
  FUZZ_CHECK(std::isfinite(options->learning_rate) && options->learning_rate > 0);
  FUZZ_CHECK(std::isfinite(options->momentum) && options->momentum >= 0 && options->momentum < 1);
  FUZZ_CHECK(std::isfinite(options->weight_decay) && options->weight_decay >= 0);
  FUZZ_CHECK(options->validation_fraction >= 0 && options->validation_fraction < 1);
  FUZZ_CHECK(options->dropout >= 0 && options->dropout < 1);
  const v1::TrainingConfig effective = trainer::ConfigFromOptions(*options);
  FUZZ_CHECK(effective.search_size() == 0);
  StatusOr<training::TrainingOptions> again = trainer::OptionsFromConfig(effective);
  FUZZ_CHECK(again.ok());
  FUZZ_CHECK(trainer::ConfigFromOptions(*again).SerializeAsString() == effective.SerializeAsString());
  return 0;
}
