# Planning whole builds (greedy and beam search over valid actions) and scoring given ones.
add_library(rt_planning STATIC planner.cc)
target_link_libraries(rt_planning PUBLIC rt_training rt_core)
robotteam_warnings(rt_planning)
