# core/vision: the overhead camera. Marker localization (OpenCV aruco + calib3d), the synthetic
# overhead camera (renderer), calibration and markers files, and the library behind
# `rtctl camera locate`. Public headers are free of OpenCV except opencv_interop.h and
# internal/; OpenCV is included by io.cc, locator.cc, renderer.cc and annotate.cc (and
# locate_tool.cc for its thread count) only.
#
# Image files (PNG, JPEG) are rt_image_files, on libpng and libjpeg-turbo and not on OpenCV's
# imgcodecs: Debian's imgcodecs links ~120 more shared libraries (gdal, gdcm, poppler, x265, ...),
# which cost every rtctl command ~0.12 s of loading before main. Nothing linked into rtctl may
# link opencv_imgcodecs.
find_package(PNG REQUIRED)
find_package(JPEG REQUIRED)
add_library(rt_image_files STATIC image_files.cc)
target_link_libraries(rt_image_files PUBLIC rt_core PRIVATE PNG::PNG JPEG::JPEG)
robotteam_warnings(rt_image_files)

add_library(rt_vision STATIC
  annotate.cc
  io.cc
  label_layout.cc
  locate_tool.cc
  locator.cc
  markers_config.cc
  renderer.cc
)
target_link_libraries(rt_vision
  PUBLIC rt_core rt_image_files opencv_core
  PRIVATE opencv_imgproc opencv_aruco opencv_calib3d nlohmann_json::nlohmann_json)
target_include_directories(rt_vision SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
robotteam_warnings(rt_vision)

# Not a test: the accuracy and speed figures (docs/vision.md). `vision_benchmark --help`.
add_executable(vision_benchmark vision_benchmark.cc)
target_link_libraries(vision_benchmark PRIVATE rt_vision opencv_core)
robotteam_warnings(vision_benchmark)
