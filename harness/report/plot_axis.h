// The arithmetic of a readable figure (issue 18): axis ticks at 1-2-5 steps of
// a power of ten, tick labels printed with exactly the decimals the step
// needs, and the trailing rolling mean that smooths a learning curve. Pure
// functions with no state, so a figure stays a pure function of its data.
#pragma once

#include <span>
#include <string>
#include <vector>

namespace maorl {

enum class AxisKind {
  kLinear,       // any real range
  kProbability,  // a probability or share: the axis never leaves [0, 1]
  kCount,        // whole numbers (episodes, optimisations): the step is at least 1
};

struct Axis {
  double low = 0.0;   // the axis ends: the first and last tick
  double high = 1.0;
  double step = 1.0;  // mantissa * 10^exponent, mantissa in {1, 2, 5}
  int mantissa = 1;
  int exponent = 0;
  std::vector<double> ticks;  // low, low + step, ..., high (each an exact multiple of step)
};

// The finest 1-2-5 step whose range, [data_low, data_high] with the ends
// rounded out to multiples of the step, has at most `max_intervals`
// intervals (at least 2). An empty or inverted range is widened around its
// value; non-finite ends give [0, 1]. kProbability clamps the ends to
// [0, 1]; kCount never steps below 1.
Axis nice_axis(double data_low, double data_high, int max_intervals, AxisKind kind);

// A tick's label with the decimals the axis step needs ("0.05", "150",
// "-2.5", "0"), never "-0" and never exponent notation for steps from 1e-6 to 1e6.
std::string tick_label(const Axis& axis, double value);

// Trailing rolling mean: out[i] is the mean of the finite values among
// y[max(0, i - window + 1) .. i] (NaN when there are none). window 1 returns
// y unchanged; window < 1 is treated as 1.
std::vector<double> rolling_mean(std::span<const double> y, int window);

}  // namespace maorl
