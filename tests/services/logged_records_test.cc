// Named records with their logs, on real files in a temporary folder: what survives a restart,
// what a waiter sees and when it is woken, and what a damaged file does.
#include "services/common/logged_records.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <future>
#include <thread>

#include "robotteam/v1/trainer.pb.h"
#include "tests/util/temp_dir.h"

namespace robotteam {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;
namespace v1 = robotteam::v1;
using Clock = std::chrono::steady_clock;
using Jobs = server::LoggedRecords<v1::TrainingJob, v1::TrainingProgress>;

server::LoggedRecordsOptions Options(const testing::TempDir& dir, bool persist = true) {
  return {.dir = dir.File("jobs"), .collection = "trainingJobs", .log_extension = ".progress",
          .persist_records = persist};
}

v1::TrainingJob Job(int64_t id, const std::string& request_id = "") {
  v1::TrainingJob job;
  job.set_name("trainingJobs/" + std::to_string(id));
  job.set_state(v1::TrainingJob::QUEUED);
  job.set_client_request_id(request_id);
  return job;
}

v1::TrainingProgress Epoch(int epoch) {
  v1::TrainingProgress p;
  p.set_epoch(epoch);
  return p;
}

std::string Bytes(const fs::path& path) { return server::ReadFile(path).value(); }

TEST(LoggedRecordsTest, RecordsSurviveARestartAsTheirLastChangeLeftThem) {
  testing::TempDir dir;
  {
    Jobs jobs(Options(dir));
    ASSERT_TRUE(jobs.Open().ok());
    EXPECT_EQ(jobs.NextId(), 1);
    for (int id = 1; id <= 3; ++id) ASSERT_TRUE(jobs.Insert(Job(id, "key" + std::to_string(id))).ok());
    EXPECT_TRUE(jobs.Update("trainingJobs/2",
                            [](v1::TrainingJob& j) { j.set_state(v1::TrainingJob::RUNNING); }));
    EXPECT_FALSE(jobs.Update("trainingJobs/9", [](v1::TrainingJob&) { FAIL(); }));
  }
  Jobs again(Options(dir));
  ASSERT_TRUE(again.Open().ok());
  EXPECT_EQ(again.size(), 3u);
  EXPECT_EQ(again.NextId(), 4);
  EXPECT_EQ(again.Get("trainingJobs/2")->state(), v1::TrainingJob::RUNNING);
  EXPECT_EQ(again.Get("trainingJobs/3")->state(), v1::TrainingJob::QUEUED);
  ASSERT_TRUE(again.FindByRequestId("key3").has_value());
  EXPECT_EQ(again.FindByRequestId("key3")->name(), "trainingJobs/3");
  EXPECT_FALSE(again.FindByRequestId("").has_value());
  // A record's log that was never archived is empty and open after the restart.
  EXPECT_EQ(again.LogSize("trainingJobs/2"), 0u);
  EXPECT_TRUE(again.Append("trainingJobs/2", Epoch(1)).ok());
}

TEST(LoggedRecordsTest, BadNamesAndRepeatedIdsAreRefusedNamingThem) {
  testing::TempDir dir;
  Jobs jobs(Options(dir));
  ASSERT_TRUE(jobs.Open().ok());
  ASSERT_TRUE(jobs.Insert(Job(1)).ok());
  Status twice = jobs.Insert(Job(1));
  EXPECT_EQ(twice.code(), StatusCode::kAlreadyExists);
  EXPECT_THAT(twice.message(), HasSubstr("trainingJobs/1 exists"));
  v1::TrainingJob wrong = Job(2);
  wrong.set_name("jobs/2");
  EXPECT_EQ(jobs.Insert(wrong).code(), StatusCode::kInvalidArgument);
  StatusOr<v1::TrainingJob> bad = jobs.Get("trainingJobs/x");
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("name: "));
  StatusOr<v1::TrainingJob> missing = jobs.Get("trainingJobs/5");
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(missing.status().message(), "trainingJobs/5 does not exist");
}

