# The data-collection GUI. rt_simulator holds the rules, the layout and the drawing (OpenCV only
# inside simulator_view.cc), so its tests need neither a window nor a store; the store
# submission (gRPC) and the window (highgui) live only in the executable.
add_library(rt_simulator STATIC simulator_model.cc simulator_view.cc simulator_app.cc)
target_link_libraries(rt_simulator
  PUBLIC rt_core
  PRIVATE nlohmann_json::nlohmann_json opencv_core opencv_imgproc)
robotteam_warnings(rt_simulator)

add_executable(simulator main.cc store_submitter.cc)
target_link_libraries(simulator PRIVATE rt_simulator rt_server rt_core CLI11::CLI11
  opencv_highgui opencv_imgcodecs opencv_imgproc opencv_core)
robotteam_warnings(simulator)
