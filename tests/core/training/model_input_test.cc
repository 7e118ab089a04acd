#include "core/training/model_input.h"

#include <gtest/gtest.h>

namespace robotteam::training {
namespace {

// The cell-feature channels of one state, read back channel by channel.
TEST(ModelInputTest, CellFeaturesSayWhereACellIsWhatIsOpenAndHowFarASweepHasCome) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  const ModelInput input{.cell_features = true};
  EXPECT_EQ(input.extra_channels(), ModelInput::kCellFeatureChannels);
  // Level 0 needs row 0 (5 cells) and (1,0); level 1 needs (0,0). Built: (0,0) and (0,1).
  State state(*Structure::ParseValid(spec, "xxxxx/x..../.....|x..../...../....."));
  state.ApplyUnchecked(0);
  state.ApplyUnchecked(1);
  std::vector<float> x(input.input_size(spec));
  input.Encode(state, {}, x.data());
  const int cells = spec.cell_count();
  auto at = [&](int channel, int level, int row, int col) {
    return x[(spec.type_count() + channel) * cells + level * 15 + row * 5 + col];
  };
  EXPECT_FLOAT_EQ(at(0, 1, 0, 0), 0.5f);   // level 1 of 0..2, scaled to [0, 1]
  EXPECT_FLOAT_EQ(at(1, 0, 2, 0), 1.0f);   // row
  EXPECT_FLOAT_EQ(at(2, 0, 0, 2), 0.5f);   // col
  EXPECT_FLOAT_EQ(at(3, 1, 0, 0), 1.0f);   // supported: (0,0) beneath is built
  EXPECT_FLOAT_EQ(at(3, 1, 0, 2), 0.0f);
  EXPECT_FLOAT_EQ(at(4, 0, 0, 2), 1.0f);   // open: needed, empty, supported
  EXPECT_FLOAT_EQ(at(4, 0, 0, 1), 0.0f);   // built already
  EXPECT_FLOAT_EQ(at(4, 0, 2, 2), 0.0f);   // not part of the structure
  EXPECT_FLOAT_EQ(at(4, 1, 0, 0), 1.0f);
  EXPECT_FLOAT_EQ(at(5, 0, 0, 2), 1.0f);   // before it in its row: (0,0), (0,1) both built
  EXPECT_FLOAT_EQ(at(6, 0, 0, 2), 0.0f);   // after it in its row: none of (0,3), (0,4)
  EXPECT_FLOAT_EQ(at(6, 0, 1, 0), 1.0f);   // nothing needed after (1,0) in row 1
  EXPECT_FLOAT_EQ(at(7, 0, 1, 0), 1.0f);   // before it in its column: (0,0) built
  EXPECT_FLOAT_EQ(at(10, 0, 0, 3), 0.0f);  // rows after row 0 on level 0: (1,0) not built
  EXPECT_FLOAT_EQ(at(11, 0, 0, 2), 2.0f / 3);  // columns before col 2: (1,0) is not built
  EXPECT_FLOAT_EQ(at(13, 1, 0, 0), 2.0f / 6);  // the level beneath: 2 of its 6 cells built
  EXPECT_FLOAT_EQ(at(14, 0, 0, 0), 2.0f / 6);  // this level
  EXPECT_FLOAT_EQ(at(13, 0, 0, 0), 1.0f);      // nothing beneath level 0
}

}  // namespace
}  // namespace robotteam::training
