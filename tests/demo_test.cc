// `toch demo` end to end, short: the summary, the captures of its run over loopback ZeroMQ and
// the pictures it writes, read back.

#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>

namespace toch {
namespace {

namespace fs = std::filesystem;

/// Runs `toch demo` with `args` and returns its exit status and its standard output.
std::pair<int, std::string> RunDemo(const std::string& args) {
  const std::string line = std::string(TOCH_BIN) + " demo " + args + " 2>/dev/null";
  std::FILE* pipe = ::popen(line.c_str(), "r");
  if (pipe == nullptr) return {-1, ""};
  std::string out;
  std::array<char, 4096> buffer;
  while (std::fgets(buffer.data(), buffer.size(), pipe) != nullptr) out += buffer.data();
  return {::pclose(pipe), out};
}

/// The number of messages in a `.tochcap` file (docs/RECORDING.md), read independently of the
/// library: the magic, then `[u32 length][u8 kind][u32 crc32][payload]` records. -1 when the
/// file is missing, has another magic or ends inside a record.
long CountCapturedMessages(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (bytes.compare(0, 8, "TOCHCAP\n") != 0) return -1;
  long count = 0;
  std::size_t offset = 8;
  while (offset < bytes.size()) {
    if (offset + 9 > bytes.size()) return -1;
    std::uint32_t length = 0;
    for (int b = 3; b >= 0; --b)
      length = (length << 8) | static_cast<unsigned char>(bytes[offset + b]);
    if (offset + 9 + length > bytes.size()) return -1;
    count += bytes[offset + 4] == 'M';
    offset += 9 + length;
  }
  return count;
}

bool IsFiniteNumber(const nlohmann::json& v) {
  return v.is_number() && std::isfinite(v.get<double>());
}

class DemoTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    out_ = new fs::path(fs::path(::testing::TempDir()) /
                        ("toch_demo_test_" + std::to_string(::getpid())));
    fs::remove_all(*out_);
    const std::string source = TOCH_SOURCE_DIR;
    result_ = new std::pair<int, std::string>(
        RunDemo("--out " + out_->string() + " --frames 4 --pictures 2 --weights " + source +
                "/models/streaming/weights.pt --config " + source + "/configs/live.yaml"));
  }
  static void TearDownTestSuite() {
    fs::remove_all(*out_);
    delete out_;
    delete result_;
  }
  static fs::path* out_;
  static std::pair<int, std::string>* result_;
};

fs::path* DemoTest::out_ = nullptr;
std::pair<int, std::string>* DemoTest::result_ = nullptr;

TEST_F(DemoTest, WritesASummaryWithFiniteQualityAndLatency) {
  ASSERT_EQ(result_->first, 0) << result_->second;
  const fs::path path = *out_ / "summary.json";
  ASSERT_TRUE(fs::is_regular_file(path));
  std::ifstream in(path);
  const nlohmann::json summary = nlohmann::json::parse(in);
  for (const char* hand : {"raw", "refined"}) {
    for (const char* metric : {"mpjpe_mm", "iv_cm3", "ciou_pct", "pen_mm"}) {
      const nlohmann::json& v = summary.at("quality").at(hand).at(metric);
      EXPECT_TRUE(IsFiniteNumber(v)) << hand << " " << metric << ": " << v;
      if (v.is_number()) {
        EXPECT_GE(v.get<double>(), 0.0) << hand << " " << metric;
      }
    }
  }
  // Noise B is more than 5 mm. A frame whose fit ran past its budget goes out as the tracker's,
  // so the refined hand is better than the raw one when most frames went out refined (a loaded
  // machine may degrade many), and never worse by much.
  const double raw = summary["quality"]["raw"]["mpjpe_mm"].get<double>();
  const double refined = summary["quality"]["refined"]["mpjpe_mm"].get<double>();
  const int frames = summary.at("sequence").at("frames").get<int>();
  EXPECT_GT(raw, 5.0);
  EXPECT_LT(refined, raw + 1.0);
  if (summary.at("statuses").value("refined", 0) > frames / 2) {
    EXPECT_LT(refined, raw);
  }
  EXPECT_GT(frames, 30);
  for (const char* stage : {"field", "network", "fit", "total"}) {
    const nlohmann::json& s = summary.at("latency_ms").at(stage);
    ASSERT_TRUE(IsFiniteNumber(s.at("p50"))) << stage;
    ASSERT_TRUE(IsFiniteNumber(s.at("p99"))) << stage;
    EXPECT_GT(s["p50"].get<double>(), 0.0) << stage;
    EXPECT_GE(s["p99"].get<double>(), s["p50"].get<double>()) << stage;
    EXPECT_LE(s.at("frames").get<int>(), frames) << stage;
  }
  EXPECT_EQ(summary["latency_ms"]["total"]["frames"].get<int>(), frames);
  // End to end: each refined message received after its frame, on this machine's clock (the
  // frame as its recorder received it, which may be a little after the refiner did: no bound by
  // the refiner's own total holds).
  const nlohmann::json& e2e = summary.at("latency_ms").at("end_to_end");
  ASSERT_TRUE(IsFiniteNumber(e2e.at("p50")));
  ASSERT_TRUE(IsFiniteNumber(e2e.at("p99")));
  EXPECT_GT(e2e["p50"].get<double>(), 0.0);
  EXPECT_GE(e2e["p99"].get<double>(), e2e["p50"].get<double>());
  EXPECT_EQ(e2e.at("frames").get<int>(), frames);
}

