#include "toch/viz/chart.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace toch::viz {
namespace {

constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

}  // namespace

void PutLabel(cv::Mat& image, const std::string& text, cv::Point at, double scale,
              const cv::Scalar& colour, int thickness) {
  cv::putText(image, text, at, kFont, scale, colour, thickness, cv::LINE_AA);
}

cv::Size LabelSize(const std::string& text, double scale, int thickness) {
  int baseline = 0;
  return cv::getTextSize(text, kFont, scale, thickness, &baseline);
}

void PutVerticalLabel(cv::Mat& image, const std::string& text, cv::Point centre, double scale) {
  int baseline = 0;
  const cv::Size size = cv::getTextSize(text, kFont, scale, 1, &baseline);
  cv::Mat strip(size.height + baseline + 4, size.width + 4, image.type(), kChartWhite);
  PutLabel(strip, text, {2, size.height + 2}, scale);
  cv::Mat rotated;
  cv::rotate(strip, rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
  const cv::Rect roi(centre.x - rotated.cols / 2, centre.y - rotated.rows / 2, rotated.cols,
                     rotated.rows);
  if ((roi & cv::Rect(0, 0, image.cols, image.rows)) == roi) rotated.copyTo(image(roi));
}

double NiceCeil(double v) {
  const double p = std::pow(10.0, std::floor(std::log10(v)));
  for (double m : {1.0, 2.0, 2.5, 5.0, 10.0}) {
    if (m * p >= v * (1.0 - 1e-12)) return m * p;
  }
  return 10.0 * p;
}

std::string FormatNumber(double v) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.3g", v);
  return text;
}

void DrawCdfChart(cv::Mat& panel, const std::vector<CdfSeries>& series, const std::string& title,
                  const std::string& x_label) {
  if (panel.cols < 200 || panel.rows < 150) {
    throw std::invalid_argument("DrawCdfChart: the panel must be at least 200 x 150 pixels");
  }
  double lo = std::numeric_limits<double>::infinity(), hi = 0.0;
  for (const CdfSeries& s : series) {
    for (double v : s.values) {
      if (!(v > 0.0 && std::isfinite(v))) {
        throw std::invalid_argument("DrawCdfChart: series '" + s.name + "' has the sample " +
                                    FormatNumber(v) + "; samples must be positive and finite");
      }
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
  }
  if (hi == 0.0) lo = hi = 1.0;
  // Whole decades around the samples.
  const double d0 = std::floor(std::log10(lo)), d1 = std::max(d0 + 1.0, std::ceil(std::log10(hi)));

  panel.setTo(kChartWhite);
  int legend_w = 0;
  for (const CdfSeries& s : series) legend_w = std::max(legend_w, LabelSize(s.name, 0.45).width);
  legend_w += 44;
  const int left = 64, right = 16 + legend_w + 12, top = 40, bottom = 52;
  const cv::Rect plot(left, top, panel.cols - left - right, panel.rows - top - bottom);
  if (plot.width < 100) {
    throw std::invalid_argument("DrawCdfChart: the panel is too narrow for the legend; widen it");
  }
  const auto x_of = [&](double v) {
    return plot.x + static_cast<int>(std::lround((std::log10(v) - d0) / (d1 - d0) * plot.width));
  };
  const auto y_of = [&](double f) {
    return plot.y + plot.height - static_cast<int>(std::lround(f * plot.height));
  };
  for (int i = 0; i <= 10; ++i) {
    const int y = y_of(0.1 * i);
    cv::line(panel, {plot.x, y}, {plot.x + plot.width, y}, kChartGrid, 1);
    if (i % 2 == 0) {
      const std::string label = FormatNumber(0.1 * i);
      const cv::Size size = LabelSize(label, 0.4);
      PutLabel(panel, label, {plot.x - size.width - 6, y + size.height / 2}, 0.4);
    }
  }
  for (double d = d0; d <= d1; d += 1.0) {
    for (double m : {1.0, 2.0, 5.0}) {
      const double v = m * std::pow(10.0, d);
      if (std::log10(v) > d1 + 1e-9) break;
      const int x = x_of(v);
      cv::line(panel, {x, plot.y}, {x, plot.y + plot.height}, kChartGrid, 1);
      char label[32];
      std::snprintf(label, sizeof(label), "%g", v);
      const cv::Size size = LabelSize(label, 0.4);
      PutLabel(panel, label, {x - size.width / 2, plot.y + plot.height + 18}, 0.4);
    }
  }
  for (const CdfSeries& s : series) {
    std::vector<double> v = s.values;
    std::sort(v.begin(), v.end());
    std::vector<cv::Point> curve;
    curve.reserve(2 * v.size() + 1);
    curve.emplace_back(x_of(v.empty() ? 1.0 : v.front()), y_of(0.0));
    for (std::size_t k = 0; k < v.size(); ++k) {
      const int x = x_of(v[k]);
      curve.emplace_back(x, y_of(static_cast<double>(k) / static_cast<double>(v.size())));
      curve.emplace_back(x, y_of(static_cast<double>(k + 1) / static_cast<double>(v.size())));
    }
    if (!v.empty()) cv::polylines(panel, curve, false, s.colour, 2, cv::LINE_AA);
  }
  cv::rectangle(panel, plot, kChartBlack, 1);
  PutLabel(panel, title, {left, 26}, 0.6);
  const cv::Size x_size = LabelSize(x_label, 0.45);
  PutLabel(panel, x_label, {plot.x + (plot.width - x_size.width) / 2, panel.rows - 10}, 0.45);
  PutVerticalLabel(panel, "fraction of frames <= x", {16, plot.y + plot.height / 2}, 0.42);
  // The legend, right of the plot.
  const int row = 22;
  const cv::Rect box(plot.x + plot.width + 12, plot.y, legend_w,
                     row * static_cast<int>(series.size()) + 8);
  cv::rectangle(panel, box, kChartGrid, 1);
  for (std::size_t k = 0; k < series.size(); ++k) {
    const int y = box.y + 4 + row * static_cast<int>(k) + row / 2;
    cv::line(panel, {box.x + 8, y}, {box.x + 30, y}, series[k].colour, 2, cv::LINE_AA);
    PutLabel(panel, series[k].name, {box.x + 36, y + 5}, 0.45);
  }
}

}  // namespace toch::viz
