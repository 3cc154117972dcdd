// GridWorld-like transition rows for the align tests and benchmarks, built
// inline so align/ tests do not depend on env/: every start state on the
// lattice x, y in [-half, half], direction 0..3, and every sequence of n_step
// actions (rotate left, rotate right, forward; forward into the border stays).
// Row = [x, y, dir - 1, first action, x', y', dir' - 1] as in the dataset.
#pragma once

#include <cstdint>
#include <vector>

#include "align/kernel.h"

namespace maorl::align_test {

inline void gridworld_apply(int action, int half, int* x, int* y, int* dir) {
  if (action == 0) *dir = (*dir + 3) % 4;
  else if (action == 1) *dir = (*dir + 1) % 4;
  else {
    static const int dx[4] = {1, 0, -1, 0};
    static const int dy[4] = {0, 1, 0, -1};
    const int nx = *x + dx[*dir];
    const int ny = *y + dy[*dir];
    if (nx >= -half && nx <= half && ny >= -half && ny <= half) {
      *x = nx;
      *y = ny;
    }
  }
}

inline std::vector<float> gridworld_rows(int n_step = 2, int half = 9) {
  int sequences = 1;
  for (int i = 0; i < n_step; ++i) sequences *= 3;
  std::vector<float> rows;
  for (int y = -half; y <= half; ++y) {
    for (int x = -half; x <= half; ++x) {
      for (int dir = 0; dir < 4; ++dir) {
        for (int seq = 0; seq < sequences; ++seq) {
          int nx = x, ny = y, nd = dir, code = seq, first = 0;
          for (int i = 0; i < n_step; ++i) {
            const int action = code % 3;
            code /= 3;
            if (i == 0) first = action;
            gridworld_apply(action, half, &nx, &ny, &nd);
          }
          const float row[kTransitionWidth] = {(float)x, (float)y, (float)(dir - 1), (float)first,
                                               (float)nx, (float)ny, (float)(nd - 1)};
          rows.insert(rows.end(), row, row + kTransitionWidth);
        }
      }
    }
  }
  return rows;
}

}  // namespace maorl::align_test
