// The rasteriser, the camera and the charts of toch::viz, on scenes whose pictures are known in
// closed form.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "toch/core/primitives.h"
#include "toch/viz/camera.h"
#include "toch/viz/chart.h"
#include "toch/viz/grasp_view.h"
#include "toch/viz/render.h"

namespace toch::viz {
namespace {

constexpr double kPi = 3.14159265358979323846;
const Bgr kBackground(255, 255, 255);

/// Pixels whose colour differs from the background.
int CoveredPixels(const cv::Mat& image) {
  cv::Mat mask;
  cv::inRange(image, cv::Scalar(255, 255, 255), cv::Scalar(255, 255, 255), mask);
  return image.rows * image.cols - cv::countNonZero(mask);
}

/// A camera on +z looking at the origin with +y up.
LookAtCamera FrontCamera(double distance, double fov = 0.6) {
  LookAtCamera c;
  c.eye = Vec3d(0.0, 0.0, distance);
  c.target = Vec3d::Zero();
  c.up = Vec3d::UnitY();
  c.vertical_fov_rad = fov;
  return c;
}

/// One triangle facing +z at height `z`, covering the square `[-h, h]^2` with its twin.
Mesh Square(double h, double z) {
  Mesh m;
  m.vertices.resize(4, 3);
  m.vertices << -h, -h, z, h, -h, z, h, h, z, -h, h, z;
  m.vertices = m.vertices.cast<float>();
  m.faces.resize(2, 3);
  m.faces << 0, 1, 2, 0, 2, 3;
  return m;
}

TEST(LookAtCamera, MapsTargetOntoTheAxisAndUpToMinusY) {
  LookAtCamera c = FrontCamera(2.0);
  c.eye = Vec3d(1.0, 2.0, 3.0);
  c.target = Vec3d(0.5, -1.0, 0.0);
  c.up = Vec3d::UnitZ();
  const Eigen::Isometry3d T = c.T_camera_world();
  const Vec3d t = T * c.target;
  EXPECT_NEAR(t.x(), 0.0, 1e-12);
  EXPECT_NEAR(t.y(), 0.0, 1e-12);
  EXPECT_NEAR(t.z(), (c.target - c.eye).norm(), 1e-12);
  EXPECT_LT((T.linear() * Vec3d::UnitZ()).y(), 0.0);  // up in the world is up in the image
  EXPECT_NEAR(T.linear().determinant(), 1.0, 1e-12);
}

TEST(LookAtCamera, RejectsDegenerateSetups) {
  LookAtCamera c = FrontCamera(1.0);
  c.up = Vec3d::UnitZ();  // parallel to the view
  EXPECT_THROW(c.T_camera_world(), std::invalid_argument);
  c = FrontCamera(1.0);
  c.eye = c.target;
  EXPECT_THROW(c.T_camera_world(), std::invalid_argument);
  c = FrontCamera(1.0, 0.0);
  EXPECT_THROW(c.T_camera_world(), std::invalid_argument);
}

TEST(FrameLookAt, KeepsEveryPointInsideTheFilledPart) {
  Points3f points(5, 3);
  points << 0, 0, 0, 0.3f, 0.1f, 0, -0.1f, 0.2f, 0.05f, 0.2f, -0.2f, -0.1f, 0, 0, 0.3f;
  constexpr int kW = 320, kH = 200;
  constexpr double kFill = 0.8;
  const LookAtCamera camera =
      FrameLookAt(points, Vec3d(1.0, -0.5, -1.0), Vec3d::UnitZ(), double(kW) / kH, kFill);
  Canvas canvas(kW, kH, camera, kBackground, 1);
  double max_u = 0, max_v = 0;
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    const auto q = canvas.Project(points.row(i).transpose().cast<double>());
    ASSERT_TRUE(q.has_value());
    max_u = std::max(max_u, std::abs(q->x() - 0.5 * kW) / (0.5 * kW));
    max_v = std::max(max_v, std::abs(q->y() - 0.5 * kH) / (0.5 * kH));
  }
  EXPECT_LE(max_u, kFill + 1e-6);
  EXPECT_LE(max_v, kFill + 1e-6);
  // Tight: one of the two extents reaches the fill, give or take the centring under perspective.
  EXPECT_GT(std::max(max_u, max_v), 0.9 * kFill);
}

TEST(Canvas, SphereSilhouetteHasTheAreaOfItsProjectedDisc) {
  constexpr double kRadius = 0.05, kDistance = 0.4, kFov = 0.5;
  constexpr int kSize = 400;
  const Mesh sphere = MakeSphere(static_cast<float>(kRadius), 96, 192);
  Canvas canvas(kSize, kSize, FrontCamera(kDistance, kFov), kBackground, 1);
  canvas.DrawMesh(sphere.vertices, sphere.faces, MeshColours::Uniform(Bgr(200, 0, 0)));
  // A sphere on the axis projects to a disc of angular radius asin(R / D).
  const double focal = 0.5 * kSize / std::tan(0.5 * kFov);
  const double r_px = focal * std::tan(std::asin(kRadius / kDistance));
  const double expected = kPi * r_px * r_px;
  EXPECT_NEAR(CoveredPixels(canvas.Image()), expected, 0.015 * expected);
  // The depth at the centre is the sphere's nearest point.
  EXPECT_NEAR(canvas.depth().at<float>(kSize / 2, kSize / 2), kDistance - kRadius, 2e-4);
}

TEST(Canvas, SupersampledSilhouetteKeepsItsArea) {
  constexpr int kSize = 200;
  const Mesh sphere = MakeSphere(0.05f, 64, 128);
  Canvas sharp(kSize, kSize, FrontCamera(0.4), kBackground, 1);
  Canvas smooth(kSize, kSize, FrontCamera(0.4), kBackground, 4);
  for (Canvas* c : {&sharp, &smooth}) {
    c->DrawMesh(sphere.vertices, sphere.faces, MeshColours::Uniform(Bgr(0, 0, 0)));
  }
  // Coverage as the mean darkness: anti-aliased edges count by their fraction.
  auto coverage = [](const cv::Mat& image) {
    cv::Mat grey;
    cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
    return (255.0 * grey.total() - cv::sum(grey)[0]) / 255.0;
  };
  EXPECT_EQ(smooth.Image().cols, kSize);
  EXPECT_NEAR(coverage(smooth.Image()), coverage(sharp.Image()), 0.01 * coverage(sharp.Image()));
}

TEST(Canvas, NearerSurfaceOccludesWhateverTheOrder) {
  const Mesh near = Square(0.05, 0.1), far = Square(0.1, -0.1);
  const Bgr red(0, 0, 255), blue(255, 0, 0);
  Light flat;
  flat.ambient = 1.0;
  flat.diffuse = 0.0;
  for (bool near_first : {true, false}) {
    Canvas canvas(100, 100, FrontCamera(1.0), kBackground, 1, flat);
    if (near_first) canvas.DrawMesh(near.vertices, near.faces, MeshColours::Uniform(red));
    canvas.DrawMesh(far.vertices, far.faces, MeshColours::Uniform(blue));
    if (!near_first) canvas.DrawMesh(near.vertices, near.faces, MeshColours::Uniform(red));
    const cv::Mat image = canvas.Image();
    EXPECT_EQ(image.at<Bgr>(50, 50), red) << "near first: " << near_first;
    // Beside the near square only the far one is seen.
    const int outside = 50 + static_cast<int>(std::lround(0.5 * 100 / std::tan(0.3) * 0.075 / 1.1));
    EXPECT_EQ(image.at<Bgr>(50, outside), blue) << "near first: " << near_first;
  }
}

TEST(Canvas, ColoursLandOnTheirFacesAndVertices) {
  const Mesh square = Square(0.1, 0.0);
  Light flat;
  flat.ambient = 1.0;
  flat.diffuse = 0.0;
  const Bgr green(0, 255, 0), magenta(255, 0, 255);
  {
    // Face 0 is below the diagonal from (-h, -h) to (h, h): the image's lower right (y is down).
    Canvas canvas(100, 100, FrontCamera(1.0), kBackground, 1, flat);
    canvas.DrawMesh(square.vertices, square.faces, MeshColours::PerFace({green, magenta}));
    const cv::Mat image = canvas.Image();
    EXPECT_EQ(image.at<Bgr>(60, 60), green);
    EXPECT_EQ(image.at<Bgr>(40, 40), magenta);
  }
  {
    // Vertex colours interpolate: black on the left edge, white on the right.
    Canvas canvas(100, 100, FrontCamera(1.0), Bgr(0, 0, 255), 1, flat);
    const Bgr black(0, 0, 0), white(255, 255, 255);
    canvas.DrawMesh(square.vertices, square.faces,
                    MeshColours::PerVertex({black, white, white, black}));
    const cv::Mat image = canvas.Image();
    EXPECT_NEAR(image.at<Bgr>(50, 50)[0], 127.5, 6.0);
    EXPECT_LT(image.at<Bgr>(50, 35)[1], 80);
    EXPECT_GT(image.at<Bgr>(50, 65)[1], 175);
  }
}

TEST(Canvas, LambertShadingFollowsTheLight) {
  const Mesh square = Square(0.1, 0.0);
  Light light;
  light.ambient = 0.2;
  light.diffuse = 0.8;
  const Bgr grey(200, 200, 200);
  light.direction_camera = Vec3d(0.0, 0.0, -1.0);  // from the camera: the square faces it
  Canvas lit(50, 50, FrontCamera(1.0), kBackground, 1, light);
  lit.DrawMesh(square.vertices, square.faces, MeshColours::Uniform(grey));
  EXPECT_EQ(lit.Image().at<Bgr>(25, 25), grey);
  light.direction_camera = Vec3d(1.0, 0.0, 0.0);  // grazing: ambient only
  Canvas grazing(50, 50, FrontCamera(1.0), kBackground, 1, light);
  grazing.DrawMesh(square.vertices, square.faces, MeshColours::Uniform(grey));
  EXPECT_EQ(grazing.Image().at<Bgr>(25, 25), Bgr(40, 40, 40));
}

TEST(Canvas, TranslucentMeshBlendsOverWhatIsBehind) {
  const Mesh back = Square(0.1, -0.1), front = Square(0.05, 0.1);
  Light flat;
  flat.ambient = 1.0;
  flat.diffuse = 0.0;
  Canvas canvas(100, 100, FrontCamera(1.0), kBackground, 1, flat);
  canvas.DrawMesh(back.vertices, back.faces, MeshColours::Uniform(Bgr(0, 0, 200)));
  canvas.DrawMesh(front.vertices, front.faces, MeshColours::Uniform(Bgr(200, 0, 0)),
                  MeshStyle{0.25});
  EXPECT_EQ(canvas.Image().at<Bgr>(50, 50), Bgr(50, 0, 150));
  EXPECT_THROW(
      canvas.DrawMesh(back.vertices, back.faces, MeshColours::Uniform(Bgr()), MeshStyle{0.0}),
      std::invalid_argument);
}

TEST(Canvas, MarkersLandAtTheirProjectionAndRespectDepth) {
  const Mesh wall = Square(0.2, 0.0);
  Light flat;
  flat.ambient = 1.0;
  flat.diffuse = 0.0;
  Canvas canvas(100, 100, FrontCamera(1.0), kBackground, 1, flat);
  canvas.DrawMesh(wall.vertices, wall.faces, MeshColours::Uniform(Bgr(100, 100, 100)));
  Points3f points(2, 3);
  points << 0.05f, 0.05f, 0.001f,  // on the wall, upper right in the image
      -0.05f, -0.05f, -0.05f;      // behind it, lower left
  MarkerStyle style;
  style.fill = Bgr(0, 255, 0);
  style.outline.reset();
  style.radius_px = 2.0;
  style.depth_tolerance_m = 0.005;
  canvas.DrawMarkers(points, style);
  const auto q = canvas.Project(points.row(0).transpose().cast<double>());
  ASSERT_TRUE(q.has_value());
  EXPECT_GT(q->x(), 50.0);
  EXPECT_LT(q->y(), 50.0);
  const cv::Mat image = canvas.Image();
  EXPECT_EQ(image.at<Bgr>(static_cast<int>(q->y()), static_cast<int>(q->x())), style.fill);
  const auto hidden = canvas.Project(points.row(1).transpose().cast<double>());
  EXPECT_EQ(image.at<Bgr>(static_cast<int>(hidden->y()), static_cast<int>(hidden->x())),
            Bgr(100, 100, 100));
}

TEST(Canvas, RejectsBadInput) {
  const Mesh square = Square(0.1, 0.0);
  EXPECT_THROW(Canvas(0, 10, FrontCamera(1.0)), std::invalid_argument);
  EXPECT_THROW(Canvas(10, 10, FrontCamera(1.0), kBackground, 9), std::invalid_argument);
  Canvas canvas(10, 10, FrontCamera(1.0));
  EXPECT_THROW(canvas.DrawMesh(square.vertices, square.faces, MeshColours::PerVertex({Bgr()})),
               std::invalid_argument);
  Faces bad = square.faces;
  bad(0, 0) = 7;
  EXPECT_THROW(canvas.DrawMesh(square.vertices, bad, MeshColours::Uniform(Bgr())),
               std::invalid_argument);
}

TEST(GraspView, ShowsPenetrationThroughTheObjectAndMarksContacts) {
  // A small sphere "hand" half inside a larger sphere "object", seen from the hand's side.
  Mesh object = MakeSphere(0.05f, 48, 96);
  Mesh hand = MakeSphere(0.02f, 24, 48);
  hand.vertices.col(0).array() += 0.05f;
  std::vector<bool> inside(static_cast<std::size_t>(hand.num_vertices()));
  for (int i = 0; i < hand.num_vertices(); ++i) inside[i] = hand.vertices.row(i).norm() < 0.05f;
  Points3f contacts(1, 3);
  contacts << 0.05f, 0.0f, 0.0f;
  const std::vector<LookAtCamera> cameras = GraspCameras(object, hand, Vec3d::UnitZ(), 1.0, 2);
  ASSERT_EQ(cameras.size(), 2u);
  GraspStyle style;
  const cv::Mat image = RenderGrasp(object, hand, inside, contacts, cameras[0], 200, 200, style);
  ASSERT_EQ(image.rows, 200);
  // Red (penetration, seen through the translucent object) shows, and the contact's green too.
  int red = 0, green = 0;
  for (auto it = image.begin<Bgr>(); it != image.end<Bgr>(); ++it) {
    const int b = (*it)[0], g = (*it)[1], r = (*it)[2];
    red += r > std::max(b, g) + 50;
    green += g > std::max(b, r) + 60;
  }
  EXPECT_GT(red, 30);
  EXPECT_GT(green, 10);
  // Both views frame the scene: the picture is neither empty nor filled.
  const int covered = CoveredPixels(image);
  EXPECT_GT(covered, 200 * 200 / 10);
  EXPECT_LT(covered, 200 * 200 * 9 / 10);
  EXPECT_THROW(RenderGrasp(object, hand, {true}, contacts, cameras[0], 50, 50),
               std::invalid_argument);
}

TEST(Chart, NiceCeilAndNumbers) {
  EXPECT_DOUBLE_EQ(NiceCeil(0.7), 1.0);
  EXPECT_DOUBLE_EQ(NiceCeil(1.3), 2.0);
  EXPECT_DOUBLE_EQ(NiceCeil(2.2), 2.5);
  EXPECT_DOUBLE_EQ(NiceCeil(40.0), 50.0);
  EXPECT_EQ(FormatNumber(0.0123456), "0.0123");
}

TEST(Chart, CdfCurveRisesFromLeftToRight) {
  cv::Mat panel(300, 500, CV_8UC3);
  const cv::Scalar blue(200, 60, 20);
  DrawCdfChart(panel, {{"total", {1.0, 2.0, 4.0, 8.0}, blue}}, "latency", "ms");
  // The curve's pixels: it starts at the bottom on the left and ends at the top on the right (the
  // legend's sample line lies above the plot's bottom).
  cv::Mat mask;
  cv::inRange(panel, blue - cv::Scalar(30, 30, 20), blue + cv::Scalar(30, 30, 30), mask);
  std::vector<cv::Point> pixels;
  cv::findNonZero(mask, pixels);
  ASSERT_GT(pixels.size(), 50u);
  const auto top =
      *std::min_element(pixels.begin(), pixels.end(), [](auto a, auto b) { return a.y < b.y; });
  const auto bottom =
      *std::max_element(pixels.begin(), pixels.end(), [](auto a, auto b) { return a.y < b.y; });
  EXPECT_GT(top.x, bottom.x + 100);
  EXPECT_GT(bottom.y, top.y + 150);
  EXPECT_THROW(DrawCdfChart(panel, {{"bad", {0.0}, blue}}, "t", "x"), std::invalid_argument);
}

TEST(Chart, LogHistogramCountsFractionsPerLogarithmicBin) {
  const std::vector<double> h = LogHistogram({1.0, 1.5, 10.0, 300.0, 1e6}, 0.0, 3.0, 1);
  ASSERT_EQ(h.size(), 3u);
  EXPECT_DOUBLE_EQ(h[0], 0.4);  // 1 and 1.5
  EXPECT_DOUBLE_EQ(h[1], 0.2);  // 10
  EXPECT_DOUBLE_EQ(h[2], 0.4);  // 300, and 1e6 beyond the last decade
  EXPECT_EQ(LogHistogram({}, 0.0, 2.0, 5).size(), 10u);
  EXPECT_THROW(LogHistogram({1.0}, 1.0, 1.0, 1), std::invalid_argument);
}

TEST(Chart, HistogramPeaksWhereTheSamplesCluster) {
  cv::Mat panel(300, 500, CV_8UC3);
  const cv::Scalar red(30, 30, 200);
  std::vector<double> samples(90, 5.0);
  samples.insert(samples.end(), {1.0, 50.0, 90.0});
  DrawHistogramChart(panel, {{"total", samples, red}}, "latency", "ms");
  cv::Mat mask;
  cv::inRange(panel, red - cv::Scalar(30, 30, 30), red + cv::Scalar(30, 30, 30), mask);
  std::vector<cv::Point> pixels;
  cv::findNonZero(mask, pixels);
  ASSERT_GT(pixels.size(), 50u);
  // The highest step of the curve lies over 5, between the ticks of 2 and 10 (0 to 100 on a
  // 2-decade axis: 5 is at 35 % of the plot's width).
  const auto top =
      *std::min_element(pixels.begin(), pixels.end(), [](auto a, auto b) { return a.y < b.y; });
  EXPECT_GT(top.x, 64 + 0.25 * (500 - 64 - 100));
  EXPECT_LT(top.x, 64 + 0.45 * (500 - 64 - 100) + 20);
}

}  // namespace
}  // namespace toch::viz
