// Pictures for people: a plan as a sequence of grids (like the paper's Fig. 9) and a training
// curve, written as PNG files. OpenCV stays inside pictures.cc.
//
//   Status s = WritePlanPng(structure, plan_actions, "plan.png");
//   Status t = WriteTrainingCurvePng(points, "curve.png");
//
// Errors: INVALID_ARGUMENT for an action that does not fit the structure's workspace; INTERNAL
// naming the file when it cannot be written. Safe from any thread.
#pragma once

#include <string>
#include <vector>

#include "core/status.h"
#include "core/structure.h"
#include "core/workspace.h"

namespace robotteam::pictures {

// One panel per step: the structure's cells still to build as light outlines, the placed
// blocks filled (cubes as squares, other types as circles), the step's new block outlined in
// red; levels side by side within a panel.
[[nodiscard]] Status WritePlanPng(const Structure& structure, const std::vector<Action>& plan,
                                  const std::string& path);

struct CurvePoint {
  double epoch = 0;  // x: epochs since the start, fractional across rounds
  double train_loss = 0;
  double validation_loss = 0;
  double train_top1 = 0;
  double validation_top1 = 0;
};

// Loss (left) and top-1 accuracy (right, in %) against epochs, training and validation, with
// values on both axes.
[[nodiscard]] Status WriteTrainingCurvePng(const std::vector<CurvePoint>& points,
                                           const std::string& path);

}  // namespace robotteam::pictures
