// How much several demonstrations of one structure agree on the order its blocks were placed in.
//
//   std::vector<std::vector<int>> orders = {{3, 1, 2}, {3, 1, 2}, {1, 3, 2}};   // action ids
//   OrderAgreement a = ComputeOrderAgreement(orders);
//   a.demonstrations;             // 3
//   a.distinct_orders;            // 2
//   a.pairwise_order_agreement;   // (1 + 2/3 + 2/3) / 3 = 0.778
//   a.modal_order_share;          // 2/3
//
// The measure. Each demonstration of a structure is an order: the sequence of its action ids, a
// permutation of the structure's blocks (one action per block). For two orders A and B, a block
// pair {p, q} is concordant when A and B place p and q in the same relative order (both p before
// q, or both q before p). The agreement of A and B is the fraction of the block pairs that are
// concordant: 1 when A == B, 0 when B is A reversed, about 0.5 for two unrelated random orders
// (it is (1 + Kendall's tau) / 2). Over n >= 2 demonstrations:
//   - pairwise_order_agreement: the mean agreement over all n(n-1)/2 pairs of demonstrations;
//   - modal_order_share: how many demonstrations follow the most common exact order, divided by n
//     (the paper's "94 % of people followed one pattern" figure, read exactly);
//   - distinct_orders: the number of different exact orders.
// The first says how similar people's orders are even when nobody repeats another exactly; the
// second how many follow one pattern to the letter.
//
// Edge cases, by definition: with one demonstration both figures are 1 (it agrees with itself);
// with none, every field is 0. A structure of one block has no block pairs; two of its orders
// agree fully (1). Orders are expected to be permutations of the same actions (true of valid
// demonstrations of one structure); if they are not, a pair of orders is compared on the block
// pairs that both contain, and agrees fully when fewer than two actions are common. Repeated
// action ids within one order (never in a valid demonstration) count at their first position.
//
// Cost: positions are computed once per order. For n orders of k blocks that are permutations of
// one set (the normal case) the figures take O(n k^2) (counting, per block pair, how many orders
// place it one way); otherwise O(n^2 k^2). Stateless; safe from any thread.
#pragma once

#include <cstdint>
#include <vector>

namespace robotteam {

struct OrderAgreement {
  int64_t demonstrations = 0;
  int64_t distinct_orders = 0;
  double pairwise_order_agreement = 0;
  double modal_order_share = 0;
  friend bool operator==(const OrderAgreement&, const OrderAgreement&) = default;
};

// The figures above for the orders of one structure's demonstrations (action ids, any
// non-negative values; negative ids are ignored).
OrderAgreement ComputeOrderAgreement(const std::vector<std::vector<int>>& orders);

// The agreement of two orders alone: the fraction of their common block pairs placed in the
// same relative order (1 when fewer than two actions are common).
double PairOrderAgreement(const std::vector<int>& a, const std::vector<int>& b);

}  // namespace robotteam
