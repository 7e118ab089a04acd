#include "clients/common/pictures.h"

#include <algorithm>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace robotteam::pictures {
namespace {

const cv::Scalar kWhite(255, 255, 255), kGrey(200, 200, 200), kDark(60, 60, 60),
    kRed(40, 40, 220), kBlue(200, 120, 40), kOrange(40, 140, 240);
// Colours of block types 0, 1, 2, ... (BGR).
const cv::Scalar kBlockColours[] = {{180, 130, 70}, {70, 160, 230}, {90, 180, 90},
                                    {160, 90, 160}, {80, 80, 200},  {150, 150, 60}};

Status Write(const cv::Mat& image, const std::string& path) {
  try {
    if (!cv::imwrite(path, image)) return Status::Internal("cannot write " + path);
  } catch (const cv::Exception& e) {
    return Status::Internal("cannot write " + path + ": " + e.what());
  }
  return Status::Ok();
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
  constexpr int kW = 420, kH = 300, kMargin = 45;
  cv::Mat image(kH, 2 * kW, CV_8UC3, kWhite);
  double max_epoch = 1, max_loss = 1e-9;
  for (const auto& p : points) {
    max_epoch = std::max(max_epoch, p.epoch);
    max_loss = std::max({max_loss, p.train_loss, p.validation_loss});
  }
  auto plot = [&](int panel, const std::string& title, double y_max, auto train, auto validation) {
    const cv::Point o(panel * kW + kMargin, kH - kMargin);
    const int w = kW - 2 * kMargin + 20, h = kH - 2 * kMargin;
    cv::line(image, o, o + cv::Point(w, 0), kDark);
    cv::line(image, o, o - cv::Point(0, h), kDark);
    Text(image, title, cv::Point(panel * kW + kMargin, 25), 0.55);
    Text(image, "epoch", o + cv::Point(w - 40, 30));
    char label[32];
    snprintf(label, sizeof label, "%.2f", y_max);
    Text(image, label, o - cv::Point(kMargin - 2, h - 4), 0.4);
    snprintf(label, sizeof label, "%.0f", max_epoch);
    Text(image, label, o + cv::Point(w - 10, 15), 0.4);
    auto to_px = [&](double x, double y) {
      return cv::Point(o.x + static_cast<int>(x / max_epoch * w),
                       o.y - static_cast<int>(std::clamp(y / y_max, 0.0, 1.0) * h));
    };
    for (size_t i = 1; i < points.size(); ++i) {
      cv::line(image, to_px(points[i - 1].epoch, train(points[i - 1])),
               to_px(points[i].epoch, train(points[i])), kBlue, 2, cv::LINE_AA);
      cv::line(image, to_px(points[i - 1].epoch, validation(points[i - 1])),
               to_px(points[i].epoch, validation(points[i])), kOrange, 2, cv::LINE_AA);
    }
    Text(image, "training", cv::Point(panel * kW + kW - 130, 45), 0.45, kBlue);
    Text(image, "validation", cv::Point(panel * kW + kW - 130, 62), 0.45, kOrange);
  };
  plot(0, "loss", max_loss, [](const CurvePoint& p) { return p.train_loss; },
       [](const CurvePoint& p) { return p.validation_loss; });
  plot(1, "top-1 accuracy", 1.0, [](const CurvePoint& p) { return p.train_top1; },
       [](const CurvePoint& p) { return p.validation_top1; });
  return Write(image, path);
}

}  // namespace robotteam::pictures
