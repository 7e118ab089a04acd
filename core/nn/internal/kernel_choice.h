// The convolution kernel table for the process's path (kernels.h), and an override for tests
// that compare the paths in one process. Internal to core/nn.
#pragma once

#include <optional>

#include "core/nn/internal/conv_kernels.h"
#include "core/nn/kernels.h"

namespace robotteam::nn::internal {

// The table of the process's path (or of the override), or null for the portable path.
const ConvKernelTable* ActiveConvKernels();

// Makes every later convolution run on `path` (nullopt: back to the process's), whatever the
// environment. The caller checks that the CPU has it. Not for concurrent use with
// convolutions running.
void OverrideKernelPathForTesting(std::optional<KernelPath> path);

}  // namespace robotteam::nn::internal
