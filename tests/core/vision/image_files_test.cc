// PNG and JPEG files on libpng/libjpeg (core/vision/image_files.cc): real files written and read
// back, the pixels compared with OpenCV's imread (which LoadImage replaces), and bad files.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>
#include <iterator>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "core/vision/image.h"
#include "core/vision/opencv_interop.h"
#include "tests/util/temp_dir.h"

namespace robotteam::vision {
namespace {

using ::testing::HasSubstr;

// A frame with gradients, edges and seeded noise, so that both codecs have work to do.
Image TestImage(int w, int h, unsigned seed) {
  Image img(w, h);
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> noise(-20, 20);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      std::uint8_t* p = img.data() + (static_cast<std::size_t>(y) * w + x) * 3;
      const bool square = (x / 16 + y / 16) % 2 == 0;
      p[0] = static_cast<std::uint8_t>(std::clamp(x * 255 / w + noise(rng), 0, 255));
      p[1] = static_cast<std::uint8_t>(std::clamp(y * 255 / h + noise(rng), 0, 255));
      p[2] = square ? 230 : 20;
    }
  }
  return img;
}

std::string ReadFile(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

void WriteFile(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// Max absolute difference over all samples; images of different sizes are "infinitely" apart.
int MaxDiff(const Image& a, const cv::Mat& b) {
  if (b.cols != a.width() || b.rows != a.height() || b.type() != CV_8UC3) return 1 << 20;
  return static_cast<int>(cv::norm(AsMat(a), b, cv::NORM_INF));
}

TEST(VisionImageFiles, PngRoundTripIsExactAndReadsAsImreadReads) {
  robotteam::testing::TempDir dir;
  const Image img = TestImage(161, 97, 1);
  const std::string path = dir.File("frame.png");
  ASSERT_TRUE(SaveImage(img, path).ok());
  StatusOr<Image> back = LoadImage(path);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(MaxDiff(*back, AsMat(img)), 0);
  EXPECT_EQ(MaxDiff(img, cv::imread(path, cv::IMREAD_COLOR)), 0);
}

TEST(VisionImageFiles, JpegRoundTripMatchesImreadExactly) {
  robotteam::testing::TempDir dir;
  const Image img = TestImage(160, 96, 2);
  for (const std::string name : {"frame.jpg", "FRAME.JPEG"}) {
    const std::string path = dir.File(name);
    ASSERT_TRUE(SaveImage(img, path).ok()) << name;
    StatusOr<Image> back = LoadImage(path);
    ASSERT_TRUE(back.ok()) << back.status().ToString();
    // Lossy, but as close to what was written as imwrite's JPEG (quality 95) ...
    std::vector<std::uint8_t> theirs;
    ASSERT_TRUE(cv::imencode(".jpg", AsMat(img), theirs));
    const double ours_error = cv::norm(AsMat(*back), AsMat(img), cv::NORM_L1);
    const double theirs_error = cv::norm(cv::imdecode(theirs, cv::IMREAD_COLOR), AsMat(img),
                                         cv::NORM_L1);
    EXPECT_LE(ours_error, theirs_error * 1.01) << name;
    // ... and the same pixels imread decodes from the same file.
    EXPECT_EQ(MaxDiff(*back, cv::imread(path, cv::IMREAD_COLOR)), 0) << name;
  }
}

TEST(VisionImageFiles, OtherPngAndJpegKindsReadAsImreadReadsThem) {
  robotteam::testing::TempDir dir;
  const cv::Mat bgr = AsMat(TestImage(75, 50, 3)).clone();
  cv::Mat grey, bgra, wide;
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  cv::cvtColor(bgr, bgra, cv::COLOR_BGR2BGRA);
  for (int y = 0; y < bgra.rows; ++y) bgra.at<cv::Vec4b>(y, 3)[3] = 0;  // some transparency
  bgr.convertTo(wide, CV_16UC3, 257.0);
  cv::Mat wide_grey;
  grey.convertTo(wide_grey, CV_16U, 257.0);
  const std::vector<std::pair<std::string, cv::Mat>> cases = {
      {"grey.png", grey},         {"bgra.png", bgra}, {"sixteen.png", wide},
      {"grey16.png", wide_grey},  {"grey.jpg", grey}, {"compressed.png", bgr}};
  for (const auto& [name, mat] : cases) {
    const std::string path = dir.File(name);
    std::vector<int> params;
    if (name == "compressed.png") params = {cv::IMWRITE_PNG_COMPRESSION, 9};
    ASSERT_TRUE(cv::imwrite(path, mat, params)) << name;
    StatusOr<Image> got = LoadImage(path);
    ASSERT_TRUE(got.ok()) << name << ": " << got.status().ToString();
    EXPECT_EQ(MaxDiff(*got, cv::imread(path, cv::IMREAD_COLOR)), 0) << name;
  }
}

// A JPEG with an Exif block whose orientation tag (0x0112) says `orientation`.
std::string WithExifOrientation(const std::string& jpeg, int orientation, bool little_endian) {
  std::string tiff = little_endian ? std::string("II*\0\x08\0\0\0", 8)
                                   : std::string("MM\0*\0\0\0\x08", 8);
  auto u16 = [&](unsigned v) {
    return little_endian ? std::string{static_cast<char>(v & 0xFF), static_cast<char>(v >> 8)}
                         : std::string{static_cast<char>(v >> 8), static_cast<char>(v & 0xFF)};
  };
  tiff += u16(1);                                    // one entry
  tiff += u16(0x0112) + u16(3);                      // orientation, SHORT
  tiff += little_endian ? std::string("\x01\0\0\0", 4) : std::string("\0\0\0\x01", 4);  // count
  tiff += u16(static_cast<unsigned>(orientation)) + std::string(2, '\0');
  tiff += std::string(4, '\0');  // no next IFD
  const std::string payload = std::string("Exif\0\0", 6) + tiff;
  const unsigned length = static_cast<unsigned>(payload.size() + 2);
  std::string app1 = "\xFF\xE1";
  app1 += static_cast<char>(length >> 8);
  app1 += static_cast<char>(length & 0xFF);
  app1 += payload;
  return jpeg.substr(0, 2) + app1 + jpeg.substr(2);  // right after SOI
}

TEST(VisionImageFiles, JpegExifOrientationIsAppliedAsImreadDoes) {
  robotteam::testing::TempDir dir;
  const Image img = TestImage(64, 40, 4);
  StatusOr<std::string> jpeg = EncodeJpeg(img);
  ASSERT_TRUE(jpeg.ok());
  for (int orientation = 1; orientation <= 8; ++orientation) {
    for (bool little : {true, false}) {
      const std::string path = dir.File("o" + std::to_string(orientation) + (little ? "i" : "m") +
                                        ".jpg");
      WriteFile(path, WithExifOrientation(*jpeg, orientation, little));
      StatusOr<Image> got = LoadImage(path);
      ASSERT_TRUE(got.ok()) << got.status().ToString();
      EXPECT_EQ(got->width(), orientation >= 5 ? 40 : 64) << orientation;
      EXPECT_EQ(MaxDiff(*got, cv::imread(path, cv::IMREAD_COLOR)), 0)
          << "orientation " << orientation << (little ? " II" : " MM");
    }
  }
}

TEST(VisionImageFiles, EncodePngDecodesToTheSamePixels) {
  const Image img = TestImage(33, 21, 5);
  StatusOr<std::string> png = EncodePng(img);
  ASSERT_TRUE(png.ok());
  StatusOr<Image> back = DecodeImage(*png, "memory");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(MaxDiff(*back, AsMat(img)), 0);
  std::vector<std::uint8_t> bytes(png->begin(), png->end());
  EXPECT_EQ(MaxDiff(img, cv::imdecode(bytes, cv::IMREAD_COLOR)), 0);
}

TEST(VisionImageFiles, BadFilesAreRefusedNamingThePath) {
  robotteam::testing::TempDir dir;
  const Image img = TestImage(80, 60, 6);
  ASSERT_TRUE(SaveImage(img, dir.File("ok.png")).ok());
  ASSERT_TRUE(SaveImage(img, dir.File("ok.jpg")).ok());
  const std::string png = ReadFile(dir.File("ok.png"));
  const std::string jpg = ReadFile(dir.File("ok.jpg"));

  struct Case {
    std::string name, bytes, says;
  };
  std::string flipped = png;
  flipped[45] = static_cast<char>(flipped[45] ^ 0x5A);  // inside the IDAT chunk: CRC fails
  const std::vector<Case> cases = {
      {"cut.png", png.substr(0, png.size() / 2), "cannot be decoded as PNG: the file ends early"},
      {"crc.png", flipped, "cannot be decoded as PNG"},
      {"cut.jpg", jpg.substr(0, 20), "cannot be decoded as JPEG"},
      {"notes.png", "just some text, not a picture\n", "not a PNG or JPEG file"},
      {"empty.jpg", "", "not a PNG or JPEG file"}};
  for (const Case& c : cases) {
    const std::string path = dir.File(c.name);
    WriteFile(path, c.bytes);
    StatusOr<Image> got = LoadImage(path);
    ASSERT_FALSE(got.ok()) << c.name;
    EXPECT_EQ(got.status().code(), StatusCode::kInvalidArgument) << c.name;
    EXPECT_THAT(got.status().message(), HasSubstr("image '" + path + "'")) << c.name;
    EXPECT_THAT(got.status().message(), HasSubstr(c.says)) << c.name;
  }

  StatusOr<Image> missing = LoadImage(dir.File("nowhere.png"));
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(missing.status().message(), HasSubstr("nowhere.png' does not exist"));

  Status bmp = SaveImage(img, dir.File("frame.bmp"));
  EXPECT_EQ(bmp.code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(bmp.message(), HasSubstr("frame.bmp': the name must end in .png, .jpg or .jpeg"));
  Status no_dir = SaveImage(img, dir.File("no/such/dir/frame.png"));
  EXPECT_EQ(no_dir.code(), StatusCode::kInternal);
  EXPECT_THAT(no_dir.message(), HasSubstr("no/such/dir/frame.png': cannot open the file"));
  EXPECT_EQ(SaveImage(Image(), dir.File("empty.png")).code(), StatusCode::kInvalidArgument);
}

// Damaged bytes (seeded): each either decodes to an image (a damaged size field gives another
// size) or is refused naming the file, and never crashes (the decoders report errors by longjmp).
TEST(VisionImageFiles, DamagedBytesDecodeOrAreRefusedNamingTheFile) {
  const Image img = TestImage(97, 61, 7);
  StatusOr<std::string> png = EncodePng(img), jpeg = EncodeJpeg(img);
  ASSERT_TRUE(png.ok() && jpeg.ok());
  std::mt19937 rng(7);
  int refused = 0;
  for (int i = 0; i < 600; ++i) {
    std::string bytes = i % 2 ? *png : *jpeg;
    const int flips = 1 + static_cast<int>(rng() % 8);
    for (int k = 0; k < flips; ++k) bytes[rng() % bytes.size()] = static_cast<char>(rng());
    if (rng() % 4 == 0) bytes.resize(rng() % bytes.size());
    StatusOr<Image> got = DecodeImage(bytes, "damaged-" + std::to_string(i));
    if (got.ok()) {
      EXPECT_FALSE(got->empty()) << i;
    } else {
      ++refused;
      EXPECT_EQ(got.status().code(), StatusCode::kInvalidArgument) << i;
      EXPECT_THAT(got.status().message(), HasSubstr("image 'damaged-" + std::to_string(i) + "'"));
    }
  }
  EXPECT_GT(refused, 100);  // the damage is real
}

}  // namespace
}  // namespace robotteam::vision
