#include "demo_figures.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "toch/viz/chart.h"
#include "toch/viz/grasp_view.h"
#include "toch/viz/render.h"

namespace toch::app {
namespace {

constexpr int kGraspPanelW = 400, kGraspPanelH = 340;
constexpr int kTitleH = 28, kCaptionH = 44, kRowLabelW = 34, kHeadingH = 64;
const cv::Scalar kMuted(90, 90, 90);

void Write(const std::filesystem::path& path, const cv::Mat& image) {
  if (!cv::imwrite(path.string(), image, {cv::IMWRITE_PNG_COMPRESSION, 9})) {
    throw std::runtime_error("cannot write the figure '" + path.string() + "'");
  }
}

/// `text` centred horizontally in `[x, x + width)` on the baseline `y`, smaller when it would not
/// fit.
void Centred(cv::Mat& image, const std::string& text, int x, int width, int y, double scale,
             const cv::Scalar& colour = viz::kChartBlack, int thickness = 1) {
  cv::Size size = viz::LabelSize(text, scale, thickness);
  if (size.width > width - 12) {
    scale *= static_cast<double>(width - 12) / size.width;
    size = viz::LabelSize(text, scale, thickness);
  }
  viz::PutLabel(image, text, {x + (width - size.width) / 2, y}, scale, colour, thickness);
}

/// A legend entry: a filled swatch (a disc when `disc`) and its text; returns the next x.
int Swatch(cv::Mat& image, int x, int y, const viz::Bgr& colour, const std::string& text,
           bool disc = false) {
  const cv::Scalar c(colour[0], colour[1], colour[2]);
  if (disc) {
    cv::circle(image, {x + 7, y - 5}, 6, c, cv::FILLED, cv::LINE_AA);
  } else {
    cv::rectangle(image, cv::Rect(x, y - 12, 14, 14), c, cv::FILLED);
  }
  viz::PutLabel(image, text, {x + 20, y}, 0.45);
  return x + 20 + viz::LabelSize(text, 0.45).width + 22;
}

}  // namespace

double GraspPanelAspect() { return static_cast<double>(kGraspPanelW) / kGraspPanelH; }

void WriteGraspFigure(const std::filesystem::path& path, const std::string& heading,
                      const Mesh& object, const std::vector<GraspRow>& rows) {
  std::size_t columns = 0;
  for (const GraspRow& row : rows) columns = std::max(columns, row.panels.size());
  const int cell_h = kTitleH + kGraspPanelH + kCaptionH;
  cv::Mat figure(kHeadingH + static_cast<int>(rows.size()) * cell_h,
                 kRowLabelW + static_cast<int>(columns) * kGraspPanelW, CV_8UC3, viz::kChartWhite);
  viz::PutLabel(figure, heading, {12, 26}, 0.62);
  const viz::GraspStyle style;
  int x = 12;
  x = Swatch(figure, x, 52, style.hand, "hand");
  x = Swatch(figure, x, 52, style.penetrating, "hand inside the object (penetration)");
  x = Swatch(figure, x, 52, style.object, "object (translucent)");
  Swatch(figure, x, 52, style.contact.fill, "object points in contact (|d| <= 2 mm)", true);
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const int y0 = kHeadingH + static_cast<int>(r) * cell_h;
    cv::line(figure, {0, y0}, {figure.cols, y0}, viz::kChartGrid, 1);
    viz::PutVerticalLabel(figure, rows[r].label, {kRowLabelW / 2, y0 + cell_h / 2}, 0.5);
    for (std::size_t c = 0; c < rows[r].panels.size(); ++c) {
      const GraspPanel& p = rows[r].panels[c];
      const int x0 = kRowLabelW + static_cast<int>(c) * kGraspPanelW;
      Centred(figure, p.title, x0, kGraspPanelW, y0 + 21, 0.6, viz::kChartBlack, 2);
      const cv::Mat picture = viz::RenderGrasp(object, p.hand, p.penetrating, p.contacts,
                                               rows[r].camera, kGraspPanelW, kGraspPanelH, style);
      picture.copyTo(figure(cv::Rect(x0, y0 + kTitleH, kGraspPanelW, kGraspPanelH)));
      for (std::size_t line = 0; line < p.caption.size(); ++line) {
        Centred(figure, p.caption[line], x0, kGraspPanelW,
                y0 + kTitleH + kGraspPanelH + 16 + 19 * static_cast<int>(line), 0.45, kMuted);
      }
      if (c > 0) cv::line(figure, {x0, y0 + 4}, {x0, y0 + cell_h - 4}, viz::kChartGrid, 1);
    }
  }
  Write(path, figure);
}

