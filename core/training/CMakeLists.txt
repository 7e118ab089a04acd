# Algorithm 2 (training with self-training) and the paper's evaluation, over core/nn.
add_library(rt_training STATIC model_input.cc ordering_rules.cc policy.cc evaluation.cc
  holdout.cc learned_strategies.cc search.cc strategy_mixture.cc training.cc)
target_link_libraries(rt_training PUBLIC rt_nn rt_core)
robotteam_warnings(rt_training)

# Not a test: the paper's experiment on synthetic people, for docs/results.md.
add_executable(paper_experiment paper_experiment.cc)
target_link_libraries(paper_experiment PRIVATE rt_training rt_synth)
robotteam_warnings(paper_experiment)