TEST(LoggedRecordsTest, ListPagesNewestFirstAndTrimsCopiesOnly) {
  testing::TempDir dir;
  Jobs jobs(Options(dir));
  ASSERT_TRUE(jobs.Open().ok());
  for (int id = 1; id <= 5; ++id) ASSERT_TRUE(jobs.Insert(Job(id, "k")).ok());
  auto names = [](const std::vector<v1::TrainingJob>& list) {
    std::vector<std::string> out;
    for (const auto& j : list) out.push_back(j.name());
    return out;
  };
  int64_t next = -1;
  auto trim = [](v1::TrainingJob& j) { j.clear_client_request_id(); };
  std::vector<v1::TrainingJob> page = jobs.List(0, 2, &next, trim);
  EXPECT_EQ(names(page), (std::vector<std::string>{"trainingJobs/5", "trainingJobs/4"}));
  EXPECT_EQ(next, 4);
  EXPECT_TRUE(page[0].client_request_id().empty());
  EXPECT_EQ(jobs.Get("trainingJobs/5")->client_request_id(), "k");
  page = jobs.List(next, 2, &next);
  EXPECT_EQ(names(page), (std::vector<std::string>{"trainingJobs/3", "trainingJobs/2"}));
  EXPECT_EQ(next, 2);
  page = jobs.List(next, 2, &next);
  EXPECT_EQ(names(page), (std::vector<std::string>{"trainingJobs/1"}));
  EXPECT_EQ(next, 0);
  // A page that ends exactly at the last record says so.
  page = jobs.List(3, 2, &next);
  EXPECT_EQ(next, 0);
}

