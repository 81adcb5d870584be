#include "unlearn/svg_plot.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "util/text_format.h"

namespace vlaf::unlearn {

namespace {

const char* kColors[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf"};
constexpr int kNumColors = sizeof(kColors) / sizeof(kColors[0]);

// The plot area, its data range and the axes, shared by every kind of plot.
class Frame {
 public:
  // The range covers every finite point of `series` and `extra`; `pad` widens it by that share
  // on each side, so that dots on the edge stay visible.
  Frame(const PlotSeries& series, const std::vector<std::pair<double, double>>& extra, double pad) {
    auto cover = [&](double x, double y) {
      if (!std::isfinite(x) || !std::isfinite(y)) return;
      x0_ = std::min(x0_, x), x1_ = std::max(x1_, x), y0_ = std::min(y0_, y), y1_ = std::max(y1_, y);
    };
    for (const auto& [name, pts] : series) {
      for (const auto& [x, y] : pts) cover(x, y);
    }
    for (const auto& [x, y] : extra) cover(x, y);
    if (!std::isfinite(x0_)) x0_ = 0, x1_ = 1, y0_ = 0, y1_ = 1;
    if (x1_ == x0_) x0_ -= 0.5, x1_ += 0.5;
    if (y1_ == y0_) y0_ -= 0.5, y1_ += 0.5;
    const double dx = (x1_ - x0_) * pad, dy = (y1_ - y0_) * pad;
    x0_ -= dx, x1_ += dx, y0_ -= dy, y1_ += dy;
  }

  double px(double x) const { return kLeft + (x - x0_) / (x1_ - x0_) * (kWidth - kLeft - kRight); }
  double py(double y) const { return kHeight - kBottom - (y - y0_) / (y1_ - y0_) * (kHeight - kTop - kBottom); }
  double x_min() const { return x0_; }
  double x_max() const { return x1_; }

  // The opening <svg> tag, the axes with 5 ticks each and their labels.
  std::string Open(const std::string& x_label, const std::string& y_label) const {
    std::string svg = fmt::format(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" font-size=\"11\">", kWidth, kHeight);
    svg += fmt::format("<line x1=\"{0}\" y1=\"{1}\" x2=\"{2}\" y2=\"{1}\" stroke=\"#444\"/>", kLeft, kHeight - kBottom,
                       kWidth - kRight);
    svg += fmt::format("<line x1=\"{0}\" y1=\"{1}\" x2=\"{0}\" y2=\"{2}\" stroke=\"#444\"/>", kLeft, kTop,
                       kHeight - kBottom);
    for (int i = 0; i <= 4; ++i) {
      const double y = y0_ + (y1_ - y0_) * i / 4, x = x0_ + (x1_ - x0_) * i / 4;
      svg += fmt::format("<text x=\"{}\" y=\"{:.1f}\" text-anchor=\"end\">{:.3g}</text>", kLeft - 4, py(y) + 4, y);
      svg += fmt::format("<text x=\"{:.1f}\" y=\"{}\" text-anchor=\"middle\">{:.3g}</text>", px(x),
                         kHeight - kBottom + 14, x);
    }
    svg += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>", (kLeft + kWidth - kRight) / 2,
                       kHeight - 6, HtmlEscape(x_label));
    svg += fmt::format("<text x=\"12\" y=\"{0}\" transform=\"rotate(-90 12 {0})\" text-anchor=\"middle\">{1}</text>",
                       (kTop + kHeight - kBottom) / 2, HtmlEscape(y_label));
    return svg;
  }

  // A dashed vertical line at x, labelled at its top.
  std::string Mark(double x, const std::string& label) const {
    return fmt::format(
        "<line x1=\"{0:.1f}\" y1=\"{1}\" x2=\"{0:.1f}\" y2=\"{2}\" stroke=\"#999\" stroke-dasharray=\"3,3\"/>"
        "<text x=\"{3:.1f}\" y=\"{4}\" fill=\"#666\">{5}</text>",
        px(x), kTop, kHeight - kBottom, px(x) + 3, kTop + 10, HtmlEscape(label));
  }

  // The legend entry of series number k.
  static std::string Legend(int k, const std::string& name) {
    return fmt::format(
        "<rect x=\"{}\" y=\"{}\" width=\"12\" height=\"3\" fill=\"{}\"/><text x=\"{}\" y=\"{}\">{}</text>",
        kWidth - kRight + 10, kTop + 14 * k + 4, kColors[k % kNumColors], kWidth - kRight + 26, kTop + 14 * k + 9,
        HtmlEscape(name));
  }

 private:
  static constexpr double kWidth = 820, kHeight = 320, kLeft = 60, kRight = 250, kTop = 20, kBottom = 40;
  double x0_ = INFINITY, x1_ = -INFINITY, y0_ = INFINITY, y1_ = -INFINITY;
};

bool Finite(const std::pair<double, double>& p) { return std::isfinite(p.first) && std::isfinite(p.second); }

}  // namespace

std::string SvgLinePlot(const PlotSeries& series, const std::string& x_label, const std::string& y_label,
                        const std::vector<std::pair<double, std::string>>& marks) {
  const Frame f(series, {}, 0.0);
  std::string svg = f.Open(x_label, y_label);
  for (const auto& [x, label] : marks) {
    if (!std::isfinite(x) || x < f.x_min() || x > f.x_max()) continue;
    svg += f.Mark(x, label);
  }
  int k = 0;
  for (const auto& [name, pts] : series) {
    std::string d;
    for (const auto& p : pts) {
      if (Finite(p)) d += fmt::format("{:.1f},{:.1f} ", f.px(p.first), f.py(p.second));
    }
    svg += fmt::format("<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"1.5\" points=\"{}\"/>",
                       kColors[k % kNumColors], d);
    svg += Frame::Legend(k++, name);
  }
  return svg + "</svg>";
}

std::string SvgScatterPlot(const PlotSeries& series, const std::map<std::string, std::pair<double, double>>& references,
                           const std::string& x_label, const std::string& y_label) {
  std::vector<std::pair<double, double>> extra;
  for (const auto& [name, p] : references) extra.push_back(p);
  const Frame f(series, extra, 0.05);
  std::string svg = f.Open(x_label, y_label);
  int k = 0;
  for (const auto& [name, pts] : series) {
    for (const auto& p : pts) {
      if (!Finite(p)) continue;
      svg += fmt::format("<circle cx=\"{:.1f}\" cy=\"{:.1f}\" r=\"3.5\" fill=\"{}\" fill-opacity=\"0.8\"/>",
                         f.px(p.first), f.py(p.second), kColors[k % kNumColors]);
    }
    svg += Frame::Legend(k++, name);
  }
  int r = 0;
  for (const auto& [name, p] : references) {
    if (!Finite(p)) continue;
    const double x = f.px(p.first), y = f.py(p.second);
    // Alternate labels above and below their cross, so that two nearby references stay legible.
    svg += fmt::format(
        "<path d=\"M{0:.1f},{1:.1f}l8,8m0,-8l-8,8\" stroke=\"#000\" stroke-width=\"1.5\"/>"
        "<text x=\"{2:.1f}\" y=\"{3:.1f}\">{4}</text>",
        x - 4, y - 4, x + 6, r++ % 2 == 0 ? y - 6 : y + 14, HtmlEscape(name));
  }
  return svg + "</svg>";
}

}  // namespace vlaf::unlearn
