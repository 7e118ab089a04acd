# The AR tablet's client logic as a library, and its command-line front end.
add_library(rt_tablet STATIC tablet_client.cc)
target_link_libraries(rt_tablet PUBLIC rt_server)
robotteam_warnings(rt_tablet)

add_executable(tablet main.cc)
target_link_libraries(tablet PRIVATE rt_tablet CLI11::CLI11)
robotteam_warnings(tablet)
