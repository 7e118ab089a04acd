// Structures: idempotent create, validation, filters, paging, delete.
#include <set>

#include "tests/storage/store_fixture.h"

namespace robotteam::storage::testing {
namespace {

using ::testing::HasSubstr;

const WorkspaceSpec& kSpec = WorkspaceSpec::Default();

TEST_P(StoreTest, CreateStructureIsIdempotentOnAnIdenticalGrid) {
  const Structure s = MustParse(kSpec, "xxx../...../.....|o..../...../.....");
  StatusOr<StructureRecord> first = store_->CreateStructure("default", s, "s001");
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  EXPECT_EQ(first->label, "s001");
  EXPECT_EQ(first->block_count, 4);
  EXPECT_EQ(first->structure, s);
  EXPECT_EQ(first->demonstration_count, 0);
  EXPECT_EQ(first->create_time_ms, clock_ms_.load());

  StatusOr<StructureRecord> again = store_->CreateStructure("default", s, "another label");
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->id, first->id);
  EXPECT_EQ(again->label, "s001");  // the first label stays

  StatusOr<StructureRecord> other =
      store_->CreateStructure("default", MustParse(kSpec, "x..../...../....."), "s002");
  ASSERT_TRUE(other.ok());
  EXPECT_NE(other->id, first->id);
  EXPECT_EQ(CountStructures(), 2);

  StatusOr<StructureRecord> got = store_->GetStructure(first->id);
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->structure, s);
  EXPECT_EQ(got->workspace_id, "default");
}

TEST_P(StoreTest, InvalidStructureIsRefusedWithTheReason) {
  EXPECT_EQ(store_->CreateStructure("default", Structure(kSpec), "").status(),
            Status::InvalidArgument("structure: the structure has no blocks"));
  EXPECT_EQ(
      store_
          ->CreateStructure("default", MustParse(kSpec, "x..../...../.....|.o.../...../....."), "")
          .status(),
      Status::InvalidArgument(
          "structure: CYLINDER at (level 1, row 0, col 1) has nothing beneath it"));
  EXPECT_EQ(CountStructures(), 0);
}

TEST_P(StoreTest, StructureOfAnotherWorkspaceSpecIsRefused) {
  const Structure paper = MustParse(WorkspaceSpec::PaperThreeTypes(), "v..../...../.....");
  StatusOr<StructureRecord> r = store_->CreateStructure("default", paper, "");
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("wrong workspace: the structure is in a "));
  EXPECT_TRUE(store_->CreateStructure("paper3", paper, "").ok());
  EXPECT_EQ(store_->CreateStructure("nope", paper, "").status(),
            Status::NotFound("workspace \"nope\" not found"));
  EXPECT_EQ(store_->GetStructure(999).status(), Status::NotFound("structure 999 not found"));
}

TEST_P(StoreTest, ListStructuresFiltersByDemonstrationsAndBlockCount) {
  // Two blocks with a demonstration, three blocks with none, four blocks with one.
  ASSERT_TRUE(store_->SubmitDemonstration("default", MakeDemo("xx.../...../....."), "").ok());
  ASSERT_TRUE(
      store_->CreateStructure("default", MustParse(kSpec, "xxx../...../....."), "three").ok());
  ASSERT_TRUE(store_->SubmitDemonstration("default", MakeDemo("xxxx./...../....."), "").ok());

  auto blocks = [&](StructureFilter f) {
    std::vector<int> out;
    StatusOr<PageResult<StructureRecord>> page = store_->ListStructures(f, Page{});
    EXPECT_TRUE(page.ok()) << page.status().ToString();
    if (!page.ok()) return out;
    EXPECT_EQ(page->total, static_cast<int64_t>(page->items.size()));
    for (const StructureRecord& r : page->items) out.push_back(r.block_count);
    return out;
  };
  StructureFilter f;
  EXPECT_EQ(blocks(f), (std::vector<int>{2, 3, 4}));
  f.presence = StructureFilter::Presence::kWith;
  EXPECT_EQ(blocks(f), (std::vector<int>{2, 4}));
  f.presence = StructureFilter::Presence::kWithout;
  EXPECT_EQ(blocks(f), (std::vector<int>{3}));
  f.presence = StructureFilter::Presence::kAll;
  f.min_blocks = 3;
  EXPECT_EQ(blocks(f), (std::vector<int>{3, 4}));
  f.max_blocks = 3;
  EXPECT_EQ(blocks(f), (std::vector<int>{3}));
  f.min_blocks = 0;
  EXPECT_EQ(blocks(f), (std::vector<int>{2, 3}));
  f.workspace_id = "paper3";
  EXPECT_EQ(blocks(f), (std::vector<int>{}));

  StatusOr<PageResult<StructureRecord>> with = store_->ListStructures(StructureFilter{}, Page{});
  ASSERT_TRUE(with.ok());
  EXPECT_EQ(with->items[0].demonstration_count, 1);
  EXPECT_EQ(with->items[1].demonstration_count, 0);
}

