#include "core/order_agreement.h"

#include <gtest/gtest.h>

#include <numeric>
#include <random>
#include <vector>

#include "core/generate.h"

namespace robotteam {
namespace {

std::vector<int> Iota(int k) {
  std::vector<int> v(static_cast<size_t>(k));
  std::iota(v.begin(), v.end(), 0);
  return v;
}

std::vector<int> Shuffled(std::vector<int> v, std::mt19937_64& rng) {
  for (int i = static_cast<int>(v.size()) - 1; i > 0; --i) {
    std::swap(v[static_cast<size_t>(i)], v[static_cast<size_t>(UniformInt(rng, i + 1))]);
  }
  return v;
}

double MeanOfPairs(const std::vector<std::vector<int>>& orders) {
  double sum = 0;
  int pairs = 0;
  for (size_t a = 0; a < orders.size(); ++a) {
    for (size_t b = a + 1; b < orders.size(); ++b) {
      sum += PairOrderAgreement(orders[a], orders[b]);
      ++pairs;
    }
  }
  return sum / pairs;
}

TEST(OrderAgreementTest, IdenticalOrdersAgreeFully) {
  const std::vector<std::vector<int>> orders(5, {4, 9, 1, 7});
  const OrderAgreement a = ComputeOrderAgreement(orders);
  EXPECT_EQ(a.demonstrations, 5);
  EXPECT_EQ(a.distinct_orders, 1);
  EXPECT_DOUBLE_EQ(a.pairwise_order_agreement, 1.0);
  EXPECT_DOUBLE_EQ(a.modal_order_share, 1.0);
}

TEST(OrderAgreementTest, ReversedOrdersAgreeNowhere) {
  const OrderAgreement a = ComputeOrderAgreement({{1, 2, 3, 4}, {4, 3, 2, 1}});
  EXPECT_EQ(a.distinct_orders, 2);
  EXPECT_DOUBLE_EQ(a.pairwise_order_agreement, 0.0);
  EXPECT_DOUBLE_EQ(a.modal_order_share, 0.5);
  EXPECT_DOUBLE_EQ(PairOrderAgreement({1, 2, 3, 4}, {4, 3, 2, 1}), 0.0);
}

TEST(OrderAgreementTest, SmallCaseWorkedByHand) {
  // Pairs of blocks {3,1}, {3,2}, {1,2}. The third order swaps 3 and 1: it agrees with each of the
  // first two on 2 of 3 block pairs. Mean over the three order pairs: (1 + 2/3 + 2/3) / 3 = 7/9.
  const OrderAgreement a = ComputeOrderAgreement({{3, 1, 2}, {3, 1, 2}, {1, 3, 2}});
  EXPECT_EQ(a.demonstrations, 3);
  EXPECT_EQ(a.distinct_orders, 2);
  EXPECT_NEAR(a.pairwise_order_agreement, 7.0 / 9.0, 1e-12);
  EXPECT_NEAR(a.modal_order_share, 2.0 / 3.0, 1e-12);
}

TEST(OrderAgreementTest, RandomOrdersOf45BlocksAverageNearOneHalf) {
  std::mt19937_64 rng(7);
  std::vector<std::vector<int>> orders;
  for (int i = 0; i < 100; ++i) orders.push_back(Shuffled(Iota(45), rng));
  const OrderAgreement a = ComputeOrderAgreement(orders);
  EXPECT_NEAR(a.pairwise_order_agreement, 0.5, 0.02);
  EXPECT_EQ(a.distinct_orders, 100);
  EXPECT_DOUBLE_EQ(a.modal_order_share, 0.01);
}

TEST(OrderAgreementTest, FastPathEqualsTheMeanOverPairs) {
  // Mostly one pattern with a few local swaps, so the figure is neither 0.5 nor 1.
  std::mt19937_64 rng(11);
  std::vector<std::vector<int>> orders;
  for (int i = 0; i < 30; ++i) {
    std::vector<int> o = Iota(20);
    for (int s = 0; s < 3; ++s) {
      const auto j = static_cast<size_t>(UniformInt(rng, 19));
      std::swap(o[j], o[j + 1]);
    }
    orders.push_back(o);
  }
  const OrderAgreement a = ComputeOrderAgreement(orders);
  EXPECT_NEAR(a.pairwise_order_agreement, MeanOfPairs(orders), 1e-12);
  EXPECT_GT(a.pairwise_order_agreement, 0.9);
  EXPECT_LT(a.pairwise_order_agreement, 1.0);
}

TEST(OrderAgreementTest, NoneAndOneDemonstrationAreDefined) {
  EXPECT_EQ(ComputeOrderAgreement({}), OrderAgreement{});
  const OrderAgreement one = ComputeOrderAgreement({{5, 6, 7}});
  EXPECT_EQ(one.demonstrations, 1);
  EXPECT_EQ(one.distinct_orders, 1);
  EXPECT_DOUBLE_EQ(one.pairwise_order_agreement, 1.0);
  EXPECT_DOUBLE_EQ(one.modal_order_share, 1.0);
}

TEST(OrderAgreementTest, OneBlockStructureAgreesFully) {
  const OrderAgreement a = ComputeOrderAgreement({{12}, {12}, {12}});
  EXPECT_DOUBLE_EQ(a.pairwise_order_agreement, 1.0);
  EXPECT_EQ(a.distinct_orders, 1);
}

TEST(OrderAgreementTest, DifferentActionSetsCompareOnCommonPairs) {
  // Common to both: {1, 2}, in the same order.
  EXPECT_DOUBLE_EQ(PairOrderAgreement({1, 2, 3}, {1, 4, 2}), 1.0);
  EXPECT_DOUBLE_EQ(PairOrderAgreement({1, 2}, {2, 5, 1}), 0.0);
  EXPECT_DOUBLE_EQ(PairOrderAgreement({1, 2}, {3, 4}), 1.0);  // nothing in common
  const OrderAgreement a = ComputeOrderAgreement({{1, 2, 3}, {1, 4, 2}, {2, 1}});
  EXPECT_NEAR(a.pairwise_order_agreement, (1.0 + 0.0 + 0.0) / 3.0, 1e-12);
  EXPECT_EQ(a.distinct_orders, 3);
}

}  // namespace
}  // namespace robotteam
