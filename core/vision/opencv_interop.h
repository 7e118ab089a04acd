// cv::Mat views of vision::Image, for code that already uses OpenCV (tests, the real-camera
// capture). Including this pulls in opencv2/core.hpp; the rest of the public API does not.
#pragma once

#include <opencv2/core.hpp>

#include "core/vision/image.h"

namespace robotteam::vision {

// A CV_8UC3 header over the image's pixels (no copy; valid while `image` lives, unresized).
inline cv::Mat AsMat(Image& image) {
  return cv::Mat(image.height(), image.width(), CV_8UC3, image.data());
}
inline cv::Mat AsMat(const Image& image) {  // do not write through it
  return cv::Mat(image.height(), image.width(), CV_8UC3, const_cast<std::uint8_t*>(image.data()));
}
// Copies any 8-bit 1/3/4-channel Mat (grey and BGRA are converted to BGR).
Image FromMat(const cv::Mat& mat);

}  // namespace robotteam::vision
