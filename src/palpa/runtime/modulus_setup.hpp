#pragma once
/// @file
/// The `modulus:` section of a session file: the product's live Young's
/// modulus stage (runtime/modulus_stage.hpp, issue 15 item 3) and the law
/// the haptic renderer takes its stiffness from. Every key is optional and
/// range-checked (io::ConfigError naming the file, key, value):
///
///   modulus:  enabled, rate_hz, render_law (strain_ratio | modulus),
///             k_per_kPa, stale_after_s, min_force_increment_N, force_window_s,
///             elevation_contact_width_m, domain_half_width_m, domain_depth_m,
///             element_size_m, poisson_ratio, iterations, warm_start,
///             warm_iterations, warm_detail_kept, cold_start_every, average_s

#include "palpa/haptics/stiffness.hpp"
#include "palpa/io/yaml_section.hpp"
#include "palpa/mechanics/modulus.hpp"

namespace palpa::runtime {

struct ModulusSetup {
  bool enabled = false; ///< run the modulus stage (and write modulus/ in the run folder)
  /// Maps per second the stage is fed at (one pair per 1/rate_hz of frame
  /// time); in lock-step runs also the latency of a map to the haptic loop.
  double rate_hz = 2.0;
  /// Pairs whose force changed by less than this between their frames are
  /// not reconstructed (the scale of E is ΔF: too small a ΔF is noise), N.
  double min_force_increment_N = 0.1;
  /// The force at a frame is the mean of the samples within ± this of its
  /// stamp (20 samples at 1 kHz: the sensor's noise, 0.03 N per sample in
  /// the paper scenario, falls ~4.5-fold; the palpation changes the force by
  /// < 0.05 N in 10 ms), s; 0: interpolated at the stamp.
  double force_window_s = 0.01;
  /// The renderer's law and its gain (haptics::StiffnessParams: law,
  /// k_per_kPa, modulus_stale_after_s); copied into the product's
  /// stiffness parameters by the session.
  haptics::RenderLaw render_law = haptics::RenderLaw::strain_ratio;
  double k_per_kPa = 6.25;
  double stale_after_s = 2.0;
  /// Maps start from the previous one (mechanics::ModulusStart::warm,
  /// params.warm_iterations iterations instead of params.iterations),
  /// every `cold_start_every`-th map (and the first, and the one after a
  /// failed map) cold (modulus.hpp "Warm start").
  bool warm_start = true;
  int cold_start_every = 8;
  /// Persistence: the published map is the pixel-wise mean of the maps
  /// whose post frames lie within this of the newest one's (0: each map
  /// alone), s. One map comes from one pair, and its E scales with that
  /// pair's ΔF: a map carries the noise of ΔF (0.1-0.5 N per pair) and of
  /// one strain estimate, and a bias with the pair's phase in the palpation
  /// cycle (ThreeStations.nominal, one map at a time: the rendered stiffness
  /// over background, binned by the palpation's phase when rendered, had
  /// medians of 166-185 N/m at mid-force and 240-270 N/m near the turning
  /// points). 2 s, the paper's palpation period, averages a whole cycle.
  /// While the probe moves (teleoperation) it blurs the map by the probe's
  /// travel over that time; the haptic law reads the map in haptic feedback,
  /// where the probe palpates in place.
  double average_s = 2.0;
  static constexpr double kMaxAverage_s = 10.0;
  /// The reconstruction (the probe's arc and aperture are the RF frame's;
  /// the elevation contact width and the tissue block are set here).
  mechanics::ModulusParams params{};

  /// Throws std::invalid_argument naming the first bad field.
  void validate() const;
};

/// Reads `modulus:` of the session file's top-level mapping into `m`.
void read_modulus(const io::YamlSection& top, ModulusSetup& m);

} // namespace palpa::runtime
