#pragma once
// Strain maps shared by the haptics and runtime tests.
#include <algorithm>

#include "palpa/io/image.hpp"

namespace palpa::test {

/// A uniform strain map on a linear-probe grid: 64 lines (pitch 0.3 mm) ×
/// 400 samples with spacing 4 RF samples of 0.02 mm, i.e. 0.3 mm × 0.08 mm
/// cells, every element `value`.
inline io::FloatMap linear_strain_map(float value) {
  io::ProbeGeometry g;
  g.convex = false;
  g.transducer_radius_m = 0.0;
  g.scan_line_pitch = 3e-4;
  g.axial_resolution_m = 2e-5;
  io::FloatMap m(g, 64, 400);
  m.offset[0] = 0.0;
  m.offset[1] = 20.0;
  m.spacing[0] = 1.0;
  m.spacing[1] = 4.0;
  std::fill(m.data.begin(), m.data.end(), value);
  return m;
}

} // namespace palpa::test
