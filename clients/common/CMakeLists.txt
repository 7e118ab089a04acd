# Pictures for people (plans as grids, training curves) on OpenCV, for rtctl and the main job.
add_library(rt_pictures STATIC pictures.cc)
target_link_libraries(rt_pictures PUBLIC rt_core PRIVATE rt_image_files opencv_core opencv_imgproc)
robotteam_warnings(rt_pictures)
