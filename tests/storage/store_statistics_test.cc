// Statistics over a hand-made data set.
#include "tests/storage/store_fixture.h"

namespace robotteam::storage::testing {
namespace {

// Cubes on level 0, row 0: the action id of the cube at column c is c (block 0, cell c).
Demonstration Row(int blocks, std::vector<int> cols, const std::string& who, DemoSource source) {
  std::string grid(5, '.');
  for (int c = 0; c < blocks; ++c) grid[static_cast<size_t>(c)] = 'x';
  Demonstration d = MakeDemo(grid + "/...../.....", who, source);
  d.actions.clear();
  for (int c : cols) d.actions.push_back(Action{Cell{0, 0, c}, 0});
  return d;
}

class StatisticsTest : public StoreTest {
 protected:
  void SetUp() override {
    StoreTest::SetUp();
    // A (3 blocks): 0 1 2, 0 1 2, 1 0 2  -> agreement (1 + 2/3 + 2/3) / 3 = 7/9, modal 2/3
    // B (2 blocks): 0 1, 1 0             -> agreement 0, modal 1/2
    // C (4 blocks): 0 1 2 3              -> one demonstration: 1, 1, not in the means
    const Demonstration demos[] = {
        Row(3, {0, 1, 2}, "p1", DemoSource::kSimulator),
        Row(3, {0, 1, 2}, "p2", DemoSource::kSimulator),
        Row(3, {1, 0, 2}, "p3", DemoSource::kArTablet),
        Row(2, {0, 1}, "p1", DemoSource::kSynthetic),
        Row(2, {1, 0}, "p2", DemoSource::kSynthetic),
        Row(4, {0, 1, 2, 3}, "p1", DemoSource::kSimulator),
    };
    for (const Demonstration& d : demos) {
      StatusOr<SubmitResult> r = store_->SubmitDemonstration("default", d, "");
      ASSERT_TRUE(r.ok()) << r.status().ToString();
      structure_of_.push_back(r->record.structure_id);
    }
  }
  std::vector<int64_t> structure_of_;
};

TEST_P(StatisticsTest, FiguresMatchTheHandComputedOnes) {
  StatusOr<Store::Statistics> s = store_->ComputeStatistics({});
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->demonstrations, 6);
  EXPECT_EQ(s->state_action_pairs, 3 * 3 + 2 * 2 + 4);
  EXPECT_EQ(s->by_source,
            (std::map<std::string, int64_t>{{"SIMULATOR", 3}, {"AR_TABLET", 1}, {"SYNTHETIC", 2}}));
  EXPECT_EQ(s->by_demonstrator, (std::map<std::string, int64_t>{{"p1", 3}, {"p2", 2}, {"p3", 1}}));
  EXPECT_EQ(s->by_block_count, (std::map<int, int64_t>{{2, 2}, {3, 3}, {4, 1}}));

  ASSERT_EQ(s->per_structure.size(), 3u);
  const Store::StructureStatistics& a = s->per_structure[0];
  EXPECT_EQ(a.structure_id, structure_of_[0]);
  EXPECT_EQ(a.block_count, 3);
  EXPECT_EQ(a.label, "label-xxx..");
  EXPECT_EQ(a.agreement.demonstrations, 3);
  EXPECT_EQ(a.agreement.distinct_orders, 2);
  EXPECT_NEAR(a.agreement.pairwise_order_agreement, 7.0 / 9.0, 1e-12);
  EXPECT_NEAR(a.agreement.modal_order_share, 2.0 / 3.0, 1e-12);
  const Store::StructureStatistics& b = s->per_structure[1];
  EXPECT_EQ(b.structure_id, structure_of_[3]);
  EXPECT_DOUBLE_EQ(b.agreement.pairwise_order_agreement, 0.0);
  EXPECT_DOUBLE_EQ(b.agreement.modal_order_share, 0.5);
  const Store::StructureStatistics& c = s->per_structure[2];
  EXPECT_EQ(c.agreement.demonstrations, 1);
  EXPECT_DOUBLE_EQ(c.agreement.pairwise_order_agreement, 1.0);

  EXPECT_EQ(s->structures_compared, 2);
  EXPECT_NEAR(s->mean_pairwise_order_agreement, (7.0 / 9.0 + 0.0) / 2, 1e-12);
  EXPECT_NEAR(s->mean_modal_order_share, (2.0 / 3.0 + 0.5) / 2, 1e-12);
}

TEST_P(StatisticsTest, FilterNarrowsTheFigures) {
  DemoFilter f;
  f.demonstrators = {"p1", "p2"};
  f.exclude_structure_ids = {structure_of_[3]};
  StatusOr<Store::Statistics> s = store_->ComputeStatistics(f);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->demonstrations, 3);  // A by p1 and p2, C by p1
  ASSERT_EQ(s->per_structure.size(), 2u);
  EXPECT_DOUBLE_EQ(s->per_structure[0].agreement.pairwise_order_agreement, 1.0);
  EXPECT_EQ(s->structures_compared, 1);
  EXPECT_DOUBLE_EQ(s->mean_pairwise_order_agreement, 1.0);
  EXPECT_DOUBLE_EQ(s->mean_modal_order_share, 1.0);
}

TEST_P(StoreTest, StatisticsOfNothingAreZero) {
  StatusOr<Store::Statistics> s = store_->ComputeStatistics({});
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->demonstrations, 0);
  EXPECT_TRUE(s->per_structure.empty());
  EXPECT_EQ(s->structures_compared, 0);
  EXPECT_EQ(s->mean_pairwise_order_agreement, 0.0);
}

INSTANTIATE_ROBOTTEAM_STORE_TEST(StatisticsTest);

}  // namespace
}  // namespace robotteam::storage::testing
