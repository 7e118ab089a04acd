# Algorithm 2 (training with self-training) and the paper's evaluation, over core/nn.
add_library(rt_training STATIC policy.cc evaluation.cc training.cc)
target_link_libraries(rt_training PUBLIC rt_nn rt_core)
robotteam_warnings(rt_training)
