#include "core/synth/dataset.h"

#include <cstdio>
#include <fstream>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/jsonl.h"
#include "core/replay.h"

namespace robotteam::synth {
namespace {

SynthConfig Small(uint64_t seed = 1) {
  SynthConfig c;
  c.structures = 40;
  c.test_structures = 10;
  c.demonstrators = 12;
  c.demos_per_structure = 3;
  c.seed = seed;
  return c;
}

TEST(SynthDatasetTest, DefaultConfigHasThePapersShape) {
  const SynthDataset data = GenerateDataset(WorkspaceSpec::Default(), SynthConfig{});
  EXPECT_EQ(data.train_structures.size(), 300u);
  EXPECT_EQ(data.test_structures.size(), 50u);
  EXPECT_EQ(data.people.size(), 50u);
  EXPECT_EQ(data.train.size(), 900u);
  EXPECT_EQ(data.test.size(), 150u);
  int patternless = 0;
  for (const auto* set : {&data.train_structures, &data.test_structures}) {
    for (const GeneratedStructure& g : *set) patternless += g.patterned ? 0 : 1;
  }
  EXPECT_EQ(patternless, 70);  // 20 % of 350
}

TEST(SynthDatasetTest, TrainAndTestStructuresAreDisjoint) {
  const SynthDataset data = GenerateDataset(WorkspaceSpec::Default(), Small());
  std::set<std::string> train;
  for (const GeneratedStructure& g : data.train_structures) train.insert(g.structure.ToText());
  EXPECT_EQ(train.size(), 40u);
  for (const GeneratedStructure& g : data.test_structures) {
    EXPECT_EQ(train.count(g.structure.ToText()), 0u) << g.structure.ToText();
  }
  std::set<std::string> train_demo_grids, test_demo_grids;
  for (const Demonstration& d : data.train) train_demo_grids.insert(d.structure.ToText());
  for (const Demonstration& d : data.test) test_demo_grids.insert(d.structure.ToText());
  for (const std::string& g : test_demo_grids) EXPECT_EQ(train_demo_grids.count(g), 0u);
}

TEST(SynthDatasetTest, DemonstrationsAreLabelledAndValid) {
  const SynthDataset data = GenerateDataset(WorkspaceSpec::Default(), Small());
  std::set<std::string> names;
  for (const Demonstrator& p : data.people) names.insert(p.name());
  ASSERT_EQ(data.train.size(), 120u);
  ASSERT_EQ(data.test.size(), 30u);
  for (size_t i = 0; i < data.train.size(); ++i) {
    const Demonstration& d = data.train[i];
    EXPECT_EQ(d.structure_id, StructureId(static_cast<int>(i / 3)));
    EXPECT_EQ(d.structure, data.train_structures[i / 3].structure);
  }
  for (size_t i = 0; i < data.test.size(); ++i) {
    EXPECT_EQ(data.test[i].structure_id, StructureId(40 + static_cast<int>(i / 3)));
    EXPECT_EQ(data.test[i].structure, data.test_structures[i / 3].structure);
  }
  EXPECT_EQ(data.train.front().structure_id, "s001");
  EXPECT_EQ(data.test.front().structure_id, "s041");
  for (const auto* set : {&data.train, &data.test}) {
    for (const Demonstration& d : *set) {
      EXPECT_EQ(d.source, DemoSource::kSynthetic);
      EXPECT_EQ(names.count(d.demonstrator), 1u) << d.demonstrator;
      EXPECT_TRUE(ValidateDemonstration(d).ok()) << ValidateDemonstration(d).ToString();
    }
  }
}

TEST(SynthDatasetTest, SameSeedSameDataDifferentSeedDifferentData) {
  const SynthDataset a = GenerateDataset(WorkspaceSpec::Default(), Small(9));
  const SynthDataset b = GenerateDataset(WorkspaceSpec::Default(), Small(9));
  const SynthDataset c = GenerateDataset(WorkspaceSpec::Default(), Small(10));
  EXPECT_EQ(a.train, b.train);
  EXPECT_EQ(a.test, b.test);
  EXPECT_NE(a.train, c.train);
}

TEST(SynthDatasetTest, WrittenJsonlReReadsIdentically) {
  const SynthDataset data = GenerateDataset(WorkspaceSpec::Default(), Small());
  const std::string path = ::testing::TempDir() + "/synth_dataset_test.jsonl";
  ASSERT_TRUE(WriteJsonl(data.train, path).ok());
  std::ifstream in(path);
  JsonlReader reader(in, WorkspaceSpec::Default());
  std::vector<Demonstration> back;
  Demonstration d;
  for (;;) {
    StatusOr<bool> more = reader.Next(&d);
    ASSERT_TRUE(more.ok()) << more.status().ToString();
    if (!*more) break;
    back.push_back(d);
  }
  EXPECT_EQ(back, data.train);
  std::remove(path.c_str());
}

TEST(SynthDatasetTest, WriteJsonlReportsAnUnwritablePath) {
  const Status s = WriteJsonl({}, "/nonexistent-dir/x/demos.jsonl");
  EXPECT_EQ(s.code(), StatusCode::kUnavailable);
  EXPECT_NE(s.message().find("cannot open /nonexistent-dir/x/demos.jsonl"), std::string::npos);
}

TEST(SynthDatasetTest, EmptyCountsGiveEmptySets) {
  SynthConfig c = Small();
  c.demonstrators = 0;
  EXPECT_TRUE(GenerateDataset(WorkspaceSpec::Default(), c).train.empty());
  c = Small();
  c.test_structures = -5;
  const SynthDataset data = GenerateDataset(WorkspaceSpec::Default(), c);
  EXPECT_TRUE(data.test.empty());
  EXPECT_EQ(data.train.size(), 120u);
}

TEST(SynthDatasetTest, StructureIdsAreZeroPaddedAndOneBased) {
  EXPECT_EQ(StructureId(0), "s001");
  EXPECT_EQ(StructureId(16), "s017");
  EXPECT_EQ(StructureId(349), "s350");
  EXPECT_EQ(StructureId(1234), "s1235");
}

}  // namespace
}  // namespace robotteam::synth
