# core/nn: the 3D CNN of the paper on Eigen (layers, model, optimizers). No RPC, no protobuf: the
# trainer and predictor services convert NamedTensors to and from the artifact at their edge.
add_library(rt_nn STATIC
  layers.cc
  model.cc
  optimizer.cc
  tensor.cc
  thread_pool.cc
)
target_link_libraries(rt_nn PUBLIC rt_core Eigen3::Eigen Threads::Threads)
robotteam_warnings(rt_nn)

# Not a test: prints training and inference speed beside Eigen's own GEMM rate. Build with
# -DCMAKE_BUILD_TYPE=Release for figures worth quoting.
add_executable(nn_benchmark nn_benchmark.cc)
target_link_libraries(nn_benchmark PRIVATE rt_nn)
robotteam_warnings(nn_benchmark)
