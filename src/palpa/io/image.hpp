#pragma once
/// @file
/// Pre-scan ultrasound images: RF frames (int16) and per-pixel maps (float),
/// with the probe geometry UsTK attaches to them (DESIGN.md, "Data formats").
///
/// Memory layout: each scan line is contiguous, `data[u * samples + v]` for
/// scan line `u` (lateral index) and sample `v` (axial index). This is the
/// order a scanner streams and the one line-wise estimators want. On disk an
/// RF_2D MetaImage holds the same order (UsTK's layout); a float map is
/// stored in MetaIO order (line index fastest) and transposed by the reader
/// and writer (metaimage.hpp, table of layouts).

#include <cstddef>
#include <cstdint>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace palpa::io {

/// Geometry of the transducer and of the sampling, as in UsTK's
/// usImagePreScanSettings / usTransducerSettings.
/// Millimetres per metre: MetaImage, PLUS and OpenIGTLink give lengths in mm, palpa in m.
inline constexpr double kMmPerM = 1000.0;

struct ProbeGeometry {
  bool convex = true;                  ///< IsTransducerConvex
  double transducer_radius_m = 0.0398; ///< TransducerRadius (convex only; 0 for linear)
  double scan_line_pitch = 0.01068;    ///< ScanLinePitch: rad if convex, m if linear
  double transmit_frequency_hz = 4.5e6;
  double sampling_frequency_hz = 40e6;
  double axial_resolution_m = 1.953e-5; ///< AxialResolution: metres per sample

  /// Lateral metres between neighbouring scan lines at `depth_m` below the
  /// transducer: the arc of one angular pitch at radius R + depth if convex,
  /// the pitch if linear.
  [[nodiscard]] double line_spacing_m(double depth_m = 0.0) const noexcept {
    return convex ? scan_line_pitch * (transducer_radius_m + depth_m) : scan_line_pitch;
  }

  friend bool operator==(const ProbeGeometry&, const ProbeGeometry&) = default;
};

/// A 2-D pre-scan image of `lines` scan lines by `samples` samples.
///
/// For maps estimated on a decimated grid (strain, confidence), `offset` and
/// `spacing` give the grid in the RF pixel units of the source frame: element
/// (i, j) sits at scan line `offset[0] + i * spacing[0]` and sample
/// `offset[1] + j * spacing[1]`. An RF frame has offset 0 and spacing 1.
template <class T>
struct PreScanImage {
  ProbeGeometry geometry{};
  int lines = 0;
  int samples = 0;
  std::vector<T> data; ///< data[u * samples + v]
  double timestamp_s = 0.0;
  std::uint64_t frame_id = 0;
  double offset[2] = {0.0, 0.0};  ///< grid origin in source RF pixels (line, sample)
  double spacing[2] = {1.0, 1.0}; ///< grid step in source RF pixels (line, sample)

  PreScanImage() = default;
  PreScanImage(const ProbeGeometry& g, int n_lines, int n_samples)
      : geometry(g), lines(n_lines), samples(n_samples) {
    if (n_lines <= 0 || n_samples <= 0) {
      throw std::invalid_argument("PreScanImage: lines and samples must be positive, got " +
                                  std::to_string(n_lines) + " x " + std::to_string(n_samples));
    }
    data.assign(static_cast<std::size_t>(n_lines) * static_cast<std::size_t>(n_samples), T{});
  }

  [[nodiscard]] std::size_t size() const noexcept { return data.size(); }
  [[nodiscard]] T& at(int u, int v) noexcept {
    return data[static_cast<std::size_t>(u) * static_cast<std::size_t>(samples) +
                static_cast<std::size_t>(v)];
  }
  [[nodiscard]] const T& at(int u, int v) const noexcept {
    return data[static_cast<std::size_t>(u) * static_cast<std::size_t>(samples) +
                static_cast<std::size_t>(v)];
  }
  /// Scan line `u` as a contiguous span of `samples` values.
  [[nodiscard]] std::span<const T> line(int u) const noexcept {
    return {data.data() + static_cast<std::size_t>(u) * static_cast<std::size_t>(samples),
            static_cast<std::size_t>(samples)};
  }
  [[nodiscard]] std::span<T> line(int u) noexcept {
    return {data.data() + static_cast<std::size_t>(u) * static_cast<std::size_t>(samples),
            static_cast<std::size_t>(samples)};
  }
};

using RfFrame = PreScanImage<std::int16_t>; ///< MET_SHORT on disk
using FloatMap = PreScanImage<float>;       ///< MET_FLOAT on disk (strain, confidence)

} // namespace palpa::io
