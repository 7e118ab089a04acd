# core/nn: the 3D CNN of the paper on Eigen (layers, model, optimizers). No RPC, no protobuf: the
# trainer and predictor services convert NamedTensors to and from the artifact at their edge.
add_library(rt_nn STATIC
  conv_kernels_avx2.cc
  conv_kernels_avx512.cc
  kernels.cc
  layers.cc
  model.cc
  optimizer.cc
  tensor.cc
  thread_pool.cc
)
target_link_libraries(rt_nn PUBLIC rt_core Eigen3::Eigen Threads::Threads)
robotteam_warnings(rt_nn)
# Reproducibility: results must not depend on where the heap puts a buffer. Eigen runs the first
# elements of an unaligned buffer as scalar code and the rest as SIMD code; GCC would fuse a*b+c
# into an FMA in the scalar part only, so those elements would round differently. (Eigen's GEMM
# kernels use explicit FMA instructions, so this costs nothing where the time goes. The same
# concern is why layers.cc sums columns itself instead of calling colwise().sum().)
target_compile_options(rt_nn PRIVATE -ffp-contract=off)
# The AVX-512 kernels, and only they, are compiled for AVX-512F; kernels.cc runs them only on a
# CPU that has it, so the same binary runs everywhere (x86-64-v3 is the build's baseline). GCC 12
# warns falsely about its own AVX-512 intrinsics (as below).
set_source_files_properties(conv_kernels_avx512.cc PROPERTIES COMPILE_OPTIONS
  "-mavx512f;$<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>")
if(ROBOTTEAM_NATIVE)
  # GCC 12 with AVX-512 reports false -Wmaybe-uninitialized warnings in its own intrinsics
  # header when inlined into Eigen's kernels.
  target_compile_options(rt_nn PRIVATE -Wno-maybe-uninitialized)
endif()

# Not a test: prints training and inference speed beside Eigen's own GEMM rate. Build with
# -DCMAKE_BUILD_TYPE=Release for figures worth quoting.
add_executable(nn_benchmark nn_benchmark.cc)
target_link_libraries(nn_benchmark PRIVATE rt_nn)
robotteam_warnings(nn_benchmark)
if(ROBOTTEAM_NATIVE)
  target_compile_options(nn_benchmark PRIVATE -Wno-maybe-uninitialized)  # as for rt_nn
endif()
