# The robot cell in another process: its wire types, the simulator's service and the gateway's
# client (RemoteCell); robotsim, the simulator as a program.
add_library(rt_robotsim STATIC cell_wire.cc robotsim_service.cc remote_cell.cc)
target_link_libraries(rt_robotsim PUBLIC rt_server rt_robots)
robotteam_warnings(rt_robotsim)

add_executable(robotsim main.cc)
target_link_libraries(robotsim PRIVATE rt_robotsim rt_service_main CLI11::CLI11)
robotteam_warnings(robotsim)
