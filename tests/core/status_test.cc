#include "core/status.h"

#include <string>

#include <gtest/gtest.h>

namespace robotteam {
namespace {

TEST(StatusTest, DefaultIsOk) {
  Status s;
  EXPECT_TRUE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::kOk);
  EXPECT_EQ(s.ToString(), "OK");
  EXPECT_EQ(s, Status::Ok());
}

TEST(StatusTest, ToStringPutsCodeNameBeforeMessage) {
  EXPECT_EQ(Status::InvalidArgument("bad cell").ToString(), "INVALID_ARGUMENT: bad cell");
  EXPECT_EQ(Status::NotFound("s017").ToString(), "NOT_FOUND: s017");
  EXPECT_EQ(StatusCodeName(StatusCode::kFailedPrecondition), "FAILED_PRECONDITION");
  EXPECT_EQ(StatusCodeName(StatusCode::kUnauthenticated), "UNAUTHENTICATED");
}

TEST(StatusTest, WithContextPrefixesMessageAndKeepsCode) {
  Status s =
      Status::InvalidArgument("cell already filled").WithContext("step 3").WithContext("line 12");
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), "line 12: step 3: cell already filled");
  EXPECT_TRUE(Status::Ok().WithContext("line 1").ok());
  EXPECT_EQ(Status::Ok().WithContext("line 1").message(), "");
}

TEST(StatusTest, EqualityComparesCodeAndMessage) {
  EXPECT_EQ(Status::Internal("x"), Status::Internal("x"));
  EXPECT_FALSE(Status::Internal("x") == Status::Internal("y"));
  EXPECT_FALSE(Status::Internal("x") == Status(StatusCode::kUnknown, "x"));
}

TEST(StatusOrTest, HoldsValueOrError) {
  StatusOr<std::string> v = std::string("abc");
  ASSERT_TRUE(v.ok());
  EXPECT_EQ(*v, "abc");
  EXPECT_EQ(v->size(), 3u);
  StatusOr<std::string> e = Status::NotFound("no such structure");
  EXPECT_FALSE(e.ok());
  EXPECT_EQ(e.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(e.status().message(), "no such structure");
}

TEST(StatusOrTest, MovesValueOut) {
  StatusOr<std::string> v = std::string(100, 'x');
  std::string taken = *std::move(v);
  EXPECT_EQ(taken.size(), 100u);
}

Status FailsAt(int n, int* reached) {
  for (int i = 0; i < 5; ++i) {
    *reached = i;
    RT_RETURN_IF_ERROR(i == n ? Status::Aborted("stop at " + std::to_string(i)) : Status::Ok());
  }
  return Status::Ok();
}

TEST(StatusTest, ReturnIfErrorReturnsFirstError) {
  int reached = -1;
  Status s = FailsAt(2, &reached);
  EXPECT_EQ(s, Status::Aborted("stop at 2"));
  EXPECT_EQ(reached, 2);
  EXPECT_TRUE(FailsAt(9, &reached).ok());
  EXPECT_EQ(reached, 4);
}

}  // namespace
}  // namespace robotteam