TEST_P(StoreTest, PagingOver120StructuresReturnsEachOnce) {
  for (int i = 0; i < 120; ++i) {
    ASSERT_TRUE(store_->CreateStructure("default", MustParse(kSpec, NthGrid(i)), "").ok());
  }
  std::set<int64_t> seen;
  std::vector<size_t> sizes;
  Page page{50, 0};
  for (;;) {
    StatusOr<PageResult<StructureRecord>> r = store_->ListStructures(StructureFilter{}, page);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_EQ(r->total, 120);
    sizes.push_back(r->items.size());
    for (const StructureRecord& s : r->items) EXPECT_TRUE(seen.insert(s.id).second) << s.id;
    if (r->next_after_id == 0) break;
    EXPECT_EQ(r->next_after_id, r->items.back().id);
    page.after_id = r->next_after_id;
  }
  EXPECT_EQ(seen.size(), 120u);
  EXPECT_EQ(sizes, (std::vector<size_t>{50, 50, 20}));

  // Page sizes are clamped: 0 means 50, 5000 means 1000.
  StatusOr<PageResult<StructureRecord>> defaulted =
      store_->ListStructures(StructureFilter{}, Page{0, 0});
  ASSERT_TRUE(defaulted.ok());
  EXPECT_EQ(defaulted->items.size(), 50u);
  StatusOr<PageResult<StructureRecord>> big =
      store_->ListStructures(StructureFilter{}, Page{5000, 0});
  ASSERT_TRUE(big.ok());
  EXPECT_EQ(big->items.size(), 120u);
  EXPECT_EQ(big->next_after_id, 0);
}

TEST_P(StoreTest, DeleteStructureIsRefusedWithDemonstrationsUnlessForced) {
  StatusOr<SubmitResult> a =
      store_->SubmitDemonstration("default", MakeDemo("xx.../...../....."), "");
  ASSERT_TRUE(a.ok());
  ASSERT_TRUE(store_->SubmitDemonstration("default", MakeDemo("xx.../...../....."), "").ok());
  const int64_t id = a->record.structure_id;

  EXPECT_EQ(store_->DeleteStructure(id, false),
            Status::FailedPrecondition("structure " + std::to_string(id) +
                                       " has 2 demonstrations; delete them first or force"));
  EXPECT_EQ(CountAll(), 2);
  EXPECT_TRUE(store_->DeleteStructure(id, true).ok());
  EXPECT_EQ(CountAll(), 0);
  EXPECT_EQ(store_->GetStructure(id).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->DeleteStructure(id, true),
            Status::NotFound("structure " + std::to_string(id) + " not found"));

  // Without demonstrations no force is needed.
  StatusOr<StructureRecord> lone =
      store_->CreateStructure("default", MustParse(kSpec, "x..../...../....."), "");
  ASSERT_TRUE(lone.ok());
  EXPECT_TRUE(store_->DeleteStructure(lone->id, false).ok());
}

}  // namespace
}  // namespace robotteam::storage::testing
