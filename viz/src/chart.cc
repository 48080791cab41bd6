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

namespace {

/// The log-x chart both charts draw on: the panel cleared, the decades around every sample, the
/// plot rectangle left of a legend, the x grid and its labels, the title and the axis labels.
class LogXChart {
 public:
  LogXChart(cv::Mat& panel, const std::vector<CdfSeries>& series, const char* who,
            const std::string& title, const std::string& x_label, const std::string& y_label)
      : panel_(panel), series_(series) {
    if (panel.cols < 200 || panel.rows < 150) {
      throw std::invalid_argument(std::string(who) +
                                  ": the panel must be at least 200 x 150 pixels");
    }
    double lo = std::numeric_limits<double>::infinity(), hi = 0.0;
    for (const CdfSeries& s : series) {
      for (double v : s.values) {
        if (!(v > 0.0 && std::isfinite(v))) {
          throw std::invalid_argument(std::string(who) + ": series '" + s.name +
                                      "' has the sample " + FormatNumber(v) +
                                      "; samples must be positive and finite");
        }
        lo = std::min(lo, v);
        hi = std::max(hi, v);
      }
    }
    if (hi == 0.0) lo = hi = 1.0;
    // Whole decades around the samples.
    d0_ = std::floor(std::log10(lo));
    d1_ = std::max(d0_ + 1.0, std::ceil(std::log10(hi)));
    panel.setTo(kChartWhite);
    for (const CdfSeries& s : series) legend_w_ = std::max(legend_w_, LabelSize(s.name).width);
    legend_w_ += 44;
    const int left = 64, right = 16 + legend_w_ + 12, top = 40, bottom = 52;
    plot_ = cv::Rect(left, top, panel.cols - left - right, panel.rows - top - bottom);
    if (plot_.width < 100) {
      throw std::invalid_argument(std::string(who) +
                                  ": the panel is too narrow for the legend; widen it");
    }
    for (double d = d0_; d <= d1_; d += 1.0) {
      for (double m : {1.0, 2.0, 5.0}) {
        const double v = m * std::pow(10.0, d);
        if (std::log10(v) > d1_ + 1e-9) break;
        const int x = X(v);
        cv::line(panel, {x, plot_.y}, {x, plot_.y + plot_.height}, kChartGrid, 1);
        char label[32];
        std::snprintf(label, sizeof(label), "%g", v);
        const cv::Size size = LabelSize(label, 0.4);
        PutLabel(panel, label, {x - size.width / 2, plot_.y + plot_.height + 18}, 0.4);
      }
    }
    PutLabel(panel, title, {left, 26}, 0.6);
    const cv::Size x_size = LabelSize(x_label, 0.45);
    PutLabel(panel, x_label, {plot_.x + (plot_.width - x_size.width) / 2, panel.rows - 10}, 0.45);
    PutVerticalLabel(panel, y_label, {16, plot_.y + plot_.height / 2}, 0.42);
  }

  /// Horizontal grid lines at `0, step, ..., top` of the y axis, every other one labelled.
  void YGrid(double top, double step) {
    const int n = static_cast<int>(std::lround(top / step));
    for (int i = 0; i <= n; ++i) {
      const int y = Y(i * step / top);
      cv::line(panel_, {plot_.x, y}, {plot_.x + plot_.width, y}, kChartGrid, 1);
      if (i % 2 == 0) {
        const std::string label = FormatNumber(i * step);
        const cv::Size size = LabelSize(label, 0.4);
        PutLabel(panel_, label, {plot_.x - size.width - 6, y + size.height / 2}, 0.4);
      }
    }
  }

  /// The frame and the legend, drawn last, over the curves.
  void Finish() {
    cv::rectangle(panel_, plot_, kChartBlack, 1);
    const int row = 22;
    const cv::Rect box(plot_.x + plot_.width + 12, plot_.y, legend_w_,
                       row * static_cast<int>(series_.size()) + 8);
    cv::rectangle(panel_, box, kChartGrid, 1);
    for (std::size_t k = 0; k < series_.size(); ++k) {
      const int y = box.y + 4 + row * static_cast<int>(k) + row / 2;
      cv::line(panel_, {box.x + 8, y}, {box.x + 30, y}, series_[k].colour, 2, cv::LINE_AA);
      PutLabel(panel_, series_[k].name, {box.x + 36, y + 5}, 0.45);
    }
  }

