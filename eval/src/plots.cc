#include "toch/eval/plots.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "toch/viz/chart.h"

namespace toch::eval {
namespace {

/// The colour of a method (BGR), and of the clean hand.
cv::Scalar MethodColour(const std::string& method) {
  if (method == "raw") return {40, 40, 210};
  if (method == "one_euro") return {0, 150, 240};
  if (method == "one_euro_pooled") return {120, 200, 250};
  if (method == "one_euro_adaptive") return {160, 160, 0};
  if (method == "fit_only") return {180, 60, 160};
  if (method == "stream") return {200, 110, 20};
  if (method == "offline") return {40, 150, 40};
  return {90, 90, 90};
}

std::string FileSafe(const std::string& name) {
  std::string out = name;
  for (char& c : out) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '.' && c != '_' && c != '-') c = '_';
  }
  return out;
}

using viz::FormatNumber;
using viz::kChartBlack;
using viz::kChartGrid;
using viz::kChartWhite;
using viz::NiceCeil;
using viz::PutLabel;
using viz::PutVerticalLabel;

/// One metric's per-sequence bar chart for `methods`, into `panel`.
void DrawMetricPanel(cv::Mat& panel, const EvalMetricInfo& metric,
                     const std::vector<const SequenceRow*>& rows,
                     const std::vector<std::string>& methods) {
  panel.setTo(kChartWhite);
  const int left = 62, right = 12, top = 28, bottom = 42;
  const cv::Rect plot(left, top, panel.cols - left - right, panel.rows - top - bottom);
  double max_value = 0.0;
  for (const SequenceRow* row : rows) {
    for (const std::string& m : methods) {
      const auto it = row->methods.find(m);
      if (it == row->methods.end()) continue;
      if (const auto v = MetricValue(it->second, metric.metric))
        max_value = std::max(max_value, *v);
    }
  }
  const double y_max = max_value > 0.0 ? NiceCeil(max_value) : 1.0;
  constexpr int kTicks = 5;
  for (int i = 0; i <= kTicks; ++i) {
    const int y = plot.y + plot.height - i * plot.height / kTicks;
    cv::line(panel, {plot.x, y}, {plot.x + plot.width, y}, kChartGrid, 1);
    const std::string label = FormatNumber(y_max * i / kTicks);
    const cv::Size size = viz::LabelSize(label, 0.38);
    PutLabel(panel, label, {plot.x - size.width - 4, y + size.height / 2}, 0.38);
  }
  const int n = static_cast<int>(rows.size());
  const double group = static_cast<double>(plot.width) / std::max(n, 1);
  const double bar = std::max(1.0, 0.8 * group / static_cast<double>(methods.size()));
  const int label_every = std::max(1, n / 15);
  for (int s = 0; s < n; ++s) {
    const double x0 = plot.x + s * group + 0.1 * group;
    for (std::size_t k = 0; k < methods.size(); ++k) {
      const auto it = rows[static_cast<std::size_t>(s)]->methods.find(methods[k]);
      if (it == rows[static_cast<std::size_t>(s)]->methods.end()) continue;
      const auto v = MetricValue(it->second, metric.metric);
      if (!v) continue;
      const int height = static_cast<int>(std::lround(*v / y_max * plot.height));
      const int x = static_cast<int>(x0 + static_cast<double>(k) * bar);
      cv::rectangle(panel, cv::Point(x, plot.y + plot.height - height),
                    cv::Point(x + static_cast<int>(bar) - 1, plot.y + plot.height),
                    MethodColour(methods[k]), cv::FILLED);
    }
    if (s % label_every == 0) {
      PutLabel(panel, std::to_string(s),
               {static_cast<int>(plot.x + (s + 0.35) * group), plot.y + plot.height + 14}, 0.35);
    }
  }
  cv::rectangle(panel, plot, kChartBlack, 1);
  PutLabel(panel, metric.axis, {left, top - 9}, 0.5);
  PutLabel(panel, "sequence", {plot.x + plot.width / 2 - 30, panel.rows - 8}, 0.42);
  PutVerticalLabel(panel, metric.axis, {14, plot.y + plot.height / 2}, 0.4);
}

