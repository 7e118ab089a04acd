#include "clients/common/pictures.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>

#include "core/vision/image.h"

namespace robotteam::pictures {
namespace {

const cv::Scalar kWhite(255, 255, 255), kGrey(200, 200, 200), kLight(235, 235, 235),
    kDark(60, 60, 60),
    kRed(40, 40, 220), kBlue(200, 120, 40), kOrange(40, 140, 240);
// Colours of block types 0, 1, 2, ... (BGR).
const cv::Scalar kBlockColours[] = {{180, 130, 70}, {70, 160, 230}, {90, 180, 90},
                                    {160, 90, 160}, {80, 80, 200},  {150, 150, 60}};

// Through vision's PNG/JPEG writer, not imgcodecs (whose libraries slow every rtctl start).
Status Write(const cv::Mat& image, const std::string& path) {
  vision::Image out(image.cols, image.rows);
  image.copyTo(cv::Mat(out.height(), out.width(), CV_8UC3, out.data()));
  return vision::SaveImage(out, path);
}

void Text(cv::Mat& m, const std::string& s, cv::Point at, double scale = 0.45,
          cv::Scalar colour = kDark) {
  cv::putText(m, s, at, cv::FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv::LINE_AA);
}

}  // namespace

Status WritePlanPng(const Structure& structure, const std::vector<Action>& plan,
                    const std::string& path) {
  const WorkspaceSpec& spec = structure.spec();
  for (size_t i = 0; i < plan.size(); ++i) {
    if (!spec.Contains(plan[i].cell) || !spec.IsValidBlock(plan[i].block)) {
      return Status::InvalidArgument("plan step " + std::to_string(i + 1) +
                                     ": outside the workspace");
    }
  }
  constexpr int kCell = 18, kGap = 10, kPad = 8, kTitle = 18, kColumns = 5;
  const int level_w = spec.cols() * kCell, level_h = spec.rows() * kCell;
  const int panel_w = spec.levels() * level_w + (spec.levels() - 1) * kGap + 2 * kPad;
  const int panel_h = level_h + kTitle + 2 * kPad;
  const int panels = static_cast<int>(plan.size()) + 1;  // the target first
  const int rows = (panels + kColumns - 1) / kColumns;
  cv::Mat image(rows * panel_h, std::min(panels, kColumns) * panel_w, CV_8UC3, kWhite);
  Structure built(spec);
  for (int p = 0; p < panels; ++p) {
    const cv::Point origin((p % kColumns) * panel_w + kPad, (p / kColumns) * panel_h + kPad);
    const bool target_panel = p == 0;
    if (!target_panel) built.Set(plan[p - 1].cell, plan[p - 1].block);
    Text(image, target_panel ? "target" : "step " + std::to_string(p), origin + cv::Point(0, 12));
    for (int level = 0; level < spec.levels(); ++level) {
      const cv::Point level_origin = origin + cv::Point(level * (level_w + kGap), kTitle);
      for (int row = 0; row < spec.rows(); ++row) {
        for (int col = 0; col < spec.cols(); ++col) {
          const Cell c{level, row, col};
          const cv::Rect r(level_origin + cv::Point(col * kCell, row * kCell),
                           cv::Size(kCell, kCell));
          cv::rectangle(image, r, kGrey, 1);
          std::optional<int> want = structure.BlockAt(c);
          std::optional<int> have = target_panel ? want : built.BlockAt(c);
          const cv::Point centre(r.x + kCell / 2, r.y + kCell / 2);
          if (have) {
            const cv::Scalar colour = kBlockColours[*have % 6];
            if (*have == 0) {
              cv::rectangle(image, cv::Rect(r.x + 2, r.y + 2, kCell - 4, kCell - 4), colour,
                            cv::FILLED);
            } else {
              cv::circle(image, centre, kCell / 2 - 2, colour, cv::FILLED, cv::LINE_AA);
            }
          } else if (want) {
            cv::rectangle(image, cv::Rect(r.x + 4, r.y + 4, kCell - 8, kCell - 8), kGrey, 1);
          }
          if (!target_panel && plan[p - 1].cell == c) cv::rectangle(image, r, kRed, 2);
        }
      }
    }
  }
  return Write(image, path);
}

Status WriteTrainingCurvePng(const std::vector<CurvePoint>& points, const std::string& path) {
  // Each panel: title and legend above the plot (never over the curves), values on both axes
  // with light grid lines, so a reader can read a figure off the picture.
  constexpr int kW = 420, kH = 320, kLeft = 55, kRight = 20, kTop = 75, kBottom = 45;
  constexpr int kYTicks = 4;
  cv::Mat image(kH, 2 * kW, CV_8UC3, kWhite);
  double max_epoch = 1, max_loss = 1e-9;
  for (const auto& p : points) {
    max_epoch = std::max(max_epoch, p.epoch);
    max_loss = std::max({max_loss, p.train_loss, p.validation_loss});
  }
  const double epoch_step = std::max(1.0, std::ceil(max_epoch / 6));
  // The loss axis ends at four round steps, so that its ticks read as round numbers.
  double loss_step = 0.01;
  for (double step : {0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 25.0}) {
    loss_step = step;
    if (step * kYTicks >= max_loss) break;
  }
  const double loss_axis = loss_step * kYTicks;
  auto plot = [&](int panel, const std::string& title, double y_max, bool percent, auto train,
                  auto validation) {
    const cv::Point o(panel * kW + kLeft, kH - kBottom);
    const int w = kW - kLeft - kRight, h = kH - kTop - kBottom;
    auto to_px = [&](double x, double y) {
      return cv::Point(o.x + static_cast<int>(x / max_epoch * w),
                       o.y - static_cast<int>(std::clamp(y / y_max, 0.0, 1.0) * h));
    };
    char label[32];
    for (int t = 0; t <= kYTicks; ++t) {
      const double y = y_max * t / kYTicks;
      const cv::Point at = to_px(0, y);
      if (t > 0) cv::line(image, at, at + cv::Point(w, 0), kLight);
      if (percent) {
        snprintf(label, sizeof label, "%.0f%%", 100 * y);
      } else {
        snprintf(label, sizeof label, "%.2f", y);
      }
      Text(image, label, at + cv::Point(-kLeft + 6, 4), 0.4);
    }
    for (double e = 0; e <= max_epoch + 1e-9; e += epoch_step) {
      const cv::Point at = to_px(e, 0);
      cv::line(image, at, at + cv::Point(0, 4), kDark);
      snprintf(label, sizeof label, "%.0f", e);
      Text(image, label, at + cv::Point(-4, 17), 0.4);
    }
    cv::line(image, o, o + cv::Point(w, 0), kDark);
    cv::line(image, o, o - cv::Point(0, h), kDark);
    Text(image, title, cv::Point(panel * kW + kLeft, 25), 0.55);
    Text(image, "epoch", o + cv::Point(w / 2 - 20, 36));
    cv::line(image, cv::Point(panel * kW + kLeft, 45), cv::Point(panel * kW + kLeft + 20, 45),
             kBlue, 2, cv::LINE_AA);
    Text(image, "training", cv::Point(panel * kW + kLeft + 26, 50), 0.45, kBlue);
    cv::line(image, cv::Point(panel * kW + kLeft + 110, 45),
             cv::Point(panel * kW + kLeft + 130, 45), kOrange, 2, cv::LINE_AA);
    Text(image, "validation", cv::Point(panel * kW + kLeft + 136, 50), 0.45, kOrange);
    for (size_t i = 1; i < points.size(); ++i) {
      cv::line(image, to_px(points[i - 1].epoch, train(points[i - 1])),
               to_px(points[i].epoch, train(points[i])), kBlue, 2, cv::LINE_AA);
      cv::line(image, to_px(points[i - 1].epoch, validation(points[i - 1])),
               to_px(points[i].epoch, validation(points[i])), kOrange, 2, cv::LINE_AA);
    }
    // A dot per epoch, so that a run of one or two epochs still shows its figures.
    for (const CurvePoint& p : points) {
      cv::circle(image, to_px(p.epoch, train(p)), 3, kBlue, cv::FILLED, cv::LINE_AA);
      cv::circle(image, to_px(p.epoch, validation(p)), 3, kOrange, cv::FILLED, cv::LINE_AA);
    }
  };
  plot(0, "loss", std::max(loss_axis, max_loss), false, [](const CurvePoint& p) { return p.train_loss; },
       [](const CurvePoint& p) { return p.validation_loss; });
  plot(1, "top-1 accuracy", 1.0, true, [](const CurvePoint& p) { return p.train_top1; },
       [](const CurvePoint& p) { return p.validation_top1; });
  return Write(image, path);
}

}  // namespace robotteam::pictures
