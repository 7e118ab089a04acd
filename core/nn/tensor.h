// NamedTensor: one parameter tensor of a model, by name, shape and values, for moving weights in
// and out of a model (artifacts, checkpoints, tests).
//
//   std::vector<nn::NamedTensor> params = model.Parameters();
//   for (const nn::NamedTensor& t : params) {
//     std::cout << t.name << " " << nn::ShapeToString(t.shape) << "\n";  // "conv0/kernel [3,3,3,2,32]"
//   }
//   Status s = other_model.SetParameters(params);
//
// Values are row-major in the order of `shape` (the last dimension varies fastest). Always float:
// that is what artifacts store, whatever precision a model computes in. A plain value type.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace robotteam::nn {

struct NamedTensor {
  std::string name;
  std::vector<int64_t> shape;
  std::vector<float> values;  // product(shape) values, row-major

  friend bool operator==(const NamedTensor&, const NamedTensor&) = default;
};

// The number of elements a shape holds: the product of its dimensions (1 for an empty shape).
int64_t ShapeElementCount(const std::vector<int64_t>& shape);

// "[3,3,3,2,32]".
std::string ShapeToString(const std::vector<int64_t>& shape);

}  // namespace robotteam::nn