void Write(const std::filesystem::path& path, const cv::Mat& image,
           std::vector<std::filesystem::path>& written) {
  if (!cv::imwrite(path.string(), image)) {
    throw std::runtime_error("cannot write the plot '" + path.string() + "'");
  }
  written.push_back(path);
}

void WriteMetricsFigure(const EvalReport& report, const std::string& set,
                        const std::filesystem::path& path,
                        std::vector<std::filesystem::path>& written) {
  std::vector<const SequenceRow*> rows;
  for (const SequenceRow& row : report.sequences) {
    if (row.set == set) rows.push_back(&row);
  }
  std::vector<std::string> methods;
  for (const std::string& m : EvalMethods()) {
    if (report.results.at(set).at(m).missing.empty()) methods.push_back(m);
  }
  constexpr int kPanelW = 540, kPanelH = 300, kCols = 3, kHeader = 44;
  const int num_rows = (static_cast<int>(EvalMetrics().size()) + kCols - 1) / kCols;
  cv::Mat figure(kHeader + num_rows * kPanelH, kCols * kPanelW, CV_8UC3, kChartWhite);
  PutLabel(figure,
           "toch eval: per-sequence metrics, set " + set + " (" + std::to_string(rows.size()) +
               " sequences)",
           {12, 28}, 0.65);
  int x = figure.cols - 12;
  for (auto it = methods.rbegin(); it != methods.rend(); ++it) {
    const int w = viz::LabelSize(*it, 0.5).width;
    x -= w + 28;
    cv::rectangle(figure, cv::Rect(x, 16, 16, 16), MethodColour(*it), cv::FILLED);
    PutLabel(figure, *it, {x + 20, 30}, 0.5);
  }
  for (std::size_t i = 0; i < EvalMetrics().size(); ++i) {
    const int c = static_cast<int>(i) % kCols, r = static_cast<int>(i) / kCols;
    cv::Mat panel = figure(cv::Rect(c * kPanelW, kHeader + r * kPanelH, kPanelW, kPanelH));
    DrawMetricPanel(panel, EvalMetrics()[i], rows, methods);
  }
  Write(path, figure, written);
}

/// The samples seen from the side of the clean contact, drawn into `panel`; those facing away
/// from the viewer are left out.
void DrawContactPanel(cv::Mat& panel, const Points3f& points, const Points3f& normals,
                      const std::vector<uint8_t>& contact, const Eigen::Vector3f& view,
                      const std::string& title) {
  panel.setTo(kChartWhite);
  const Eigen::Vector3f helper =
      std::abs(view.z()) < 0.9f ? Eigen::Vector3f::UnitZ() : Eigen::Vector3f::UnitX();
  const Eigen::Vector3f u = helper.cross(view).normalized();
  const Eigen::Vector3f w = view.cross(u);
  const Eigen::Vector3f centre = points.colwise().mean().transpose();
  const Eigen::Index n = points.rows();
  std::vector<float> px(static_cast<std::size_t>(n)), py(px.size()), depth(px.size());
  float extent = 1e-6f, near = -1e30f, far = 1e30f;
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3f p = points.row(i).transpose() - centre;
    const auto k = static_cast<std::size_t>(i);
    px[k] = p.dot(u);
    py[k] = p.dot(w);
    depth[k] = p.dot(view);
    extent = std::max({extent, std::abs(px[k]), std::abs(py[k])});
    near = std::max(near, depth[k]);
    far = std::min(far, depth[k]);
  }
  std::vector<std::size_t> order(px.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(),
            [&](std::size_t a, std::size_t b) { return depth[a] < depth[b]; });
  const int top = 30, margin = 10;
  const int side = std::min(panel.cols, panel.rows - top) - 2 * margin;
  const float scale = 0.5f * static_cast<float>(side) / extent;
  const cv::Point2f origin(panel.cols * 0.5f, top + margin + side * 0.5f);
  for (std::size_t k : order) {
    if (normals.row(static_cast<Eigen::Index>(k)).dot(view.transpose()) < 0.0f) continue;
    const double shade = 0.35 + 0.65 * (depth[k] - far) / std::max(near - far, 1e-9f);
    const bool touch = contact[k] != 0;
    const cv::Scalar colour = touch ? cv::Scalar(40 * shade, 40 * shade, 255 * shade)
                                    : cv::Scalar(200 * shade, 200 * shade, 200 * shade);
    cv::circle(panel,
               cv::Point(cvRound(origin.x + scale * px[k]), cvRound(origin.y - scale * py[k])),
               touch ? 3 : 2, colour, cv::FILLED, cv::LINE_AA);
  }
  PutLabel(panel, title, {8, 20}, 0.5);
}