void WriteContactFigure(const std::filesystem::path& path, const std::string& heading,
                        const Mesh& object, const SurfaceSamples& samples,
                        const std::vector<uint8_t>& truth,
                        const std::vector<ContactPanel>& panels) {
  constexpr int kPanel = 300;
  // The two views: from the side of the truth's contact, and from the opposite side.
  const Vec3d centre = object.vertices.cast<double>().colwise().mean().transpose();
  Vec3d contact_centre = Vec3d::Zero();
  int n = 0;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    if (truth[i] == 0) continue;
    contact_centre += samples.points.row(static_cast<Eigen::Index>(i)).transpose().cast<double>();
    ++n;
  }
  // The views stand as high above the object's equator as the contact does, between 25° and 60°
  // (the objects' axis is z).
  const Vec3d towards = n > 0 ? Vec3d(contact_centre / n - centre) : Vec3d::UnitX();
  Vec3d side(towards.x(), towards.y(), 0.0);
  if (side.norm() < 1e-6) side = Vec3d::UnitX();
  side.normalize();
  const double elevation =
      std::clamp(std::atan2(towards.z(), Vec3d(towards.x(), towards.y(), 0.0).norm()), 0.44, 1.05);
  const Vec3d up = std::sin(elevation) * Vec3d::UnitZ();
  const double level = std::cos(elevation);
  const viz::LookAtCamera views[2] = {
      viz::FrameLookAt(object.vertices, -(level * side + up), Vec3d::UnitZ(), 1.0, 0.85),
      viz::FrameLookAt(object.vertices, -(-level * side + up), Vec3d::UnitZ(), 1.0, 0.85)};
  const char* view_names[2] = {"contact side", "opposite side"};

  const int cols = static_cast<int>(panels.size());
  cv::Mat figure(kHeadingH + kTitleH + 2 * kPanel, kRowLabelW + cols * kPanel, CV_8UC3,
                 viz::kChartWhite);
  viz::PutLabel(figure, heading, {12, 26}, 0.62);
  const viz::Bgr grey(200, 200, 200), red(40, 40, 220);
  int x = Swatch(figure, 12, 52, red, "in contact (|d| <= 2 mm)", true);
  Swatch(figure, x, 52, grey, "object");
  for (int c = 0; c < cols; ++c) {
    const int x0 = kRowLabelW + c * kPanel;
    Centred(figure, panels[static_cast<std::size_t>(c)].title, x0, kPanel, kHeadingH + 20, 0.55,
            viz::kChartBlack, 1);
    Points3f in_contact(samples.points.rows(), 3);
    Eigen::Index k = 0;
    const std::vector<uint8_t>& contact = panels[static_cast<std::size_t>(c)].contact;
    for (std::size_t i = 0; i < contact.size(); ++i) {
      if (contact[i] != 0) in_contact.row(k++) = samples.points.row(static_cast<Eigen::Index>(i));
    }
    in_contact.conservativeResize(k, 3);
    for (int v = 0; v < 2; ++v) {
      viz::Canvas canvas(kPanel, kPanel, views[v]);
      canvas.DrawMesh(object.vertices, object.faces, viz::MeshColours::Uniform(grey));
      viz::MarkerStyle marker;
      marker.fill = red;
      marker.radius_px = 3.5;
      marker.outline.reset();
      marker.depth_tolerance_m = 0.002;
      if (k > 0) canvas.DrawMarkers(in_contact, marker);
      const int y0 = kHeadingH + kTitleH + v * kPanel;
      canvas.Image().copyTo(figure(cv::Rect(x0, y0, kPanel, kPanel)));
      if (c == 0)
        viz::PutVerticalLabel(figure, view_names[v], {kRowLabelW / 2, y0 + kPanel / 2}, 0.45);
    }
    if (c > 0) {
      cv::line(figure, {x0, kHeadingH}, {x0, figure.rows - 4}, viz::kChartGrid, 1);
    }
  }
  Write(path, figure);
}

void WriteLatencyFigure(const std::filesystem::path& path, const std::string& heading,
                        const filter::StageLatencies& latencies,
                        const std::vector<std::int64_t>& end_to_end_ns) {
  const cv::Scalar colours[5] = {
      {40, 150, 40}, {200, 110, 20}, {0, 150, 240}, {40, 40, 40}, {160, 40, 200}};
  std::vector<std::pair<std::string, const std::vector<std::int64_t>*>> curves;
  for (const auto& stage : latencies.stages()) curves.emplace_back(stage.name, stage.samples_ns);
  curves.emplace_back("end to end", &end_to_end_ns);
  std::vector<viz::CdfSeries> series;
  int k = 0;
  for (const auto& [name, samples_ns] : curves) {
    viz::CdfSeries s;
    const filter::LatencySummary summary = filter::SummariseLatency(*samples_ns);
    s.name = name + "  p50 " + viz::FormatNumber(summary.p50_ms) + ", p99 " +
             viz::FormatNumber(summary.p99_ms) + " ms";
    // A log axis: an end-to-end sample at or below 0 (the frame's recorder scheduled late) is in
    // the percentiles but not on the curve.
    for (std::int64_t ns : *samples_ns) {
      if (ns > 0) s.values.push_back(1e-6 * static_cast<double>(ns));
    }
    s.colour = colours[k++];
    series.push_back(std::move(s));
  }
  cv::Mat figure(440, 960, CV_8UC3);
  viz::DrawCdfChart(figure, series, heading, "latency per frame, ms (log scale)");
  Write(path, figure);
}

}  // namespace toch::app
