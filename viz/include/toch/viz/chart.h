#pragma once

/// Charts drawn with OpenCV: labels, tick values and the empirical CDF of samples.
///
/// Positions are pixels of the image drawn into (OpenCV's: `x` right, `y` down, `(0, 0)` the
/// top-left corner); a label's position is the left end of its baseline. Colours are `cv::Scalar`
/// in BGR order. Text uses OpenCV's Hershey simplex font, ASCII only.

#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace toch::viz {

inline const cv::Scalar kChartBlack(0, 0, 0);
inline const cv::Scalar kChartWhite(255, 255, 255);
inline const cv::Scalar kChartGrid(225, 225, 225);

/// Writes `text` with the left end of its baseline at `at`, anti-aliased.
void PutLabel(cv::Mat& image, const std::string& text, cv::Point at, double scale = 0.45,
              const cv::Scalar& colour = kChartBlack, int thickness = 1);

/// The width and height (above the baseline) of `text` as `PutLabel` writes it, pixels.
cv::Size LabelSize(const std::string& text, double scale = 0.45, int thickness = 1);

/// Writes `text` vertically, reading bottom to top, centred at `centre`, on a white strip; left
/// out when it does not fit in the image.
void PutVerticalLabel(cv::Mat& image, const std::string& text, cv::Point centre,
                      double scale = 0.45);

/// The smallest of 1, 2, 2.5, 5 times a power of ten that is at least `v`. Precondition: `v > 0`.
double NiceCeil(double v);

/// `v` with three significant digits (`%.3g`), for tick values.
std::string FormatNumber(double v);

/// One curve of a CDF chart.
struct CdfSeries {
  std::string name;
  /// The samples, any order; each positive and finite.
  std::vector<double> values;
  cv::Scalar colour;
};

/// Draws the empirical CDFs of `series` into `panel`: for each, the fraction of its samples at or
/// below `x` against `x` on a logarithmic axis (decades, labelled at 1, 2 and 5), with a grid, a
/// legend of the names right of the plot, and the axis labels. Series without samples appear in the
/// legend only. Throws `std::invalid_argument` for a sample that is not positive and finite, a
/// panel smaller than 200 x 150 pixels, or one that leaves the plot less than 100 pixels beside the
/// legend.
void DrawCdfChart(cv::Mat& panel, const std::vector<CdfSeries>& series, const std::string& title,
                  const std::string& x_label);

/// The fraction of `values` in each of the logarithmic bins `bins_per_decade` per decade from
/// `10^first_decade` to `10^last_decade`; a value outside falls into the first or the last bin.
/// Precondition: every value is positive and finite. Throws `std::invalid_argument` unless
/// `last_decade > first_decade` and `bins_per_decade >= 1`.
std::vector<double> LogHistogram(const std::vector<double>& values, double first_decade,
                                 double last_decade, int bins_per_decade);

/// Draws each series' histogram (`LogHistogram` over the decades around every sample) as a step
/// line on the same logarithmic axis, grid and legend as `DrawCdfChart`, whose rules it shares.
void DrawHistogramChart(cv::Mat& panel, const std::vector<CdfSeries>& series,
                        const std::string& title, const std::string& x_label,
                        int bins_per_decade = 10);

}  // namespace toch::viz
