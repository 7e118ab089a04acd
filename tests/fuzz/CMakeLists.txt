# The fuzz targets (docs/reliability.md, "Fuzzing"). With ROBOTTEAM_FUZZ (clang) each one is a
# libFuzzer binary that CTest runs for a fixed number of executions over its committed corpus
# (corpus/<target>/); without it (gcc) the same targets link replay_main.cc and CTest replays the
# corpus once. Either way the inputs that once crashed (regressions/<target>/) are replayed as a
# test of their own.
#
# A CI run is reproducible, on any machine and from any directory: a fixed seed and count (3 to
# 6 s each on an idle machine), no reloading of the corpus directory on a timer, no mutations
# from traced comparisons (-use_cmp=0: their operands include addresses), and address
# randomisation off (setarch -R, where the kernel allows it). So a run that fails in CI fails the
# same way by hand, and one that passes by hand cannot find a new crash in CI by running faster
# there. Finding new crashes is the by-hand campaign's job (docs/reliability.md, "Fuzzing").
set(ROBOTTEAM_FUZZ_MAX_SECONDS 60 CACHE STRING
  "Upper bound on each CTest fuzz run, in seconds (a slow machine stops early)")

if(ROBOTTEAM_FUZZ)
  # Coverage feedback from the code under test, not only from the targets' own files. rt_nn
  # (Eigen) stays uninstrumented: its unit tests are the slowest under the sanitizers and the
  # comparison tracing would slow them further.
  foreach(lib rt_core rt_planning rt_convert rt_model_artifact rt_proto_messages)
    target_compile_options(${lib} PRIVATE -fsanitize=fuzzer-no-link)
  endforeach()
endif()

function(robotteam_fuzz_target name)
  cmake_parse_arguments(F "" "RUNS" "SOURCES;LIBS" ${ARGN})
  set(target fuzz_${name})
  add_executable(${target} ${F_SOURCES})
  target_link_libraries(${target} PRIVATE ${F_LIBS})
  target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR})
  robotteam_warnings(${target})
  set(corpus ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  set(regressions ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  if(ROBOTTEAM_FUZZ)
    target_compile_options(${target} PRIVATE -fsanitize=fuzzer)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
    # New inputs go to a scratch directory first in the list (emptied each run, so every run
    # starts from the committed corpus alone); crash inputs land beside it.
    set(work ${CMAKE_CURRENT_BINARY_DIR}/work/${name})
    add_test(NAME fuzz.${name}.run
      COMMAND sh -c "rm -rf '${work}' && mkdir -p '${work}' && \
if setarch -R true 2>/dev/null; then set -- setarch -R \"$@\"; fi && exec \"$@\" \
-seed=1 -runs=${F_RUNS} -reload=0 -use_cmp=0 -max_total_time=${ROBOTTEAM_FUZZ_MAX_SECONDS} -timeout=10 \
-rss_limit_mb=2048 -malloc_limit_mb=512 -print_final_stats=1 -artifact_prefix='${work}'- \
'${work}' '${corpus}'"
        sh $<TARGET_FILE:${target}>)
    set_tests_properties(fuzz.${name}.run PROPERTIES TIMEOUT 120)
  else()
    target_sources(${target} PRIVATE replay_main.cc)
    add_test(NAME fuzz.${name}.corpus COMMAND ${target} ${corpus})
  endif()
  if(IS_DIRECTORY ${regressions})
    # -runs=0: execute every input of the directory once, no fuzzing.
    add_test(NAME fuzz.${name}.regressions COMMAND ${target} -runs=0 ${regressions})
  endif()
endfunction()

robotteam_fuzz_target(structure_text RUNS 200000 SOURCES structure_text_fuzz.cc LIBS rt_core)
robotteam_fuzz_target(jsonl RUNS 20000 SOURCES jsonl_fuzz.cc LIBS rt_core)
robotteam_fuzz_target(model_artifact RUNS 60000 SOURCES model_artifact_fuzz.cc LIBS rt_model_artifact)
robotteam_fuzz_target(demostore_request RUNS 250000 SOURCES demostore_request_fuzz.cc LIBS rt_convert)
# The trainer's config translation, compiled here alone: the rest of rt_trainer needs gRPC.
robotteam_fuzz_target(trainer_config RUNS 200000
  SOURCES trainer_config_fuzz.cc ${PROJECT_SOURCE_DIR}/services/trainer/training_config.cc
  LIBS rt_model_artifact)
robotteam_fuzz_target(predictor_request RUNS 250000 SOURCES predictor_request_fuzz.cc LIBS rt_convert rt_planning)
robotteam_fuzz_target(gateway_plan RUNS 250000 SOURCES gateway_plan_fuzz.cc LIBS rt_convert)

# Not a test: writes the binary protobuf seeds of corpus/ (fuzz_make_seeds tests/fuzz/corpus).
add_executable(fuzz_make_seeds make_seeds.cc)
target_link_libraries(fuzz_make_seeds PRIVATE rt_model_artifact rt_convert)
target_include_directories(fuzz_make_seeds PRIVATE ${PROJECT_SOURCE_DIR})
robotteam_warnings(fuzz_make_seeds)
