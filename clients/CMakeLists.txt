add_subdirectory(common)
add_subdirectory(rtctl)
add_subdirectory(simulator)
add_subdirectory(tablet)