TEST_F(DemoTest, RefinedEveryFrameOverTheWire) {
  ASSERT_EQ(result_->first, 0) << result_->second;
  std::ifstream in(*out_ / "summary.json");
  const nlohmann::json summary = nlohmann::json::parse(in);
  const int frames = summary.at("sequence").at("frames").get<int>();
  const nlohmann::json& wire = summary.at("wire");
  EXPECT_EQ(wire.at("frames_captured").get<int>(), frames);
  EXPECT_EQ(wire.at("refined_captured").get<int>(), frames);
  EXPECT_NE(wire.at("frames_endpoint").get<std::string>(),
            wire.at("refined_endpoint").get<std::string>());
  EXPECT_EQ(wire["frames_endpoint"].get<std::string>().rfind("tcp://127.0.0.1:", 0), 0u);
  // The captures on disk hold what the summary counts: one refined message per frame sent.
  EXPECT_EQ(CountCapturedMessages(*out_ / "wire" / "frames.tochcap"), frames);
  EXPECT_EQ(CountCapturedMessages(*out_ / "wire" / "refined.tochcap"), frames);
  EXPECT_TRUE(fs::is_regular_file(*out_ / "wire" / "grasp.tochrec"));
  int statuses = 0;
  for (const auto& [status, count] : summary.at("statuses").items()) statuses += count.get<int>();
  EXPECT_EQ(statuses, frames);
}

TEST_F(DemoTest, WritesPicturesThatDecodeAndShowSomething) {
  ASSERT_EQ(result_->first, 0) << result_->second;
  for (const char* name : {"grasp_frames.png", "contact_map.png", "latency_cdf.png"}) {
    const fs::path path = *out_ / name;
    EXPECT_NE(result_->second.find("wrote " + path.string()), std::string::npos)
        << name << " is not printed:\n"
        << result_->second;
    const cv::Mat image = cv::imread(path.string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(image.empty()) << path;
    EXPECT_GE(image.cols, 400) << name;
    EXPECT_GE(image.rows, 300) << name;
    // Not blank: a tenth of the pixels at least are drawn, and they vary.
    int drawn = 0;
    for (auto it = image.begin<cv::Vec3b>(); it != image.end<cv::Vec3b>(); ++it) {
      drawn += (*it)[0] < 245 || (*it)[1] < 245 || (*it)[2] < 245;
    }
    EXPECT_GT(drawn, static_cast<int>(image.total() / 20)) << name;
    cv::Scalar mean, stddev;
    cv::meanStdDev(image, mean, stddev);
    EXPECT_GT(stddev[0] + stddev[1] + stddev[2], 30.0) << name;
  }
  // The grasp picture shows the hand (skin: red above green above blue) and contact markers
  // (green well above red and blue).
  const cv::Mat grasp = cv::imread((*out_ / "grasp_frames.png").string(), cv::IMREAD_COLOR);
  int skin = 0, marker = 0;
  for (auto it = grasp.begin<cv::Vec3b>(); it != grasp.end<cv::Vec3b>(); ++it) {
    const int b = (*it)[0], g = (*it)[1], r = (*it)[2];
    skin += r > g + 25 && g > b + 15;
    marker += g > r + 60 && g > b + 60;
  }
  EXPECT_GT(skin, 2000);
  EXPECT_GT(marker, 50);
}

}  // namespace
}  // namespace toch
