# Robots: workspace geometry, navigation, arm kinematics, allocation and the simulated team.
# Pure domain code (Eigen only): no gRPC, no OpenCV, no logging library.
add_library(rt_robots STATIC
  allocation.cc
  arm.cc
  cell.cc
  fetch_sequence.cc
  geometry.cc
  navigation.cc
  place_sequence.cc
  sim_drivers.cc
  team.cc
  team_manual.cc
  team_material.cc
  traffic.cc
)
target_link_libraries(rt_robots PUBLIC rt_core Eigen3::Eigen)
robotteam_warnings(rt_robots)

add_executable(robots_benchmark robots_benchmark.cc)
target_link_libraries(robots_benchmark PRIVATE rt_robots)
robotteam_warnings(robots_benchmark)