void WriteContactFigure(const ContactShowcase& showcase, const std::filesystem::path& path,
                        std::vector<std::filesystem::path>& written) {
  Eigen::Vector3f contact_centre = Eigen::Vector3f::Zero();
  int num_contact = 0;
  for (Eigen::Index i = 0; i < showcase.points.rows(); ++i) {
    if (showcase.clean[static_cast<std::size_t>(i)] != 0) {
      contact_centre += showcase.points.row(i).transpose();
      ++num_contact;
    }
  }
  Eigen::Vector3f view = contact_centre / static_cast<float>(std::max(num_contact, 1)) -
                         Eigen::Vector3f(showcase.points.colwise().mean().transpose());
  view = view.norm() > 1e-9f ? view.normalized() : Eigen::Vector3f::UnitZ();

  std::vector<std::pair<std::string, const std::vector<uint8_t>*>> panels;
  for (const std::string& m : EvalMethods()) {
    const auto it = showcase.methods.find(m);
    if (it != showcase.methods.end()) panels.emplace_back(m, &it->second);
  }
  panels.emplace_back("clean", &showcase.clean);
  constexpr int kPanel = 340, kHeader = 40;
  cv::Mat figure(kHeader + kPanel, kPanel * static_cast<int>(panels.size()), CV_8UC3, kChartWhite);
  PutLabel(figure,
           "contact maps (red: |d| <= 2 mm), set " + showcase.set + ", " + showcase.sequence +
               ", frame " + std::to_string(showcase.frame),
           {12, 26}, 0.55);
  for (std::size_t i = 0; i < panels.size(); ++i) {
    cv::Mat panel = figure(cv::Rect(static_cast<int>(i) * kPanel, kHeader, kPanel, kPanel));
    std::string title = panels[i].first;
    if (panels[i].first != "clean") {
      const auto iou = ContactIouPercent(*panels[i].second, showcase.clean);
      title += ", C-IoU " + (iou ? FormatNumber(*iou) + "%" : std::string("n/a"));
    }
    DrawContactPanel(panel, showcase.points, showcase.normals, *panels[i].second, view, title);
    cv::rectangle(panel, cv::Rect(0, 0, panel.cols, panel.rows), kChartGrid, 1);
  }
  Write(path, figure, written);
}

}  // namespace

std::vector<std::filesystem::path> WriteEvalPlots(const EvalReport& report,
                                                  const std::filesystem::path& dir) {
  std::filesystem::create_directories(dir);
  std::vector<std::filesystem::path> written;
  for (const std::string& set : report.sets) {
    WriteMetricsFigure(report, set, dir / ("metrics_" + FileSafe(set) + ".png"), written);
  }
  for (const ContactShowcase& showcase : report.showcases) {
    WriteContactFigure(showcase, dir / ("contact_" + FileSafe(showcase.set) + ".png"), written);
  }
  return written;
}

}  // namespace toch::eval
