#include "harness/report/plot_axis.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace maorl {

Axis nice_axis(double data_low, double data_high, int max_intervals, AxisKind kind) {
  if (!std::isfinite(data_low) || !std::isfinite(data_high)) {
    data_low = 0.0;
    data_high = 1.0;
  }
  if (data_high < data_low) std::swap(data_low, data_high);
  if (kind == AxisKind::kProbability) {
    data_low = std::clamp(data_low, 0.0, 1.0);
    data_high = std::clamp(data_high, 0.0, 1.0);
  }
  if (data_high == data_low) {
    // A flat series: a unit-wide window around it (probabilities stay in [0, 1]).
    const double half = data_low == 0.0 ? 0.5 : 0.5 * std::fabs(data_low);
    data_low -= half;
    data_high += half;
    if (kind == AxisKind::kProbability) {
      data_low = std::max(0.0, data_low);
      data_high = std::min(1.0, data_high);
      if (data_high <= data_low) data_high = data_low + 0.1;
    }
  }
  max_intervals = std::max(2, max_intervals);
  const double span = data_high - data_low;
  Axis axis;
  // Start one decade below the raw step and walk up 1, 2, 5, 10, ... until the
  // range needs at most max_intervals steps.
  int exponent = (int)std::floor(std::log10(span / max_intervals)) - 1;
  static const int kMantissas[3] = {1, 2, 5};
  for (int guard = 0; guard < 64; ++guard) {
    bool found = false;
    for (int m : kMantissas) {
      const double step = m * std::pow(10.0, exponent);
      if (kind == AxisKind::kCount && step < 1.0) continue;
      const double first = std::floor(data_low / step + 1e-9);
      const double last = std::ceil(data_high / step - 1e-9);
      if (last - first <= max_intervals) {
        axis.mantissa = m;
        axis.exponent = exponent;
        axis.step = step;
        axis.low = first * step;
        axis.high = last * step;
        found = true;
        break;
      }
    }
    if (found) break;
    ++exponent;
  }
  if (kind == AxisKind::kProbability) {
    axis.low = std::max(0.0, axis.low);
    axis.high = std::min(1.0, axis.high);
  }
  // Ticks as integer multiples of the step, each computed from its index so
  // that no rounding error accumulates along the axis.
  const long long first = std::llround(axis.low / axis.step);
  const long long last = std::llround(axis.high / axis.step);
  for (long long k = first; k <= last; ++k) {
    // m * k * 10^e, formed so that e.g. 3 * 0.1 prints and compares as 0.3.
    const double v = axis.exponent >= 0 ? (double)(k * axis.mantissa) * std::pow(10.0, axis.exponent)
                                        : (double)(k * axis.mantissa) / std::pow(10.0, -axis.exponent);
    axis.ticks.push_back(v == 0.0 ? 0.0 : v);
  }
  axis.low = axis.ticks.front();
  axis.high = axis.ticks.back();
  return axis;
}

std::string tick_label(const Axis& axis, double value) {
  const int decimals = std::max(0, -axis.exponent);
  char text[48];
  std::snprintf(text, sizeof(text), "%.*f", decimals, value);
  // "-0" and "-0.00" read as a sign error; they are zero.
  bool all_zero = true;
  for (const char* p = text; *p != '\0'; ++p) all_zero = all_zero && (*p == '-' || *p == '0' || *p == '.');
  if (all_zero && text[0] == '-') return std::string(text + 1);
  return text;
}

std::vector<double> rolling_mean(std::span<const double> y, int window) {
  window = std::max(1, window);
  std::vector<double> out(y.size(), std::nan(""));
  for (size_t i = 0; i < y.size(); ++i) {
    const size_t begin = i + 1 >= (size_t)window ? i + 1 - (size_t)window : 0;
    double sum = 0.0;
    int count = 0;
    // Summed in index order, so the result does not depend on the window's history.
    for (size_t j = begin; j <= i; ++j) {
      if (std::isfinite(y[j])) {
        sum += y[j];
        ++count;
      }
    }
    if (count > 0) out[i] = sum / count;
  }
  return out;
}

}  // namespace maorl