  /// The pixel column of the sample value `v`.
  int X(double v) const {
    return plot_.x +
           static_cast<int>(std::lround((std::log10(v) - d0_) / (d1_ - d0_) * plot_.width));
  }
  /// The pixel row of `f` in [0, 1] of the y axis.
  int Y(double f) const {
    return plot_.y + plot_.height - static_cast<int>(std::lround(f * plot_.height));
  }
  double first_decade() const { return d0_; }
  double last_decade() const { return d1_; }

 private:
  cv::Mat& panel_;
  const std::vector<CdfSeries>& series_;
  double d0_ = 0.0, d1_ = 1.0;
  int legend_w_ = 0;
  cv::Rect plot_;
};

}  // namespace

void DrawCdfChart(cv::Mat& panel, const std::vector<CdfSeries>& series, const std::string& title,
                  const std::string& x_label) {
  LogXChart chart(panel, series, "DrawCdfChart", title, x_label, "fraction of frames <= x");
  chart.YGrid(1.0, 0.1);
  for (const CdfSeries& s : series) {
    std::vector<double> v = s.values;
    std::sort(v.begin(), v.end());
    std::vector<cv::Point> curve;
    curve.reserve(2 * v.size() + 1);
    curve.emplace_back(chart.X(v.empty() ? 1.0 : v.front()), chart.Y(0.0));
    for (std::size_t k = 0; k < v.size(); ++k) {
      const int x = chart.X(v[k]);
      curve.emplace_back(x, chart.Y(static_cast<double>(k) / static_cast<double>(v.size())));
      curve.emplace_back(x, chart.Y(static_cast<double>(k + 1) / static_cast<double>(v.size())));
    }
    if (!v.empty()) cv::polylines(panel, curve, false, s.colour, 2, cv::LINE_AA);
  }
  chart.Finish();
}

std::vector<double> LogHistogram(const std::vector<double>& values, double first_decade,
                                 double last_decade, int bins_per_decade) {
  if (!(last_decade > first_decade) || bins_per_decade < 1) {
    throw std::invalid_argument("LogHistogram: needs last_decade > first_decade and a bin");
  }
  const int bins = static_cast<int>(std::lround((last_decade - first_decade) * bins_per_decade));
  std::vector<double> fraction(static_cast<std::size_t>(bins), 0.0);
  if (values.empty()) return fraction;
  for (double v : values) {
    const double at = (std::log10(v) - first_decade) * bins_per_decade;
    const int bin = std::clamp(static_cast<int>(std::floor(at)), 0, bins - 1);
    fraction[static_cast<std::size_t>(bin)] += 1.0;
  }
  for (double& f : fraction) f /= static_cast<double>(values.size());
  return fraction;
}

void DrawHistogramChart(cv::Mat& panel, const std::vector<CdfSeries>& series,
                        const std::string& title, const std::string& x_label, int bins_per_decade) {
  LogXChart chart(panel, series, "DrawHistogramChart", title, x_label, "fraction of frames");
  std::vector<std::vector<double>> histograms;
  double highest = 0.0;
  for (const CdfSeries& s : series) {
    histograms.push_back(
        LogHistogram(s.values, chart.first_decade(), chart.last_decade(), bins_per_decade));
    for (double f : histograms.back()) highest = std::max(highest, f);
  }
  const double top = highest > 0.0 ? NiceCeil(highest) : 1.0;
  chart.YGrid(top, top / 10.0);
  for (std::size_t k = 0; k < series.size(); ++k) {
    if (series[k].values.empty()) continue;
    std::vector<cv::Point> steps;
    const std::vector<double>& h = histograms[k];
    for (std::size_t b = 0; b < h.size(); ++b) {
      const double lo =
          std::pow(10.0, chart.first_decade() + static_cast<double>(b) / bins_per_decade);
      const double hi =
          std::pow(10.0, chart.first_decade() + static_cast<double>(b + 1) / bins_per_decade);
      const int y = chart.Y(h[b] / top);
      steps.emplace_back(chart.X(lo), y);
      steps.emplace_back(chart.X(hi), y);
    }
    cv::polylines(panel, steps, false, series[k].colour, 2, cv::LINE_AA);
  }
  chart.Finish();
}

}  // namespace toch::viz
