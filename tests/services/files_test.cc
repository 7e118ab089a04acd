// Durable files: record logs round-trip, and a damaged or missing one is an error naming it.
#include "services/common/files.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "robotteam/v1/trainer.pb.h"
#include "tests/util/temp_dir.h"

namespace robotteam {
namespace {

using ::testing::HasSubstr;
namespace v1 = robotteam::v1;

std::vector<v1::TrainingProgress> SomeRecords(int n) {
  std::vector<v1::TrainingProgress> records(n);
  for (int i = 0; i < n; ++i) {
    records[i].set_epoch(i + 1);
    records[i].set_train_loss(0.5 / (i + 1));
    // Every other record past 127 bytes, so that its size takes two varint bytes.
    records[i].set_job(std::string(150 * (i % 2), 'x'));
  }
  records[0].Clear();  // an empty message is a record of size 0
  return records;
}

TEST(RecordFileTest, RecordsRoundTripInOrder) {
  testing::TempDir dir;
  const std::vector<v1::TrainingProgress> records = SomeRecords(5);
  ASSERT_TRUE(server::WriteRecordsAtomically(dir.File("log"), records).ok());
  EXPECT_FALSE(std::filesystem::exists(dir.File("log.tmp")));
  auto back = server::ReadRecords<v1::TrainingProgress>(dir.File("log"));
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  ASSERT_EQ(back->size(), records.size());
  for (size_t i = 0; i < records.size(); ++i) {
    EXPECT_EQ((*back)[i].SerializeAsString(), records[i].SerializeAsString()) << i;
  }
}

TEST(RecordFileTest, NoRecordsIsAnEmptyFile) {
  testing::TempDir dir;
  ASSERT_TRUE(server::WriteRecordsAtomically(dir.File("log"),
                                             std::vector<v1::TrainingProgress>{})
                  .ok());
  auto back = server::ReadRecords<v1::TrainingProgress>(dir.File("log"));
  ASSERT_TRUE(back.ok());
  EXPECT_TRUE(back->empty());
}

TEST(RecordFileTest, ATruncatedFileNamesTheFileTheRecordAndTheByte) {
  testing::TempDir dir;
  const std::vector<v1::TrainingProgress> records = SomeRecords(3);
  ASSERT_TRUE(server::WriteRecordsAtomically(dir.File("log"), records).ok());
  std::filesystem::resize_file(dir.File("log"), std::filesystem::file_size(dir.File("log")) - 1);
  auto back = server::ReadRecords<v1::TrainingProgress>(dir.File("log"));
  EXPECT_EQ(back.status().code(), StatusCode::kDataLoss);
  const size_t third = 1 + (records[1].ByteSizeLong() + 2);  // record 1 is empty: 1 byte
  EXPECT_THAT(back.status().message(), HasSubstr(dir.File("log") + ": record 3"));
  EXPECT_THAT(back.status().message(), HasSubstr("at byte " + std::to_string(third)));
  EXPECT_THAT(back.status().message(), HasSubstr("truncated"));
}

TEST(RecordFileTest, AnUnparsableRecordIsDataLoss) {
  testing::TempDir dir;
  std::ofstream(dir.File("log"), std::ios::binary) << '\x02' << '\xff' << '\xff';
  auto back = server::ReadRecords<v1::TrainingProgress>(dir.File("log"));
  EXPECT_EQ(back.status().code(), StatusCode::kDataLoss);
  EXPECT_THAT(back.status().message(), HasSubstr("record 1"));
  EXPECT_THAT(back.status().message(), HasSubstr("robotteam.v1.TrainingProgress"));
}

TEST(RecordFileTest, AMissingFileIsNotFound) {
  testing::TempDir dir;
  auto back = server::ReadRecords<v1::TrainingProgress>(dir.File("none"));
  EXPECT_EQ(back.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(back.status().message(), HasSubstr(dir.File("none")));
}

}  // namespace
}  // namespace robotteam
