// PNG and JPEG files on libpng and libjpeg-turbo directly. OpenCV's imgcodecs would do the same,
// but on Debian it links ~120 further shared libraries (gdal, gdcm, poppler, codecs), whose
// loading and relocation cost every rtctl command about 0.12 s of start-up.
//
// Decoding follows imread(IMREAD_COLOR): 16-bit samples keep their high byte, alpha is dropped
// (not composited), grey and palette images become BGR, and a JPEG's (or PNG's) Exif orientation
// is applied. The tests compare the pixels with imread's.
//
// Both libraries report errors by longjmp. The functions that call them under setjmp hold only
// trivially destructible locals, so that a jump skips no destructor.
#include <png.h>
// jpeglib.h needs FILE and size_t declared first.
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <jpeglib.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "core/vision/image.h"

namespace robotteam::vision {
namespace {

// Generous: a 100-megapixel frame. A corrupt header claiming more is refused, not allocated.
constexpr std::uint64_t kMaxPixels = 100'000'000;

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

// ---- Exif orientation ----------------------------------------------------------------------

// The orientation tag (0x0112) of a TIFF-structured Exif block, 1 when absent or unreadable.
int ExifOrientation(const std::uint8_t* tiff, std::size_t n) {
  if (n < 8) return 1;
  const bool little = tiff[0] == 'I' && tiff[1] == 'I';
  if (!little && !(tiff[0] == 'M' && tiff[1] == 'M')) return 1;
  auto u16 = [&](std::size_t at) -> unsigned {
    return little ? tiff[at] | (tiff[at + 1] << 8) : (tiff[at] << 8) | tiff[at + 1];
  };
  auto u32 = [&](std::size_t at) -> std::uint64_t {
    return little ? (std::uint64_t{u16(at + 2)} << 16) | u16(at)
                  : (std::uint64_t{u16(at)} << 16) | u16(at + 2);
  };
  const std::uint64_t ifd = u32(4);
  if (ifd + 2 > n) return 1;
  const unsigned entries = u16(ifd);
  for (unsigned i = 0; i < entries; ++i) {
    const std::uint64_t e = ifd + 2 + 12ull * i;
    if (e + 12 > n) return 1;
    if (u16(e) == 0x0112) {
      const unsigned v = u16(e + 8);  // SHORT, left-justified in the value field
      return v >= 1 && v <= 8 ? static_cast<int>(v) : 1;
    }
  }
  return 1;
}

// Turns the stored pixels upright for Exif orientation 2..8 (as imread does).
Image ApplyOrientation(Image in, int orientation) {
  if (orientation <= 1 || orientation > 8) return in;
  const int w = in.width(), h = in.height();
  const bool transpose = orientation >= 5;
  Image out(transpose ? h : w, transpose ? w : h);
  const int ow = out.width(), oh = out.height();
  for (int y = 0; y < oh; ++y) {
    for (int x = 0; x < ow; ++x) {
      int sx = 0, sy = 0;  // the stored pixel shown at (x, y)
      switch (orientation) {
        case 2: sx = w - 1 - x; sy = y; break;           // mirrored
        case 3: sx = w - 1 - x; sy = h - 1 - y; break;   // 180
        case 4: sx = x; sy = h - 1 - y; break;           // mirrored vertically
        case 5: sx = y; sy = x; break;                   // transposed
        case 6: sx = y; sy = h - 1 - x; break;           // 90 clockwise
        case 7: sx = w - 1 - y; sy = h - 1 - x; break;   // transverse
        case 8: sx = w - 1 - y; sy = x; break;           // 90 anticlockwise
      }
      const std::uint8_t* s = in.data() + (static_cast<std::size_t>(sy) * w + sx) * 3;
      std::uint8_t* d = out.data() + (static_cast<std::size_t>(y) * ow + x) * 3;
      d[0] = s[0];
      d[1] = s[1];
      d[2] = s[2];
    }
  }
  return out;
}

// ---- PNG -----------------------------------------------------------------------------------

// Everything the decoder changes after setjmp lives here, in the caller's frame: a longjmp
// leaves the jumping function's own locals indeterminate.
struct PngReadState {
  const std::uint8_t* data = nullptr;
  std::size_t size = 0;
  std::size_t at = 0;
  std::vector<png_bytep> rows;
  char error[200] = {};
};

void PngRead(png_structp png, png_bytep out, png_size_t n) {
  auto* s = static_cast<PngReadState*>(png_get_io_ptr(png));
  if (s->size - s->at < n) png_error(png, "the file ends early");
  std::memcpy(out, s->data + s->at, n);
  s->at += n;
}

void PngError(png_structp png, png_const_charp message) {
  auto* s = static_cast<PngReadState*>(png_get_error_ptr(png));
  std::snprintf(s->error, sizeof s->error, "%s", message);
  png_longjmp(png, 1);
}
void PngWarning(png_structp, png_const_charp) {}

// Fills *image (already empty) or returns false with state->error set.
bool DecodePngInto(PngReadState* state, Image* image, int* orientation) {
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, state, PngError, PngWarning);
  if (png == nullptr) {
    std::snprintf(state->error, sizeof state->error, "out of memory");
    return false;
  }
  png_infop info = png_create_info_struct(png);
  if (info == nullptr || setjmp(png_jmpbuf(png))) {
    png_destroy_read_struct(&png, &info, nullptr);
    return false;
  }
  png_set_read_fn(png, state, PngRead);
  png_read_info(png, info);
  const png_uint_32 w = png_get_image_width(png, info), h = png_get_image_height(png, info);
  if (static_cast<std::uint64_t>(w) * h > kMaxPixels) png_error(png, "image too large");
  const int colour = png_get_color_type(png, info), depth = png_get_bit_depth(png, info);
  if (depth == 16) png_set_strip_16(png);
  if (colour == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
  if ((colour & PNG_COLOR_MASK_COLOR) == 0 && depth < 8) png_set_expand_gray_1_2_4_to_8(png);
  if ((colour & PNG_COLOR_MASK_COLOR) == 0) png_set_gray_to_rgb(png);
  png_set_strip_alpha(png);  // also drops the alpha a palette's tRNS would add
  png_set_bgr(png);
  png_set_interlace_handling(png);
  png_read_update_info(png, info);
  if (png_get_rowbytes(png, info) != static_cast<png_size_t>(w) * 3) {
    png_error(png, "unexpected pixel layout");
  }
  *image = Image(static_cast<int>(w), static_cast<int>(h));
  state->rows.resize(h);
  for (png_uint_32 y = 0; y < h; ++y) {
    state->rows[y] = image->data() + static_cast<std::size_t>(y) * w * 3;
  }
  png_read_image(png, state->rows.data());
  png_read_end(png, info);
  png_uint_32 exif_size = 0;
  png_bytep exif = nullptr;
  if (png_get_eXIf_1(png, info, &exif_size, &exif) != 0 && exif != nullptr) {
    *orientation = ExifOrientation(exif, exif_size);
  }
  png_destroy_read_struct(&png, &info, nullptr);
  return true;
}

struct PngWriteState {
  std::string* out;
  char error[200];
};

void PngWrite(png_structp png, png_bytep data, png_size_t n) {
  auto* s = static_cast<PngWriteState*>(png_get_io_ptr(png));
  s->out->append(reinterpret_cast<const char*>(data), n);
}
void PngFlush(png_structp) {}
void PngWriteError(png_structp png, png_const_charp message) {
  auto* s = static_cast<PngWriteState*>(png_get_error_ptr(png));
  std::snprintf(s->error, sizeof s->error, "%s", message);
  png_longjmp(png, 1);
}

bool EncodePngInto(const Image& image, PngWriteState* state) {
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, state, PngWriteError, PngWarning);
  if (png == nullptr) {
    std::snprintf(state->error, sizeof state->error, "out of memory");
    return false;
  }
  png_infop info = png_create_info_struct(png);
  if (info == nullptr || setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return false;
  }
  png_set_write_fn(png, state, PngWrite, PngFlush);
  // imwrite's default: fast zlib (level 1, RLE) and the SUB filter; camera frames are encoded
  // per request, where speed matters more than the last bytes.
  png_set_compression_level(png, 1);
  png_set_compression_strategy(png, 3 /* Z_RLE */);
  png_set_filter(png, PNG_FILTER_TYPE_BASE, PNG_FILTER_SUB);
  png_set_IHDR(png, info, static_cast<png_uint_32>(image.width()),
               static_cast<png_uint_32>(image.height()), 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  png_set_bgr(png);
  const std::size_t stride = static_cast<std::size_t>(image.width()) * 3;
  for (int y = 0; y < image.height(); ++y) {
    png_write_row(png, const_cast<png_bytep>(image.data() + y * stride));
  }
  png_write_end(png, info);
  png_destroy_write_struct(&png, &info);
  return true;
}

// ---- JPEG ----------------------------------------------------------------------------------

// As for PNG: what changes after setjmp is the caller's.
struct JpegError {
  jpeg_error_mgr mgr;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX] = {};
  std::vector<std::uint8_t> cmyk_row;
  unsigned char* buffer = nullptr;  // jpeg_mem_dest's output
  unsigned long buffer_size = 0;
};

void JpegErrorExit(j_common_ptr cinfo) {
  auto* e = reinterpret_cast<JpegError*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, e->message);
  std::longjmp(e->jump, 1);
}
void JpegSilence(j_common_ptr) {}

