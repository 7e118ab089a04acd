add_subdirectory(rtctl)
