#include "core/training/search.h"

#include <algorithm>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/generate.h"
#include "core/replay.h"
#include "core/training/evaluation.h"

namespace robotteam::training {
namespace {

using ::testing::HasSubstr;

// Pairs of `n` random structures, each built bottom-up row by row, one group per structure.
std::vector<TrainingExample> RowMajorExamples(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<TrainingExample> out;
  for (int g = 0; g < n; ++g) {
    Demonstration d;
    d.structure = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.4);
    bool complete = false;
    for (int id : GreedyRollout(OrderingRulePolicy(OrderingRule::RowMajor()), d.structure, true,
                                &complete)) {
      d.actions.push_back(d.structure.spec().ActionAt(id));
    }
    StatusOr<std::vector<StateActionPair>> pairs = Replay(d);
    for (auto& p : *pairs) out.push_back({p.state, p.action, g});
  }
  return out;
}

TEST(SearchTest, TheDefaultCandidatesArePerCellNetworksOfTheKindAsked) {
  for (InputEncoding encoding : {InputEncoding::kStateOnly, InputEncoding::kStateAndHistory}) {
    const std::vector<TrainingOptions> candidates = DefaultCandidates(encoding, 8);
    ASSERT_GE(candidates.size(), 2u);
    for (const TrainingOptions& o : candidates) {
      EXPECT_EQ(o.head, nn::Head::kPerCell);
      EXPECT_TRUE(o.global_context && o.cell_features && o.masked_loss);
      EXPECT_EQ(o.input_encoding, encoding);
      EXPECT_EQ(o.embedding_dim, 8);
    }
  }
  const TrainingOptions paper = PaperOptions(InputEncoding::kStateOnly, 0);
  EXPECT_EQ(paper.head, nn::Head::kDense);
  EXPECT_EQ(paper.conv_channels, (std::vector<int>{32, 64}));
  EXPECT_EQ(paper.dense_units, (std::vector<int>{256}));
  EXPECT_FALSE(paper.masked_loss);
}

// The best candidate by validation is kept, whatever its place; every row says what it did.
TEST(SearchTest, KeepsTheBestByValidationAndReportsEveryCandidate) {
  const std::vector<TrainingExample> examples = RowMajorExamples(24, 3);
  TrainingOptions weak = DefaultCandidates(InputEncoding::kStateOnly, 0)[0];
  weak.epochs = 1;
  weak.learning_rate = 1e-6;  // learns nothing in one epoch
  weak.threads = 1;
  weak.validation_fraction = 0.25;
  TrainingOptions strong = weak;
  strong.epochs = 6;
  strong.learning_rate = 3e-3;
  StatusOr<SearchOutcome> found =
      Search(WorkspaceSpec::Default(), examples, {}, {weak, strong}, {}, {});
  ASSERT_TRUE(found.ok()) << found.status().ToString();
  ASSERT_EQ(found->rows.size(), 2u);
  EXPECT_EQ(found->best_index, 1);
  EXPECT_TRUE(found->rows[1].chosen);
  EXPECT_FALSE(found->rows[0].chosen);
  EXPECT_GT(found->rows[1].validation_top1, found->rows[0].validation_top1);
  EXPECT_EQ(found->rows[0].epochs_run, 1);
  EXPECT_DOUBLE_EQ(found->best.best_validation_top1, found->rows[1].validation_top1);
}

// With the ensemble, every candidate is held out on the first one's structures and trained with
// its own seed; the mean is served only when it validates at least as well as the best alone.
TEST(SearchTest, AnEnsembleIsJudgedOnSharedStructuresAndServedOnlyWhenItValidatesBetter) {
  const std::vector<TrainingExample> examples = RowMajorExamples(24, 3);
  TrainingOptions o = DefaultCandidates(InputEncoding::kStateOnly, 0)[0];
  o.epochs = 4;
  o.threads = 1;
  o.validation_fraction = 0.25;
  o.seed = 5;
  StatusOr<SearchOutcome> found =
      Search(WorkspaceSpec::Default(), examples, {}, {o, o, o}, {.ensemble = true}, {});
  ASSERT_TRUE(found.ok()) << found.status().ToString();
  ASSERT_EQ(found->rows.size(), 3u);
  for (size_t c = 0; c < 3; ++c) {
    EXPECT_EQ(found->rows[c].options.seed, 5 + c);
    EXPECT_EQ(found->rows[c].options.split_seed, 5u);
  }
  double best_alone = 0;
  for (const SearchRow& r : found->rows) best_alone = std::max(best_alone, r.validation_top1);
  ASSERT_GT(found->ensemble_validation_top1, 0);
  if (found->ensemble_validation_top1 >= best_alone) {
    EXPECT_EQ(found->ensemble.size(), 2u);
    EXPECT_DOUBLE_EQ(found->validation_top1, found->ensemble_validation_top1);
    for (const SearchRow& r : found->rows) EXPECT_TRUE(r.chosen);
    for (const TrainingOutcome& m : found->ensemble) {
      EXPECT_EQ(m.validation_groups, found->best.validation_groups);
      // Another seed: another network.
      EXPECT_FALSE(std::equal(m.model.flat_parameters().begin(), m.model.flat_parameters().end(),
                              found->best.model.flat_parameters().begin()));
    }
  } else {
    EXPECT_TRUE(found->ensemble.empty());
    EXPECT_DOUBLE_EQ(found->validation_top1, best_alone);
  }
  // The ensemble's figure is the mean's, recomputed here from the members.
  std::vector<const TrainingOutcome*> members{&found->best};
  for (const TrainingOutcome& m : found->ensemble) members.push_back(&m);
  StatusOr<double> mean = EnsembleValidationTop1(WorkspaceSpec::Default(), examples, members);
  ASSERT_TRUE(mean.ok()) << mean.status().ToString();
  EXPECT_DOUBLE_EQ(*mean, found->validation_top1);
}

TEST(SearchTest, AnEnsembleOfNetworksHeldOutOnOtherStructuresIsRefused) {
  const std::vector<TrainingExample> examples = RowMajorExamples(12, 4);
  TrainingOptions o = DefaultCandidates(InputEncoding::kStateOnly, 0)[0];
  o.epochs = 1;
  o.threads = 1;
  o.validation_fraction = 0.25;
  StatusOr<TrainingOutcome> a = Train(WorkspaceSpec::Default(), examples, {}, o, {});
  o.seed = 2;  // another split
  StatusOr<TrainingOutcome> b = Train(WorkspaceSpec::Default(), examples, {}, o, {});
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_NE(a->validation_groups, b->validation_groups);
  const std::vector<const TrainingOutcome*> members{&*a, &*b};
  EXPECT_THAT(EnsembleValidationTop1(WorkspaceSpec::Default(), examples, members)
                  .status()
                  .message(),
              HasSubstr("ensemble member 1 was validated on other structures than member 0"));
  o.split_seed = 1;  // the first one's split, whatever the seed
  StatusOr<TrainingOutcome> c = Train(WorkspaceSpec::Default(), examples, {}, o, {});
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->validation_groups, a->validation_groups);
  EXPECT_THAT(EnsembleValidationTop1(WorkspaceSpec::Default(), examples, {}).status().message(),
              HasSubstr("at least one member"));
}

TEST(SearchTest, BadSearchesAreRefusedNamingTheProblem) {
  const std::vector<TrainingExample> examples = RowMajorExamples(4, 1);
  EXPECT_THAT(Search(WorkspaceSpec::Default(), examples, {}, {}, {}, {}).status().message(),
              HasSubstr("no candidates"));
  TrainingOptions o = DefaultCandidates(InputEncoding::kStateOnly, 0)[0];
  EXPECT_THAT(Search(WorkspaceSpec::Default(), examples, {}, {o}, {.budget_seconds = -1}, {})
                  .status()
                  .message(),
              HasSubstr("budget_seconds: -1"));
  TrainingOptions bad = o;
  bad.batch_size = 0;
  EXPECT_THAT(Search(WorkspaceSpec::Default(), examples, {}, {o, bad}, {}, {}).status().message(),
              HasSubstr("candidate 1: batch_size: 0 is not positive"));
}

}  // namespace
}  // namespace robotteam::training