bool DecodeJpegInto(const std::uint8_t* data, std::size_t size, Image* image, int* orientation,
                    JpegError& err, jpeg_decompress_struct& cinfo) {
  cinfo.err = jpeg_std_error(&err.mgr);
  err.mgr.error_exit = JpegErrorExit;
  err.mgr.output_message = JpegSilence;
  if (setjmp(err.jump)) {
    jpeg_destroy_decompress(&cinfo);
    return false;
  }
  jpeg_create_decompress(&cinfo);
  jpeg_mem_src(&cinfo, data, static_cast<unsigned long>(size));
  jpeg_save_markers(&cinfo, JPEG_APP0 + 1, 0xFFFF);
  jpeg_read_header(&cinfo, TRUE);
  if (static_cast<std::uint64_t>(cinfo.image_width) * cinfo.image_height > kMaxPixels) {
    std::snprintf(err.message, sizeof err.message, "image too large");
    std::longjmp(err.jump, 1);
  }
  for (jpeg_saved_marker_ptr m = cinfo.marker_list; m != nullptr; m = m->next) {
    if (m->marker == JPEG_APP0 + 1 && m->data_length > 6 &&
        std::memcmp(m->data, "Exif\0\0", 6) == 0) {
      *orientation = ExifOrientation(m->data + 6, m->data_length - 6);
    }
  }
  const bool cmyk = cinfo.jpeg_color_space == JCS_CMYK || cinfo.jpeg_color_space == JCS_YCCK;
  cinfo.out_color_space = cmyk ? JCS_CMYK : JCS_EXT_BGR;
  jpeg_start_decompress(&cinfo);
  const int w = static_cast<int>(cinfo.output_width), h = static_cast<int>(cinfo.output_height);
  *image = Image(w, h);
  if (cmyk) err.cmyk_row.resize(static_cast<std::size_t>(w) * 4);
  std::uint8_t* const cmyk_row = err.cmyk_row.data();
  while (cinfo.output_scanline < cinfo.output_height) {
    std::uint8_t* row = image->data() + static_cast<std::size_t>(cinfo.output_scanline) * w * 3;
    JSAMPROW target = cmyk ? cmyk_row : row;
    jpeg_read_scanlines(&cinfo, &target, 1);
    if (cmyk) {
      // Adobe's inverted CMYK, as imread converts it: each channel times K.
      for (int x = 0; x < w; ++x) {
        const std::uint8_t* p = cmyk_row + 4 * x;
        const int k = p[3];
        row[3 * x + 0] = static_cast<std::uint8_t>(p[2] * k / 255);
        row[3 * x + 1] = static_cast<std::uint8_t>(p[1] * k / 255);
        row[3 * x + 2] = static_cast<std::uint8_t>(p[0] * k / 255);
      }
    }
  }
  jpeg_finish_decompress(&cinfo);
  jpeg_destroy_decompress(&cinfo);
  return true;
}

