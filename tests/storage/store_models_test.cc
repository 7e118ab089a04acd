// The model registry.
#include "core/sha256.h"
#include "tests/storage/store_fixture.h"

namespace robotteam::storage::testing {
namespace {

using ::testing::HasSubstr;

ModelRecord Meta(const std::string& artifact, const std::string& job = "job-1") {
  ModelRecord m;
  m.workspace_id = "default";
  m.training_job = job;
  m.metrics = std::string("\x08\x01\x00\x10", 4);  // opaque bytes, NUL included
  m.architecture = "conv3d";
  m.artifact_sha256 = Sha256Hex(artifact);
  return m;
}

TEST_P(StoreTest, PutModelStoresItAndItsArtifact) {
  const std::string artifact = std::string("weights\0\x01\x02", 10) + std::string(100000, 'w');
  StatusOr<ModelRecord> put = store_->PutModel(Meta(artifact), artifact, false);
  ASSERT_TRUE(put.ok()) << put.status().ToString();
  EXPECT_EQ(put->version, 1);
  EXPECT_FALSE(put->production);
  EXPECT_EQ(put->artifact_size, static_cast<int64_t>(artifact.size()));
  EXPECT_EQ(put->create_time_ms, clock_ms_.load());

  StatusOr<ModelRecord> got = store_->GetModel(put->version);
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  EXPECT_EQ(got->metrics, Meta(artifact).metrics);
  EXPECT_EQ(got->architecture, "conv3d");
  EXPECT_EQ(got->training_job, "job-1");
  EXPECT_EQ(got->artifact_sha256, Sha256Hex(artifact));
  StatusOr<std::string> bytes = store_->ReadArtifact(put->version);
  ASSERT_TRUE(bytes.ok());
  EXPECT_EQ(*bytes, artifact);
  EXPECT_EQ(store_->GetModel(9).status(), Status::NotFound("model version 9 not found"));
  EXPECT_EQ(store_->ReadArtifact(9).status(), Status::NotFound("model version 9 not found"));
}

TEST_P(StoreTest, PutModelRefusesAChecksumOrSizeMismatch) {
  ModelRecord meta = Meta("abc");
  StatusOr<ModelRecord> r = store_->PutModel(meta, "abd", false);
  EXPECT_EQ(r.status(), Status::InvalidArgument(
                            "artifact checksum mismatch: the record says \"" + Sha256Hex("abc") +
                            "\", the artifact's SHA-256 is " + Sha256Hex("abd")));
  meta.artifact_size = 4;
  EXPECT_EQ(store_->PutModel(meta, "abc", false).status(),
            Status::InvalidArgument(
                "artifact size mismatch: the record says 4, the artifact has 3 bytes"));
  meta.artifact_size = 0;
  meta.workspace_id = "nope";
  EXPECT_EQ(store_->PutModel(meta, "abc", false).status().code(), StatusCode::kNotFound);
  StatusOr<PageResult<ModelRecord>> list = store_->ListModels("default", Page{});
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list->total, 0);
}

TEST_P(StoreTest, RepeatedUploadOfAJobsArtifactStoresOneVersion) {
  // A trainer that lost the answer to its upload sends it again: one version, promoted if asked.
  const std::string artifact = "the same weights";
  StatusOr<ModelRecord> first = store_->PutModel(Meta(artifact), artifact, false);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  StatusOr<ModelRecord> again = store_->PutModel(Meta(artifact), artifact, true);
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_EQ(again->version, first->version);
  EXPECT_TRUE(again->production);
  // Another job's model with the same bytes, and a job's new artifact, are new versions.
  EXPECT_EQ(store_->PutModel(Meta(artifact, "job-2"), artifact, false)->version, 2);
  EXPECT_EQ(store_->PutModel(Meta("other weights"), "other weights", false)->version, 3);
  StatusOr<PageResult<ModelRecord>> list = store_->ListModels("default", Page{});
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list->total, 3);
}

TEST_P(StoreTest, NoProductionModelBeforeAnyIsPromoted) {
  EXPECT_EQ(store_->GetProductionModel("default").status(),
            Status::NotFound("no production model for workspace \"default\""));
  ASSERT_TRUE(store_->PutModel(Meta("a"), "a", false).ok());
  EXPECT_EQ(store_->GetProductionModel("").status(),
            Status::NotFound("no production model for workspace \"default\""));
  EXPECT_EQ(store_->GetProductionModel("nope").status(),
            Status::NotFound("workspace \"nope\" not found"));
}

