add_subdirectory(common)
add_subdirectory(demostore)
add_subdirectory(trainer)
add_subdirectory(predictor)
