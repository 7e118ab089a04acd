# The fuzz targets (docs/reliability.md, "Fuzzing"). With ROBOTTEAM_FUZZ (clang) each one is a
# libFuzzer binary that CTest runs for a bounded time (-seed=1) over its committed corpus
# (corpus/<target>/); without it (gcc) the same targets link replay_main.cc and CTest replays the
# corpus once. Either way the inputs that once crashed (regressions/<target>/) are replayed as a
# test of their own.
set(ROBOTTEAM_FUZZ_SECONDS 10 CACHE STRING "How long CTest fuzzes each target, in seconds")

if(ROBOTTEAM_FUZZ)
  # Coverage feedback from the code under test, not only from the targets' own files. rt_nn
  # (Eigen) stays uninstrumented: its unit tests are the slowest under the sanitizers and the
  # comparison tracing would slow them further.
  foreach(lib rt_core rt_planning rt_convert rt_model_artifact rt_proto_messages)
    target_compile_options(${lib} PRIVATE -fsanitize=fuzzer-no-link)
  endforeach()
endif()

function(robotteam_fuzz_target name)
  cmake_parse_arguments(F "" "" "SOURCES;LIBS" ${ARGN})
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
      COMMAND sh -c "rm -rf \"$1\" && mkdir -p \"$1\" && exec \"$2\" -seed=1 \
-max_total_time=${ROBOTTEAM_FUZZ_SECONDS} -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=512 -print_final_stats=1 \
-artifact_prefix=\"$1\"- \"$1\" \"$3\""
        sh ${work} $<TARGET_FILE:${target}> ${corpus})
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

robotteam_fuzz_target(structure_text SOURCES structure_text_fuzz.cc LIBS rt_core)
robotteam_fuzz_target(jsonl SOURCES jsonl_fuzz.cc LIBS rt_core)
robotteam_fuzz_target(model_artifact SOURCES model_artifact_fuzz.cc LIBS rt_model_artifact)
robotteam_fuzz_target(demostore_request SOURCES demostore_request_fuzz.cc LIBS rt_convert)
# The trainer's config translation, compiled here alone: the rest of rt_trainer needs gRPC.
robotteam_fuzz_target(trainer_config
  SOURCES trainer_config_fuzz.cc ${PROJECT_SOURCE_DIR}/services/trainer/training_config.cc
  LIBS rt_model_artifact)
robotteam_fuzz_target(predictor_request SOURCES predictor_request_fuzz.cc LIBS rt_convert rt_planning)
robotteam_fuzz_target(gateway_plan SOURCES gateway_plan_fuzz.cc LIBS rt_convert)

# Not a test: writes the binary protobuf seeds of corpus/ (fuzz_make_seeds tests/fuzz/corpus).
add_executable(fuzz_make_seeds make_seeds.cc)
target_link_libraries(fuzz_make_seeds PRIVATE rt_model_artifact rt_convert)
target_include_directories(fuzz_make_seeds PRIVATE ${PROJECT_SOURCE_DIR})
robotteam_warnings(fuzz_make_seeds)