bool EncodeJpegInto(const Image& image, std::string* out, JpegError& err,
                    jpeg_compress_struct& cinfo) {
  cinfo.err = jpeg_std_error(&err.mgr);
  err.mgr.error_exit = JpegErrorExit;
  err.mgr.output_message = JpegSilence;
  if (setjmp(err.jump)) {
    jpeg_destroy_compress(&cinfo);
    return false;
  }
  jpeg_create_compress(&cinfo);
  jpeg_mem_dest(&cinfo, &err.buffer, &err.buffer_size);
  cinfo.image_width = static_cast<JDIMENSION>(image.width());
  cinfo.image_height = static_cast<JDIMENSION>(image.height());
  cinfo.input_components = 3;
  cinfo.in_color_space = JCS_EXT_BGR;
  jpeg_set_defaults(&cinfo);
  jpeg_set_quality(&cinfo, 95, TRUE);  // imwrite's default quality
  jpeg_start_compress(&cinfo, TRUE);
  const std::size_t stride = static_cast<std::size_t>(image.width()) * 3;
  while (cinfo.next_scanline < cinfo.image_height) {
    JSAMPROW row = const_cast<JSAMPROW>(image.data() + cinfo.next_scanline * stride);
    jpeg_write_scanlines(&cinfo, &row, 1);
  }
  jpeg_finish_compress(&cinfo);
  out->assign(reinterpret_cast<const char*>(err.buffer), err.buffer_size);
  jpeg_destroy_compress(&cinfo);
  return true;
}