TEST(LoggedRecordsTest, AWaiterIsWokenByAnAppendAndAnsweredFalseWhenTheLogCloses) {
  testing::TempDir dir;
  Jobs jobs(Options(dir));
  ASSERT_TRUE(jobs.Open().ok());
  ASSERT_TRUE(jobs.Insert(Job(1)).ok());
  const auto far = Clock::now() + std::chrono::seconds(30);
  auto wait = [&](size_t from) {
    return std::async(std::launch::async, [&jobs, from, far] {
      std::vector<v1::TrainingProgress> entries;
      StatusOr<bool> more = jobs.Wait("trainingJobs/1", from, &entries, far);
      return std::make_pair(more.value(), entries);
    });
  };
  auto first = wait(0);
  std::this_thread::sleep_for(std::chrono::milliseconds(50));  // the waiter blocks meanwhile
  ASSERT_EQ(first.wait_for(std::chrono::seconds(0)), std::future_status::timeout);
  const auto appended = Clock::now();
  ASSERT_TRUE(jobs.Append("trainingJobs/1", Epoch(1)).ok());
  ASSERT_EQ(first.wait_for(std::chrono::seconds(5)), std::future_status::ready);
  EXPECT_LT(Clock::now() - appended, std::chrono::seconds(5));
  auto [more, entries] = first.get();
  EXPECT_TRUE(more);
  ASSERT_EQ(entries.size(), 1u);
  EXPECT_EQ(entries[0].epoch(), 1);

  auto second = wait(1);
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_EQ(second.wait_for(std::chrono::seconds(0)), std::future_status::timeout);
  jobs.Close("trainingJobs/1");
  ASSERT_EQ(second.wait_for(std::chrono::seconds(5)), std::future_status::ready);
  auto [more2, entries2] = second.get();
  EXPECT_FALSE(more2);
  EXPECT_TRUE(entries2.empty());
  // A closed log takes no more entries; what it has is still answered.
  Status late = jobs.Append("trainingJobs/1", Epoch(2));
  EXPECT_EQ(late.code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(late.message(), HasSubstr("closed"));
  std::vector<v1::TrainingProgress> all;
  EXPECT_TRUE(jobs.Wait("trainingJobs/1", 0, &all, far).value());
  EXPECT_EQ(all.size(), 1u);
}

TEST(LoggedRecordsTest, AWaitEndsAtItsDeadlineWithNothingAndShutdownEndsEveryWait) {
  testing::TempDir dir;
  Jobs jobs(Options(dir));
  ASSERT_TRUE(jobs.Open().ok());
  ASSERT_TRUE(jobs.Insert(Job(1)).ok());
  std::vector<v1::TrainingProgress> entries{Epoch(9)};  // cleared by the wait
  const auto start = Clock::now();
  StatusOr<bool> more =
      jobs.Wait("trainingJobs/1", 0, &entries, start + std::chrono::milliseconds(100));
  EXPECT_GE(Clock::now() - start, std::chrono::milliseconds(100));
  ASSERT_TRUE(more.ok());
  EXPECT_TRUE(*more);  // the deadline passed; more may come
  EXPECT_TRUE(entries.empty());
  // No such record: nothing will come.
  EXPECT_FALSE(jobs.Wait("trainingJobs/7", 0, &entries, Clock::now() + std::chrono::hours(1)).value());
  EXPECT_FALSE(jobs.Wait("bad", 0, &entries, Clock::now() + std::chrono::hours(1)).value());

  auto waiter = std::async(std::launch::async, [&] {
    std::vector<v1::TrainingProgress> got;
    return jobs.Wait("trainingJobs/1", 0, &got, Clock::now() + std::chrono::seconds(30)).value();
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  jobs.Shutdown();
  ASSERT_EQ(waiter.wait_for(std::chrono::seconds(5)), std::future_status::ready);
  EXPECT_FALSE(waiter.get());
  // Records still change after a shutdown (a job put back in its queue is written).
  EXPECT_TRUE(jobs.Update("trainingJobs/1",
                          [](v1::TrainingJob& j) { j.set_state(v1::TrainingJob::QUEUED); }));
}

TEST(LoggedRecordsTest, AnArchivedLogIsReadFromItsFileAlsoAfterARestart) {
  testing::TempDir dir;
  const fs::path log = fs::path(dir.File("jobs")) / "1.progress";
  {
    Jobs jobs(Options(dir));
    ASSERT_TRUE(jobs.Open().ok());
    ASSERT_TRUE(jobs.Insert(Job(1)).ok());
    for (int e = 1; e <= 3; ++e) ASSERT_TRUE(jobs.Append("trainingJobs/1", Epoch(e)).ok());
    jobs.Archive("trainingJobs/1");
    ASSERT_TRUE(fs::exists(log));
    EXPECT_EQ(jobs.LogSize("trainingJobs/1"), 3u);
    std::vector<v1::TrainingProgress> rest;
    StatusOr<bool> more = jobs.Wait("trainingJobs/1", 1, &rest, Clock::now());
    ASSERT_TRUE(more.ok());
    EXPECT_FALSE(*more);
    ASSERT_EQ(rest.size(), 2u);
    EXPECT_EQ(rest[0].epoch(), 2);
    EXPECT_EQ(jobs.Append("trainingJobs/1", Epoch(4)).code(), StatusCode::kFailedPrecondition);
  }
  Jobs again(Options(dir));
  ASSERT_TRUE(again.Open().ok());
  std::vector<v1::TrainingProgress> all;
  StatusOr<bool> more = again.Wait("trainingJobs/1", 0, &all, Clock::now() + std::chrono::hours(1));
  ASSERT_TRUE(more.ok()) << more.status().ToString();
  EXPECT_FALSE(*more);  // archived: closed, at once
  ASSERT_EQ(all.size(), 3u);
  EXPECT_EQ(all[2].epoch(), 3);
}

TEST(LoggedRecordsTest, ATruncatedLogIsDataLossNamingTheFileAndTheRecordAndOthersStayReadable) {
  testing::TempDir dir;
  Jobs jobs(Options(dir));
  ASSERT_TRUE(jobs.Open().ok());
  for (int id = 1; id <= 2; ++id) {
    const std::string name = "trainingJobs/" + std::to_string(id);
    ASSERT_TRUE(jobs.Insert(Job(id)).ok());
    for (int e = 1; e <= 3; ++e) ASSERT_TRUE(jobs.Append(name, Epoch(e)).ok());
    jobs.Archive(name);
  }
  const std::string log = (fs::path(dir.File("jobs")) / "1.progress").string();
  fs::resize_file(log, fs::file_size(log) - 1);
  std::vector<v1::TrainingProgress> entries;
  StatusOr<bool> more = jobs.Wait("trainingJobs/1", 0, &entries, Clock::now());
  EXPECT_EQ(more.status().code(), StatusCode::kDataLoss);
  EXPECT_THAT(more.status().message(), HasSubstr(log + ": record 3"));
  EXPECT_THAT(more.status().message(), HasSubstr("truncated"));
  EXPECT_TRUE(entries.empty());  // nothing of a damaged log is made up
  more = jobs.Wait("trainingJobs/2", 0, &entries, Clock::now());
  ASSERT_TRUE(more.ok());
  EXPECT_EQ(entries.size(), 3u);
}

TEST(LoggedRecordsTest, ACorruptRecordFileStopsTheOpenNamingItAndLosesNothingElse) {
  testing::TempDir dir;
  {
    Jobs jobs(Options(dir));
    ASSERT_TRUE(jobs.Open().ok());
    for (int id = 1; id <= 3; ++id) ASSERT_TRUE(jobs.Insert(Job(id)).ok());
  }
  const fs::path folder = dir.File("jobs");
  const std::string one = Bytes(folder / "1.binpb"), three = Bytes(folder / "3.binpb");
  std::ofstream(folder / "2.binpb", std::ios::binary | std::ios::trunc) << "\xff\xff not a record";
  std::ofstream(folder / "3.binpb.tmp") << "an interrupted write";

  Jobs broken(Options(dir));
  Status s = broken.Open();
  EXPECT_EQ(s.code(), StatusCode::kDataLoss);
  EXPECT_THAT(s.message(), HasSubstr((folder / "2.binpb").string()));
  EXPECT_THAT(s.message(), HasSubstr("robotteam.v1.TrainingJob"));
  EXPECT_EQ(broken.size(), 0u);  // all or nothing
  // The other records are untouched on disk; only the interrupted write is gone.
  EXPECT_EQ(Bytes(folder / "1.binpb"), one);
  EXPECT_EQ(Bytes(folder / "3.binpb"), three);
  EXPECT_FALSE(fs::exists(folder / "3.binpb.tmp"));

  // A record under another record's file name, and a file whose name is no id.
  v1::TrainingJob other = Job(7);
  std::ofstream(folder / "2.binpb", std::ios::binary | std::ios::trunc) << other.SerializeAsString();
  s = Jobs(Options(dir)).Open();
  EXPECT_EQ(s.code(), StatusCode::kDataLoss);
  EXPECT_THAT(s.message(), HasSubstr("2.binpb: holds \"trainingJobs/7\", not trainingJobs/2"));
  fs::remove(folder / "2.binpb");
  std::ofstream(folder / "two.binpb") << "";
  s = Jobs(Options(dir)).Open();
  EXPECT_EQ(s.code(), StatusCode::kDataLoss);
  EXPECT_THAT(s.message(), HasSubstr("two.binpb: not a record file"));

  // With the bad file gone, everything else is there.
  fs::remove(folder / "two.binpb");
  Jobs repaired(Options(dir));
  ASSERT_TRUE(repaired.Open().ok());
  EXPECT_EQ(repaired.size(), 2u);
  EXPECT_TRUE(repaired.Get("trainingJobs/1").ok());
  EXPECT_TRUE(repaired.Get("trainingJobs/3").ok());
  EXPECT_EQ(repaired.NextId(), 4);
}

TEST(LoggedRecordsTest, DroppingKeepsTheNewestAndTakesTheFilesAndRequestIdsAlong) {
  testing::TempDir dir;
  Jobs jobs(Options(dir));
  ASSERT_TRUE(jobs.Open().ok());
  const fs::path folder = dir.File("jobs");
  for (int id = 1; id <= 4; ++id) {
    const std::string name = "trainingJobs/" + std::to_string(id);
    ASSERT_TRUE(jobs.Insert(Job(id, "k" + std::to_string(id))).ok());
    ASSERT_TRUE(jobs.Append(name, Epoch(1)).ok());
    jobs.Archive(name);
  }
  ASSERT_TRUE(jobs.Update("trainingJobs/1",
                          [](v1::TrainingJob& j) { j.set_state(v1::TrainingJob::RUNNING); }));
  // Records 1 (running) is not droppable; of 2, 3, 4 the newest one stays.
  std::vector<v1::TrainingJob> dropped = jobs.DropOldest(1, [](const v1::TrainingJob& j) {
    return j.state() != v1::TrainingJob::RUNNING;
  });
  ASSERT_EQ(dropped.size(), 2u);
  EXPECT_EQ(dropped[0].name(), "trainingJobs/2");
  EXPECT_EQ(dropped[1].name(), "trainingJobs/3");
  EXPECT_FALSE(fs::exists(folder / "2.binpb"));
  EXPECT_FALSE(fs::exists(folder / "3.progress"));
  EXPECT_TRUE(fs::exists(folder / "4.progress"));
  EXPECT_FALSE(jobs.FindByRequestId("k2").has_value());
  EXPECT_TRUE(jobs.FindByRequestId("k4").has_value());
  EXPECT_EQ(jobs.Select([](const v1::TrainingJob&) { return true; }),
            (std::vector<std::string>{"trainingJobs/1", "trainingJobs/4"}));
  jobs.Remove("trainingJobs/4");
  EXPECT_FALSE(fs::exists(folder / "4.binpb"));
  EXPECT_EQ(jobs.NextId(), 5);  // ids are not handed out twice
}

TEST(LoggedRecordsTest, RecordsThatDoNotPersistWriteOnlyTheirLogsAndAnOpenClearsAnEarlierRun) {
  testing::TempDir dir;
  const fs::path folder = dir.File("jobs");
  {
    Jobs jobs(Options(dir, /*persist=*/false));
    ASSERT_TRUE(jobs.Open().ok());
    ASSERT_TRUE(jobs.Insert(Job(1)).ok());
    EXPECT_FALSE(fs::exists(folder / "1.binpb"));
    ASSERT_TRUE(jobs.Append("trainingJobs/1", Epoch(1)).ok());
    jobs.Archive("trainingJobs/1");
    EXPECT_TRUE(fs::exists(folder / "1.progress"));
  }
  Jobs next_run(Options(dir, /*persist=*/false));
  ASSERT_TRUE(next_run.Open().ok());
  EXPECT_FALSE(fs::exists(folder / "1.progress"));  // its ids start again at 1
  EXPECT_EQ(next_run.size(), 0u);
}

}  // namespace
}  // namespace robotteam
