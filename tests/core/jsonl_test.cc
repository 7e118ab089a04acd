#include "core/jsonl.h"

#include <random>
#include <sstream>
#include <stdexcept>
#include <streambuf>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/generate.h"

namespace robotteam {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

const WorkspaceSpec& Spec() { return WorkspaceSpec::Default(); }

// A canonical line: the interchange example, completed with a valid order.
constexpr const char* kCanonical =
    R"({"structure_id": "s001", "grid": "xx.../...../.....|o..../...../.....", "demonstrator": "p07", )"
    R"("source": "SIMULATOR", "actions": [{"level": 0, "row": 0, "col": 0, "block": "CUBE"}, )"
    R"({"level": 1, "row": 0, "col": 0, "block": "CYLINDER"}, {"level": 0, "row": 0, "col": 1, "block": "CUBE"}]})";

// The same record with a different key order, spacing, an unknown field and a full grid.
constexpr const char* kLoose =
    R"({"actions":[{"block":"CUBE","col":0,"row":0,"level":0,"confidence":0.9},)"
    R"({"level":1,"row":0,"col":0,"block":"CYLINDER"},{"level":0,"row":0,"col":1,"block":"CUBE"}],)"
    R"("source":"SIMULATOR","demonstrator":"p07","grid":"xx.../...../.....|o..../...../.....|...../...../.....",)"
    R"("structure_id":"s001","tablet":{"model":"X","fw":[1,2]}})";

// A one-block record on column `col`, in canonical form.
std::string OneBlockLine(int col, const char* demonstrator = "p01") {
  std::string grid = ".....";
  grid[static_cast<size_t>(col)] = 'x';
  return std::string(R"({"grid": ")") + grid + R"(/...../.....", "demonstrator": ")" +
         demonstrator + R"(", "source": "SYNTHETIC", "actions": [{"level": 0, "row": 0, "col": )" +
         std::to_string(col) + R"(, "block": "CUBE"}]})";
}

TEST(JsonlTest, ParsesCanonicalLine) {
  StatusOr<Demonstration> d = ParseDemonstrationJson(kCanonical, Spec());
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  EXPECT_EQ(d->structure_id, "s001");
  EXPECT_EQ(d->structure.ToText(), "xx.../...../.....|o..../...../.....");
  EXPECT_EQ(d->demonstrator, "p07");
  EXPECT_EQ(d->source, DemoSource::kSimulator);
  ASSERT_EQ(d->actions.size(), 3u);
  EXPECT_EQ(d->actions[1], (Action{Cell{1, 0, 0}, 1}));
}

TEST(JsonlTest, CanonicalLineRoundTripsExactly) {
  StatusOr<Demonstration> d = ParseDemonstrationJson(kCanonical, Spec());
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  EXPECT_EQ(DemonstrationToJson(*d), kCanonical);
}

TEST(JsonlTest, UnknownFieldsAndKeyOrderDoNotMatter) {
  StatusOr<Demonstration> loose = ParseDemonstrationJson(kLoose, Spec());
  ASSERT_TRUE(loose.ok()) << loose.status().ToString();
  StatusOr<Demonstration> canonical = ParseDemonstrationJson(kCanonical, Spec());
  ASSERT_TRUE(canonical.ok());
  EXPECT_EQ(*loose, *canonical);
  EXPECT_EQ(DemonstrationToJson(*loose), kCanonical);
}

TEST(JsonlTest, StructureIdIsOptional) {
  const std::string line = OneBlockLine(2);
  StatusOr<Demonstration> d = ParseDemonstrationJson(line, Spec());
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  EXPECT_EQ(d->structure_id, "");
  EXPECT_EQ(DemonstrationToJson(*d), line);  // written without the key
  StatusOr<Demonstration> with_null = ParseDemonstrationJson(
      R"({"structure_id": null, "grid": "x", "demonstrator": "p", "source": "AR_TABLET", "actions": []})",
      Spec());
  ASSERT_FALSE(with_null.ok());  // null is accepted for structure_id; the grid is what fails here
  EXPECT_THAT(with_null.status().message(), StartsWith("grid: level 0 has 1 row"));
}

TEST(JsonlTest, StringsAreEscapedAndRoundTrip) {
  StatusOr<Demonstration> d = ParseDemonstrationJson(OneBlockLine(0), Spec());
  ASSERT_TRUE(d.ok());
  d->structure_id = "quote\" backslash\\ tab\t nl\n ctl\x01 \xc3\xa9t\xc3\xa9";
  d->demonstrator = "\xe4\xba\xba";
  const std::string json = DemonstrationToJson(*d);
  EXPECT_THAT(json, HasSubstr(R"("structure_id": "quote\" backslash\\ tab\t nl\n ctl\u0001 )"
                              "\xc3\xa9t\xc3\xa9\""));
  EXPECT_EQ(json.find('\n'), std::string::npos);
  StatusOr<Demonstration> back = ParseDemonstrationJson(json, Spec());
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(*back, *d);
}

TEST(JsonlTest, SymbolsThatNeedEscapingSurviveInGrid) {
  StatusOr<WorkspaceSpec> spec = WorkspaceSpec::Create(1, 1, 3, {{"QUOTE", '"'}, {"SLASH", '\\'}});
  ASSERT_TRUE(spec.ok());
  Demonstration d;
  StatusOr<Structure> s = Structure::ParseValid(*spec, "\"\\.");
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  d.structure = *s;
  d.demonstrator = "p";
  d.source = DemoSource::kSynthetic;
  d.actions = {Action{Cell{0, 0, 1}, 1}, Action{Cell{0, 0, 0}, 0}};
  const std::string json = DemonstrationToJson(d);
  EXPECT_THAT(json, HasSubstr(R"("grid": "\"\\.")"));
  StatusOr<Demonstration> back = ParseDemonstrationJson(json, *spec);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(*back, d);
}

// Property: Parse(ToJson(d)) == d and ToJson(Parse(line)) == line, for random demonstrations.
TEST(JsonlPropertyTest, RandomDemonstrationsRoundTrip) {
  for (const WorkspaceSpec* spec : {&WorkspaceSpec::Default(), &WorkspaceSpec::PaperThreeTypes()}) {
    std::mt19937_64 rng(31);
    for (int i = 0; i < 300; ++i) {
      Demonstration d;
      if (i % 3 != 0) d.structure_id = "s" + std::to_string(i);
      d.structure = RandomValidStructure(*spec, rng, 0.5);
      d.demonstrator = "p" + std::to_string(i % 17);
      d.source = static_cast<DemoSource>(1 + i % 3);
      d.actions = RandomValidOrder(d.structure, rng);
      const std::string json = DemonstrationToJson(d);
      StatusOr<Demonstration> back = ParseDemonstrationJson(json, *spec);
      ASSERT_TRUE(back.ok()) << json << ": " << back.status().ToString();
      ASSERT_EQ(*back, d) << json;
      ASSERT_EQ(DemonstrationToJson(*back), json);
    }
  }
}

TEST(JsonlTest, WrittenFileReadsBack) {
  std::vector<Demonstration> written;
  std::mt19937_64 rng(8);
  std::stringstream file;
  JsonlWriter writer(file);
  for (int i = 0; i < 25; ++i) {
    Demonstration d;
    d.structure_id = "s" + std::to_string(i);
    d.structure = RandomValidStructure(Spec(), rng, 0.4);
    d.demonstrator = "p07";
    d.source = DemoSource::kArTablet;
    d.actions = RandomValidOrder(d.structure, rng);
    ASSERT_TRUE(writer.Write(d).ok());
    written.push_back(d);
  }
  EXPECT_EQ(writer.count(), 25);
  JsonlReader reader(file, Spec());
  Demonstration d;
  for (const Demonstration& want : written) {
    StatusOr<bool> more = reader.Next(&d);
    ASSERT_TRUE(more.ok()) << more.status().ToString();
    ASSERT_TRUE(*more);
    EXPECT_EQ(d, want);
  }
  StatusOr<bool> more = reader.Next(&d);
  ASSERT_TRUE(more.ok());
  EXPECT_FALSE(*more);
  EXPECT_EQ(reader.line(), 25);
}

TEST(JsonlTest, BlankLinesAreSkippedButCounted) {
  std::istringstream in("\n" + OneBlockLine(0) + "\n   \n\t\r\n" + OneBlockLine(1) + "\r\n\n");
  JsonlReader reader(in, Spec());
  Demonstration d;
  StatusOr<bool> more = reader.Next(&d);
  ASSERT_TRUE(more.ok() && *more) << more.status().ToString();
  EXPECT_EQ(reader.line(), 2);
  more = reader.Next(&d);
  ASSERT_TRUE(more.ok() && *more) << more.status().ToString();  // CRLF line endings are fine
  EXPECT_EQ(reader.line(), 5);
  EXPECT_EQ(d.actions[0].cell.col, 1);
  more = reader.Next(&d);
  ASSERT_TRUE(more.ok());
  EXPECT_FALSE(*more);
  EXPECT_EQ(reader.line(), 6);
}

TEST(JsonlTest, EmptyInputHasNoRecords) {
  std::istringstream in("");
  JsonlReader reader(in, Spec());
  Demonstration d;
  StatusOr<bool> more = reader.Next(&d);
  ASSERT_TRUE(more.ok());
  EXPECT_FALSE(*more);
  EXPECT_EQ(reader.line(), 0);
}

TEST(JsonlTest, LastLineWithoutNewlineIsRead) {
  std::istringstream in(OneBlockLine(0) + "\n" + OneBlockLine(3));
  JsonlReader reader(in, Spec());
  Demonstration d;
  ASSERT_TRUE(*reader.Next(&d));
  StatusOr<bool> more = reader.Next(&d);
  ASSERT_TRUE(more.ok() && *more);
  EXPECT_EQ(d.actions[0].cell.col, 3);
  EXPECT_FALSE(*reader.Next(&d));
}

TEST(JsonlTest, ReaderErrorNamesLineAndContinuesAfterIt) {
  std::istringstream in(OneBlockLine(0) + "\n\n" + R"({"grid": "x"})" + "\n" + OneBlockLine(4) +
                        "\n");
  JsonlReader reader(in, Spec());
  Demonstration d;
  ASSERT_TRUE(*reader.Next(&d));
  StatusOr<bool> bad = reader.Next(&d);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(bad.status().message(), "line 3: grid: level 0 has 1 row, the workspace has 3");
  StatusOr<bool> more = reader.Next(&d);
  ASSERT_TRUE(more.ok() && *more) << more.status().ToString();
  EXPECT_EQ(reader.line(), 4);
}

// Produces `count` JSONL lines on demand, so the input never exists in memory as a whole.
class GeneratedLines : public std::streambuf {
 public:
  explicit GeneratedLines(int count) : remaining_(count) {}

 protected:
  int_type underflow() override {
    if (remaining_ == 0) return traits_type::eof();
    line_ = OneBlockLine(remaining_ % 5, "gen") + "\n";
    if (remaining_ % 1000 == 0) line_ += "\n";  // a blank line now and then
    --remaining_;
    setg(line_.data(), line_.data(), line_.data() + line_.size());
    return traits_type::to_int_type(line_[0]);
  }

 private:
  int remaining_;
  std::string line_;
};

TEST(JsonlTest, StreamsHundredThousandLines) {
  GeneratedLines source(100000);
  std::istream in(&source);
  JsonlReader reader(in, Spec());
  Demonstration d;
  int records = 0;
  for (;;) {
    StatusOr<bool> more = reader.Next(&d);
    ASSERT_TRUE(more.ok()) << more.status().ToString();
    if (!*more) break;
    ++records;
  }
  EXPECT_EQ(records, 100000);
  EXPECT_EQ(reader.line(), 100100);  // 100 blank lines in between
  EXPECT_EQ(d.demonstrator, "gen");
}

// A stream whose source fails mid-way (as a disk or pipe error would).
class FailingBuf : public std::streambuf {
 protected:
  int_type underflow() override { throw std::runtime_error("device error"); }
};

TEST(JsonlTest, ReadFailureIsDataLoss) {
  FailingBuf buf;
  std::istream in(&buf);
  JsonlReader reader(in, Spec());
  Demonstration d;
  StatusOr<bool> more = reader.Next(&d);
  ASSERT_FALSE(more.ok());
  EXPECT_EQ(more.status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(more.status().message(), "line 1: read error");
}

TEST(JsonlTest, WriteFailureIsReported) {
  std::ostringstream out;
  out.setstate(std::ios::badbit);
  JsonlWriter writer(out);
  StatusOr<Demonstration> d = ParseDemonstrationJson(kCanonical, Spec());
  ASSERT_TRUE(d.ok());
  Status s = writer.Write(*d);
  EXPECT_EQ(s.code(), StatusCode::kUnavailable);
  EXPECT_EQ(s.message(), "record 1: writing failed");
  EXPECT_EQ(writer.count(), 0);
}

// Every import error, with line and (for actions) step, through the reader.
struct ErrorCase {
  std::string line;
  std::string message;  // the whole message after "line 3: "
  friend void PrintTo(const ErrorCase& c, std::ostream* os) { *os << c.line; }
};

class JsonlErrorTest : public ::testing::TestWithParam<ErrorCase> {};

TEST_P(JsonlErrorTest, NamesLineAndStep) {
  std::istringstream in(OneBlockLine(0) + "\n\n" + GetParam().line + "\n");
  JsonlReader reader(in, Spec());
  Demonstration d;
  ASSERT_TRUE(*reader.Next(&d));
  StatusOr<bool> more = reader.Next(&d);
  ASSERT_FALSE(more.ok()) << GetParam().line;
  EXPECT_EQ(more.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(more.status().message(), "line 3: " + GetParam().message);
  // The parser alone gives the same without the line.
  StatusOr<Demonstration> direct = ParseDemonstrationJson(GetParam().line, Spec());
  ASSERT_FALSE(direct.ok());
  EXPECT_EQ(direct.status().message(), GetParam().message);
}

// A valid record with one field's JSON replaced.
std::string With(const std::string& field, const std::string& value) {
  std::string grid = R"("xx.../...../.....|o..../...../.....")";
  std::string demonstrator = R"("p07")";
  std::string source = R"("SIMULATOR")";
  std::string actions =
      R"([{"level": 0, "row": 0, "col": 0, "block": "CUBE"}, {"level": 1, "row": 0, "col": 0, "block": "CYLINDER"}, )"
      R"({"level": 0, "row": 0, "col": 1, "block": "CUBE"}])";
  std::string structure_id = R"("s1")";
  std::string* slot = field == "grid"           ? &grid
                      : field == "demonstrator" ? &demonstrator
                      : field == "source"       ? &source
                      : field == "actions"      ? &actions
                                                : &structure_id;
  *slot = value;
  std::string out = "{";
  auto add = [&out](const char* key, const std::string& v) {
    if (v.empty()) return;  // empty means: leave the field out
    if (out.size() > 1) out += ", ";
    out += std::string("\"") + key + "\": " + v;
  };
  add("structure_id", structure_id);
  add("grid", grid);
  add("demonstrator", demonstrator);
  add("source", source);
  add("actions", actions);
  return out + "}";
}

// The actions array with step 2 replaced.
std::string Step2(const std::string& action) {
  return R"([{"level": 0, "row": 0, "col": 0, "block": "CUBE"}, )" + action +
         R"(, {"level": 0, "row": 0, "col": 1, "block": "CUBE"}])";
}

TEST(JsonlTest, AnErrorQuotesAtMostAFewHundredCharactersOfAHugeToken) {
  const std::string line = R"({"grid": )" + std::string(1 << 20, '7') + "E9}";
  StatusOr<Demonstration> d = ParseDemonstrationJson(line, Spec());
  ASSERT_FALSE(d.ok());
  EXPECT_TRUE(d.status().message().starts_with("not valid JSON: number overflow parsing '777"))
      << d.status().message().substr(0, 100);
  EXPECT_LT(d.status().message().size(), 400u);
  EXPECT_TRUE(d.status().message().ends_with("..."));
}

INSTANTIATE_TEST_SUITE_P(
    All, JsonlErrorTest,
    ::testing::Values(
        ErrorCase{
            R"({"grid": "xx)",
            "not valid JSON: parse error at line 1, column 13: syntax error while parsing value - "
            "invalid string: missing closing quote; last read: '\"xx'"},
        // nlohmann reports a number beyond a double's range as out_of_range, not parse_error;
        // found by fuzz_jsonl (tests/fuzz/regressions/jsonl/number_beyond_double).
        ErrorCase{R"({"grid": 1E4444442})",
                  "not valid JSON: number overflow parsing '1E4444442'"},
        ErrorCase{"[1, 2]", "expected a JSON object, got array"},
        ErrorCase{"42", "expected a JSON object, got 42"},
        ErrorCase{With("grid", ""), "missing field \"grid\""},
        ErrorCase{With("grid", "12"), "field \"grid\": expected a string, got 12"},
        ErrorCase{With("grid", "null"), "field \"grid\": expected a string, got null"},
        ErrorCase{With("grid", R"("xx.q./...../.....")"),
                  "grid: character 3 (level 0, row 0, col 3): unknown block symbol 'q' (expected "
                  "'.', 'x' or 'o')"},
        ErrorCase{With("grid", R"("")"), "grid: empty text"},
        ErrorCase{With("grid", R"("xx.../...../.....|..o../...../.....")"),
                  "grid: CYLINDER at (level 1, row 0, col 2) has nothing beneath it"},
        ErrorCase{With("grid", R"("...../...../.....")"), "grid: the structure has no blocks"},
        ErrorCase{With("structure_id", "7"), "field \"structure_id\": expected a string, got 7"},
        ErrorCase{With("demonstrator", ""), "missing field \"demonstrator\""},
        ErrorCase{With("demonstrator", R"("")"), "field \"demonstrator\": must not be empty"},
        ErrorCase{With("demonstrator", "[]"),
                  "field \"demonstrator\": expected a string, got array"},
        ErrorCase{With("source", ""), "missing field \"source\""},
        ErrorCase{With("source", R"("TABLET")"),
                  "field \"source\": unknown source \"TABLET\" (expected AR_TABLET, SIMULATOR or "
                  "SYNTHETIC)"},
        ErrorCase{With("source", R"("UNSPECIFIED")"),
                  "field \"source\": unknown source \"UNSPECIFIED\" (expected AR_TABLET, SIMULATOR "
                  "or SYNTHETIC)"},
        ErrorCase{With("source", "2"), "field \"source\": expected a string, got 2"},
        ErrorCase{With("actions", ""), "missing field \"actions\""},
        ErrorCase{With("actions", "{}"), "field \"actions\": expected an array, got object"},
        ErrorCase{With("actions", "[]"), "the demonstration has no actions"},
        ErrorCase{With("actions", Step2("\"CUBE\"")), "step 2: expected an object, got string"},
        ErrorCase{With("actions", Step2(R"({"row": 0, "col": 0, "block": "CYLINDER"})")),
                  "step 2: missing field \"level\""},
        ErrorCase{With("actions", Step2(R"({"level": 1, "col": 0, "block": "CYLINDER"})")),
                  "step 2: missing field \"row\""},
        ErrorCase{With("actions", Step2(R"({"level": 1, "row": 0, "block": "CYLINDER"})")),
                  "step 2: missing field \"col\""},
        ErrorCase{With("actions", Step2(R"({"level": 1, "row": 0, "col": 0})")),
                  "step 2: missing field \"block\""},
        ErrorCase{
            With("actions", Step2(R"({"level": 1, "row": 7, "col": 0, "block": "CYLINDER"})")),
            "step 2: field \"row\": 7 is outside 0..2"},
        ErrorCase{
            With("actions", Step2(R"({"level": -1, "row": 0, "col": 0, "block": "CYLINDER"})")),
            "step 2: field \"level\": -1 is outside 0..2"},
        ErrorCase{
            With("actions", Step2(R"({"level": 1, "row": 0, "col": 5, "block": "CYLINDER"})")),
            "step 2: field \"col\": 5 is outside 0..4"},
        ErrorCase{
            With(
                "actions",
                Step2(
                    R"({"level": 1, "row": 0, "col": 18446744073709551615, "block": "CYLINDER"})")),
            "step 2: field \"col\": 18446744073709551615 is outside 0..4"},
        ErrorCase{
            With("actions", Step2(R"({"level": 1.0, "row": 0, "col": 0, "block": "CYLINDER"})")),
            "step 2: field \"level\": expected an integer, got 1.0"},
        ErrorCase{
            With("actions", Step2(R"({"level": "1", "row": 0, "col": 0, "block": "CYLINDER"})")),
            "step 2: field \"level\": expected an integer, got string"},
        ErrorCase{With("actions", Step2(R"({"level": 1, "row": 0, "col": 0, "block": "SPHERE"})")),
                  "step 2: field \"block\": unknown block \"SPHERE\" (expected CUBE or CYLINDER)"},
        ErrorCase{With("actions", Step2(R"({"level": 1, "row": 0, "col": 0, "block": 1})")),
                  "step 2: field \"block\": expected a string, got 1"},
        ErrorCase{With("actions", Step2(R"({"level": 1, "row": 0, "col": 0, "block": "CUBE"})")),
                  "step 2: CUBE at (level 1, row 0, col 0): the structure needs a CYLINDER there"},
        ErrorCase{With("actions", Step2(R"({"level": 0, "row": 0, "col": 0, "block": "CUBE"})")),
                  "step 2: CUBE at (level 0, row 0, col 0): the cell is already filled"},
        ErrorCase{With("actions", Step2(R"({"level": 0, "row": 2, "col": 2, "block": "CUBE"})")),
                  "step 2: CUBE at (level 0, row 2, col 2): the structure has no block there"},
        ErrorCase{With("actions", R"([{"level": 1, "row": 0, "col": 0, "block": "CYLINDER"}])"),
                  "step 1: CYLINDER at (level 1, row 0, col 0): nothing beneath it yet"},
        ErrorCase{With("actions", R"([{"level": 0, "row": 0, "col": 0, "block": "CUBE"}])"),
                  "after step 1 the structure is incomplete: 2 blocks missing, first CUBE at "
                  "(level 0, row 0, col 1)"}));

// The brief's example: a bad step deep into a long file.
TEST(JsonlTest, ErrorOnLineTwelveStepFour) {
  std::string input;
  for (int i = 0; i < 11; ++i) input += OneBlockLine(i % 5) + "\n";
  input +=
      R"({"grid": "xxxx./...../.....", "demonstrator": "p", "source": "AR_TABLET", "actions": [)"
      R"({"level": 0, "row": 0, "col": 0, "block": "CUBE"}, {"level": 0, "row": 0, "col": 1, "block": "CUBE"}, )"
      R"({"level": 0, "row": 0, "col": 2, "block": "CUBE"}, {"level": 0, "row": 0, "col": 2, "block": "CUBE"}]})"
      "\n";
  std::istringstream in(input);
  JsonlReader reader(in, Spec());
  Demonstration d;
  StatusOr<bool> more = true;
  int records = 0;
  while ((more = reader.Next(&d)).ok() && *more) ++records;
  EXPECT_EQ(records, 11);
  ASSERT_FALSE(more.ok());
  EXPECT_EQ(more.status().message(),
            "line 12: step 4: CUBE at (level 0, row 0, col 2): the cell is already filled");
}

TEST(JsonlTest, ThreeTypeSpecAcceptsPrism) {
  const std::string line =
      R"({"grid": "v..../...../.....", "demonstrator": "p", "source": "AR_TABLET", )"
      R"("actions": [{"level": 0, "row": 0, "col": 0, "block": "PRISM"}]})";
  StatusOr<Demonstration> d = ParseDemonstrationJson(line, WorkspaceSpec::PaperThreeTypes());
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  EXPECT_EQ(d->actions[0].block, 2);
  EXPECT_EQ(DemonstrationToJson(*d), line);
  StatusOr<Demonstration> two = ParseDemonstrationJson(line, Spec());
  ASSERT_FALSE(two.ok());
  EXPECT_THAT(two.status().message(), StartsWith("grid: character 0 (level 0, row 0, col 0)"));
}

}  // namespace
}  // namespace robotteam