enum class Format { kPng, kJpeg, kUnknown };

Format Sniff(const std::string& bytes) {
  static constexpr unsigned char kPngMagic[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  if (bytes.size() >= 8 && std::memcmp(bytes.data(), kPngMagic, 8) == 0) return Format::kPng;
  if (bytes.size() >= 3 && static_cast<unsigned char>(bytes[0]) == 0xFF &&
      static_cast<unsigned char>(bytes[1]) == 0xD8 && static_cast<unsigned char>(bytes[2]) == 0xFF) {
    return Format::kJpeg;
  }
  return Format::kUnknown;
}

Status WriteBytes(const std::string& bytes, const std::string& path) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) return Status::Internal("cannot write image '" + path + "': cannot open the file");
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  f.close();
  if (!f) return Status::Internal("cannot write image '" + path + "': write failed");
  return Status::Ok();
}

}  // namespace

StatusOr<Image> DecodeImage(const std::string& bytes, const std::string& name) {
  Image image;
  int orientation = 1;
  switch (Sniff(bytes)) {
    case Format::kPng: {
      PngReadState state{reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size(), 0, {}};
      if (!DecodePngInto(&state, &image, &orientation)) {
        return Status::InvalidArgument("image '" + name + "' cannot be decoded as PNG: " +
                                       state.error);
      }
      break;
    }
    case Format::kJpeg: {
      JpegError err;
      jpeg_decompress_struct cinfo;
      if (!DecodeJpegInto(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size(),
                          &image, &orientation, err, cinfo)) {
        return Status::InvalidArgument("image '" + name + "' cannot be decoded as JPEG: " +
                                       err.message);
      }
      break;
    }
    case Format::kUnknown:
      return Status::InvalidArgument("image '" + name +
                                     "' cannot be decoded: not a PNG or JPEG file (the formats "
                                     "read)");
  }
  return ApplyOrientation(std::move(image), orientation);
}

StatusOr<Image> LoadImage(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return Status::NotFound("image '" + path + "' does not exist");
  }
  if (std::filesystem::is_directory(path, ec)) {
    return Status::InvalidArgument("image '" + path + "' is a directory");
  }
  std::ifstream f(path, std::ios::binary | std::ios::ate);
  if (!f) return Status::InvalidArgument("image '" + path + "' cannot be opened");
  const std::streamoff size = f.tellg();
  std::string bytes(size > 0 ? static_cast<std::size_t>(size) : 0, '\0');
  f.seekg(0);
  if (!f.read(bytes.data(), static_cast<std::streamsize>(bytes.size()))) {
    return Status::InvalidArgument("image '" + path + "' cannot be read");
  }
  return DecodeImage(bytes, path);
}

StatusOr<std::string> EncodePng(const Image& image) {
  if (image.empty()) return Status::InvalidArgument("cannot encode an empty image");
  std::string bytes;
  PngWriteState state{&bytes, {}};
  if (!EncodePngInto(image, &state)) {
    return Status::Internal(std::string("PNG encoding failed: ") + state.error);
  }
  return bytes;
}

StatusOr<std::string> EncodeJpeg(const Image& image) {
  if (image.empty()) return Status::InvalidArgument("cannot encode an empty image");
  std::string bytes;
  JpegError err;
  jpeg_compress_struct cinfo;
  const bool ok = EncodeJpegInto(image, &bytes, err, cinfo);
  std::free(err.buffer);
  if (!ok) return Status::Internal(std::string("JPEG encoding failed: ") + err.message);
  return bytes;
}

Status SaveImage(const Image& image, const std::string& path) {
  if (image.empty()) return Status::InvalidArgument("cannot write an empty image to '" + path + "'");
  const std::string ext = Lower(std::filesystem::path(path).extension().string());
  const bool png = ext == ".png";
  if (!png && ext != ".jpg" && ext != ".jpeg") {
    return Status::InvalidArgument("cannot write image '" + path +
                                   "': the name must end in .png, .jpg or .jpeg");
  }
  StatusOr<std::string> bytes = png ? EncodePng(image) : EncodeJpeg(image);
  if (!bytes.ok()) {
    return Status(bytes.status().code(), "cannot write image '" + path + "': " +
                                             bytes.status().message());
  }
  return WriteBytes(*bytes, path);
}

}  // namespace robotteam::vision
