#include "core/order_agreement.h"

#include <algorithm>
#include <cstddef>

namespace robotteam {
namespace {

// Positions of each compact action index in one order, -1 where absent.
std::vector<int> Positions(const std::vector<int>& order, const std::vector<int>& universe) {
  std::vector<int> pos(universe.size(), -1);
  for (size_t i = 0; i < order.size(); ++i) {
    if (order[i] < 0) continue;
    const auto it = std::lower_bound(universe.begin(), universe.end(), order[i]);
    const auto u = static_cast<size_t>(it - universe.begin());
    if (pos[u] < 0) pos[u] = static_cast<int>(i);
  }
  return pos;
}

std::vector<int> Universe(const std::vector<std::vector<int>>& orders) {
  std::vector<int> all;
  for (const auto& o : orders) {
    for (int id : o) {
      if (id >= 0) all.push_back(id);
    }
  }
  std::sort(all.begin(), all.end());
  all.erase(std::unique(all.begin(), all.end()), all.end());
  return all;
}

double PairAgreementFromPositions(const std::vector<int>& pa, const std::vector<int>& pb) {
  int64_t pairs = 0;
  int64_t concordant = 0;
  const size_t u = pa.size();
  for (size_t i = 0; i < u; ++i) {
    if (pa[i] < 0 || pb[i] < 0) continue;
    for (size_t j = i + 1; j < u; ++j) {
      if (pa[j] < 0 || pb[j] < 0) continue;
      ++pairs;
      if ((pa[i] < pa[j]) == (pb[i] < pb[j])) ++concordant;
    }
  }
  if (pairs == 0) return 1.0;
  return static_cast<double>(concordant) / static_cast<double>(pairs);
}

// Whether every order holds exactly every action of the universe once.
bool AllPermutations(const std::vector<std::vector<int>>& orders,
                     const std::vector<std::vector<int>>& positions, size_t universe_size) {
  for (size_t o = 0; o < orders.size(); ++o) {
    if (orders[o].size() != universe_size) return false;
    for (int p : positions[o]) {
      if (p < 0) return false;
    }
  }
  return true;
}

double Choose2(int64_t m) { return static_cast<double>(m) * static_cast<double>(m - 1) / 2.0; }

}  // namespace

double PairOrderAgreement(const std::vector<int>& a, const std::vector<int>& b) {
  const std::vector<std::vector<int>> both = {a, b};
  const std::vector<int> universe = Universe(both);
  return PairAgreementFromPositions(Positions(a, universe), Positions(b, universe));
}

OrderAgreement ComputeOrderAgreement(const std::vector<std::vector<int>>& orders) {
  OrderAgreement result;
  const auto n = static_cast<int64_t>(orders.size());
  result.demonstrations = n;
  if (n == 0) return result;

  // Exact orders: distinct count and the largest group.
  std::vector<const std::vector<int>*> sorted;
  sorted.reserve(orders.size());
  for (const auto& o : orders) sorted.push_back(&o);
  std::sort(sorted.begin(), sorted.end(), [](const auto* a, const auto* b) { return *a < *b; });
  int64_t run = 0;
  int64_t modal = 0;
  for (size_t i = 0; i < sorted.size(); ++i) {
    if (i == 0 || *sorted[i] != *sorted[i - 1]) {
      ++result.distinct_orders;
      run = 0;
    }
    modal = std::max(modal, ++run);
  }
  result.modal_order_share = static_cast<double>(modal) / static_cast<double>(n);

  if (n == 1) {
    result.pairwise_order_agreement = 1.0;
    return result;
  }

  const std::vector<int> universe = Universe(orders);
  std::vector<std::vector<int>> positions;
  positions.reserve(orders.size());
  for (const auto& o : orders) positions.push_back(Positions(o, universe));
  const size_t u = universe.size();

  if (AllPermutations(orders, positions, u)) {
    // Every pair of orders compares the same u(u-1)/2 block pairs, so the mean over order pairs
    // equals, summed over block pairs {i, j}, the number of order pairs that agree on it divided
    // by (u(u-1)/2) * (n(n-1)/2). With c orders placing i before j, C(c,2) + C(n-c,2) order pairs
    // agree on {i, j}. O(n u^2) instead of O(n^2 u^2), and exact.
    if (u < 2) {
      result.pairwise_order_agreement = 1.0;
      return result;
    }
    double agreeing = 0;
    for (size_t i = 0; i < u; ++i) {
      for (size_t j = i + 1; j < u; ++j) {
        int64_t before = 0;
        for (const auto& pos : positions) {
          if (pos[i] < pos[j]) ++before;
        }
        agreeing += Choose2(before) + Choose2(n - before);
      }
    }
    const double block_pairs = Choose2(static_cast<int64_t>(u));
    result.pairwise_order_agreement = agreeing / (block_pairs * Choose2(n));
    return result;
  }

  // General case: orders over different actions; each pair on its common block pairs.
  double sum = 0;
  for (int64_t a = 0; a < n; ++a) {
    for (int64_t b = a + 1; b < n; ++b) {
      sum += PairAgreementFromPositions(positions[static_cast<size_t>(a)],
                                        positions[static_cast<size_t>(b)]);
    }
  }
  result.pairwise_order_agreement = sum / Choose2(n);
  return result;
}

}  // namespace robotteam
