# core/synth: human-like synthetic demonstrators (patterned and patternless structures, people
# with strategies and deviation rates, data sets in the interchange format) and the reference
# predictors and Bayes ceilings that models on such data are judged against.
add_library(rt_synth STATIC
  crowd.cc
  dataset.cc
  demonstrator.cc
  person_policy.cc
  reference.cc
  structures.cc
)
target_link_libraries(rt_synth PUBLIC rt_core)
robotteam_warnings(rt_synth)

# Not a test: prints the trivial rules' top-1 and the ceilings (a)(b)(c) on a data set's test
# demonstrations. `synth_ceilings --help` for the options.
add_executable(synth_ceilings synth_ceilings.cc)
target_link_libraries(synth_ceilings PRIVATE rt_synth)
robotteam_warnings(synth_ceilings)
