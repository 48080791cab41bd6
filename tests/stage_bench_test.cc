// The per-stage scaling benchmark's library (eval/stage_bench.h): its options' checks, the grid it
// runs on a tiny case with the shipped weights, and the shape of its markdown and JSON. Whether a
// stage is fast is the benchmark's to say, never a test's: only the shape and positivity of the
// timings are checked.

#include <gtest/gtest.h>

#include <stdexcept>
#include <string>
#include <vector>

#include "toch/eval/stage_bench.h"

namespace toch::eval {
namespace {

StageBenchOptions Tiny() {
  StageBenchOptions o;
  o.points = {200, 100};
  o.faces = {2000, 1000};
  o.headline_points = 300;
  o.sequences = 1;
  o.max_frames = 8;
  return o;
}

TEST(StageBenchTest, OptionsNameWhatIsWrong) {
  EXPECT_TRUE(StageBenchOptions{}.Validate().ok());
  StageBenchOptions o = Tiny();
  o.faces = {999};
  EXPECT_NE(o.Validate().message().find("faces 999 is outside [1000, 1000000]"), std::string::npos);
  o = Tiny();
  o.points = {0};
  EXPECT_NE(o.Validate().message().find("points 0"), std::string::npos);
  o = Tiny();
  o.max_frames = 2;
  EXPECT_NE(o.Validate().message().find("max_frames 2"), std::string::npos);
  o = Tiny();
  o.sequences = 0;
  EXPECT_FALSE(o.Validate().ok());
}

TEST(StageBenchTest, RunsTheGridAndReportsEveryCellAndStage) {
  filter::RefinerOptions refiner;
  refiner.streaming_weights = std::string(TOCH_SOURCE_DIR) + "/models/streaming/weights.pt";
  const HandSet hands;
  const RayDevice device;
  int calls = 0;
  const StageBenchResult r =
      RunStageBench(hands, device, refiner, Tiny(), [&calls] { ++calls; });
  // N 100, 200, 300 at 2000 triangles, then 1000 triangles at the headline N.
  ASSERT_EQ(r.grid.size(), 4u);
  EXPECT_EQ(calls, StageBenchSteps(Tiny()));
  EXPECT_EQ(r.options.points, (std::vector<int>{100, 200, 300}));
  EXPECT_EQ(r.headline_cell().points, 300);
  EXPECT_EQ(r.headline_cell().target_faces, 2000);
  EXPECT_EQ(&r.Cell(300, 1000), &r.grid.back());
  for (const StageBenchCell& cell : r.grid) {
    EXPECT_EQ(cell.frames, 8u);
    ASSERT_EQ(cell.object_faces.size(), 1u);
    EXPECT_NEAR(cell.object_faces[0], cell.target_faces, 0.05 * cell.target_faces);
    for (const char* stage : {"field", "network", "fit", "total"}) {
      EXPECT_GT(cell.Stage(stage).p50_ms, 0.0) << stage;
      EXPECT_GE(cell.Stage(stage).p99_ms, cell.Stage(stage).p50_ms) << stage;
    }
  }
  EXPECT_THROW(r.Cell(100, 1000), std::out_of_range);

  const nlohmann::json j = StageBenchJson(r);
  for (const char* stage : {"field", "network", "fit", "total"}) {
    EXPECT_EQ(j["stages"][stage]["p50_ms"], r.headline_cell().Stage(stage).p50_ms);
    EXPECT_TRUE(j["stages"][stage].contains("p99_ms"));
  }
  EXPECT_EQ(j["grid"].size(), 4u);
  EXPECT_EQ(j["grid"][0]["points"], 100);
  EXPECT_EQ(j["headline"]["points"], 300);

  const std::string md = StageBenchMarkdown(r);
  for (const char* heading : {"### field", "### network", "### fit", "### total"}) {
    EXPECT_NE(md.find(heading), std::string::npos) << heading;
  }
  EXPECT_NE(md.find("| N (headline) | 300 | 2,000 |"), std::string::npos) << md;
  EXPECT_NE(md.find("| triangles | 300 | 1,000 |"), std::string::npos) << md;
}

}  // namespace
}  // namespace toch::eval
