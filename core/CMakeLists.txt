# The domain core: no RPC, no vision. Everything else builds on it.
add_library(rt_core STATIC
  demonstration.cc
  generate.cc
  json_text.cc
  jsonl.cc
  replay.cc
  state.cc
  status.cc
  structure.cc
  workspace.cc
)
target_include_directories(rt_core PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_features(rt_core PUBLIC cxx_std_20)
# JSON stays an implementation detail: only the internal core/json_text.h names it.
target_link_libraries(rt_core PRIVATE nlohmann_json::nlohmann_json)
robotteam_warnings(rt_core)
# SHA-256 (OpenSSL, private to sha256.cc) and the order-agreement measure; owned by storage work.
find_package(OpenSSL REQUIRED)
target_sources(rt_core PRIVATE sha256.cc order_agreement.cc)
target_link_libraries(rt_core PRIVATE OpenSSL::Crypto)
add_subdirectory(nn)
add_subdirectory(synth)
add_subdirectory(training)
add_subdirectory(planning)
add_subdirectory(robots)
add_subdirectory(vision)
