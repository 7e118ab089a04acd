// An 8-bit BGR image (OpenCV's channel order), row-major and contiguous, owned by value.
//
//   StatusOr<Image> img = LoadImage("frame.png");       // PNG or JPEG
//   Image frame(1280, 720);                              // black
//   RT_RETURN_IF_ERROR(SaveImage(frame, "out.png"));
//
// The public vision API passes images as this type so that callers (the gateway, rtctl) need no
// OpenCV headers; core/vision/opencv_interop.h wraps one as a cv::Mat without copying.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/status.h"

namespace robotteam::vision {

class Image {
 public:
  Image() = default;
  Image(int width, int height) : width_(width), height_(height), pixels_(Size(width, height)) {}

  int width() const { return width_; }
  int height() const { return height_; }
  bool empty() const { return pixels_.empty(); }
  // width * 3 bytes per row, rows top to bottom, B G R per pixel.
  std::uint8_t* data() { return pixels_.data(); }
  const std::uint8_t* data() const { return pixels_.data(); }
  std::size_t size_bytes() const { return pixels_.size(); }

 private:
  static std::size_t Size(int w, int h) {
    return w > 0 && h > 0 ? static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 3 : 0;
  }
  int width_ = 0;
  int height_ = 0;
  std::vector<std::uint8_t> pixels_;
};

// Reads a PNG or JPEG file, recognised by its content, not its name, as OpenCV's imread reads it
// in colour: grey and palette images become BGR, 16-bit samples keep their high byte, alpha is
// dropped, an Exif orientation is applied. NOT_FOUND when the file does not exist,
// INVALID_ARGUMENT naming the path when it is not PNG or JPEG or cannot be decoded (truncated,
// corrupt), with the decoder's reason.
StatusOr<Image> LoadImage(const std::string& path);
// LoadImage on bytes already in memory; `name` stands for the path in error messages.
StatusOr<Image> DecodeImage(const std::string& bytes, const std::string& name);
// Writes by extension: .png (lossless) or .jpg/.jpeg (quality 95), case-insensitive; any other
// name is INVALID_ARGUMENT. INVALID_ARGUMENT / INTERNAL naming the path on failure.
Status SaveImage(const Image& image, const std::string& path);
// The image as PNG bytes (for a CameraFrame message). INVALID_ARGUMENT for an empty image.
StatusOr<std::string> EncodePng(const Image& image);
// The image as JPEG bytes, quality 95. INVALID_ARGUMENT for an empty image.
StatusOr<std::string> EncodeJpeg(const Image& image);

}  // namespace robotteam::vision