TEST_P(StoreTest, PromoteLeavesExactlyOneProductionModelPerWorkspace) {
  auto production_versions = [&](const std::string& workspace) {
    std::vector<int64_t> out;
    StatusOr<PageResult<ModelRecord>> list = store_->ListModels(workspace, Page{});
    EXPECT_TRUE(list.ok());
    if (!list.ok()) return out;
    for (const ModelRecord& m : list->items) {
      if (m.production) out.push_back(m.version);
    }
    return out;
  };
  StatusOr<ModelRecord> v1 = store_->PutModel(Meta("1"), "1", true);
  ASSERT_TRUE(v1.ok());
  EXPECT_TRUE(v1->production);
  EXPECT_EQ(v1->promote_time_ms, clock_ms_.load());
  StatusOr<ModelRecord> v2 = store_->PutModel(Meta("2"), "2", false);
  ASSERT_TRUE(v2.ok());
  ModelRecord paper_meta = Meta("p");
  paper_meta.workspace_id = "paper3";
  StatusOr<ModelRecord> p1 = store_->PutModel(paper_meta, "p", true);
  ASSERT_TRUE(p1.ok());
  EXPECT_EQ(production_versions("default"), (std::vector<int64_t>{v1->version}));

  clock_ms_ += 500;
  StatusOr<ModelRecord> promoted = store_->PromoteModel(v2->version);
  ASSERT_TRUE(promoted.ok()) << promoted.status().ToString();
  EXPECT_TRUE(promoted->production);
  EXPECT_EQ(promoted->promote_time_ms, clock_ms_.load());
  EXPECT_EQ(production_versions("default"), (std::vector<int64_t>{v2->version}));
  StatusOr<ModelRecord> production = store_->GetProductionModel("default");
  ASSERT_TRUE(production.ok());
  EXPECT_EQ(production->version, v2->version);
  // The other workspace keeps its own.
  EXPECT_EQ(production_versions("paper3"), (std::vector<int64_t>{p1->version}));

  // Promoting again changes nothing; putting with promote moves production.
  clock_ms_ += 500;
  StatusOr<ModelRecord> same = store_->PromoteModel(v2->version);
  ASSERT_TRUE(same.ok());
  EXPECT_EQ(same->promote_time_ms, promoted->promote_time_ms);
  StatusOr<ModelRecord> v4 = store_->PutModel(Meta("4"), "4", true);
  ASSERT_TRUE(v4.ok());
  EXPECT_EQ(production_versions("default"), (std::vector<int64_t>{v4->version}));
  StatusOr<ModelRecord> old = store_->GetModel(v1->version);
  ASSERT_TRUE(old.ok());
  EXPECT_FALSE(old->production);
  EXPECT_EQ(old->promote_time_ms, v1->promote_time_ms);  // when it was last promoted
  EXPECT_EQ(store_->PromoteModel(99).status(), Status::NotFound("model version 99 not found"));
}

TEST_P(StoreTest, ListModelsPagesInVersionOrder) {
  for (int i = 0; i < 5; ++i) {
    const std::string a = "artifact " + std::to_string(i);
    ASSERT_TRUE(store_->PutModel(Meta(a), a, false).ok());
  }
  StatusOr<PageResult<ModelRecord>> first = store_->ListModels("default", Page{2, 0});
  ASSERT_TRUE(first.ok());
  ASSERT_EQ(first->items.size(), 2u);
  EXPECT_EQ(first->items[0].version, 1);
  EXPECT_EQ(first->total, 5);
  EXPECT_EQ(first->next_after_id, 2);
  StatusOr<PageResult<ModelRecord>> rest = store_->ListModels("default", Page{10, 2});
  ASSERT_TRUE(rest.ok());
  ASSERT_EQ(rest->items.size(), 3u);
  EXPECT_EQ(rest->items[2].version, 5);
  EXPECT_EQ(rest->next_after_id, 0);
}

TEST_P(StoreTest, DamagedArtifactIsReportedAsDataLoss) {
  ASSERT_TRUE(store_->PutModel(Meta("good"), "good", false).ok());
  RawExec(backend() == Backend::kPostgres
              ? "UPDATE models SET artifact = '\\x00'::bytea WHERE version = 1"
              : "UPDATE models SET artifact = x'00' WHERE version = 1");
  EXPECT_EQ(store_->ReadArtifact(1).status(),
            Status::DataLoss("model version 1: artifact checksum mismatch"));
}

}  // namespace
}  // namespace robotteam::storage::testing
