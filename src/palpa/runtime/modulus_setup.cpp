#include "palpa/runtime/modulus_setup.hpp"

#include <cmath>

#include "palpa/util/require.hpp"

namespace palpa::runtime {

void ModulusSetup::validate() const {
  const ParamCheck require("modulus");
  require(std::isfinite(rate_hz) && rate_hz > 0.0 && rate_hz <= 40.0, "rate_hz", rate_hz,
          "a rate in (0, 40] maps/s");
  require(std::isfinite(min_force_increment_N) && min_force_increment_N > 0.0, "min_force_increment_N",
          min_force_increment_N, "a force > 0 N");
  require(std::isfinite(force_window_s) && force_window_s >= 0.0 && force_window_s <= 0.5, "force_window_s",
          force_window_s, "a half-width in [0, 0.5] s");
  require(std::isfinite(k_per_kPa) && k_per_kPa > 0.0, "k_per_kPa", k_per_kPa, "a gain > 0 N/m per kPa");
  require(params.warm_iterations >= 1 && params.warm_iterations <= params.iterations, "warm_iterations",
          params.warm_iterations, "iterations (forward models) in [1, iterations]");
  require(cold_start_every >= 1 && cold_start_every <= 1000, "cold_start_every", cold_start_every,
          "a count of maps in [1, 1000]");
  require(std::isfinite(stale_after_s) && stale_after_s > 0.0, "stale_after_s", stale_after_s,
          "a time > 0 s");
  require(std::isfinite(average_s) && average_s >= 0.0 && average_s <= kMaxAverage_s, "average_s", average_s,
          "a time in [0, 10] s");
}

void read_modulus(const io::YamlSection& top, ModulusSetup& m) {
  const io::YamlSection s = top.section(
      "modulus", {"enabled", "rate_hz", "render_law", "k_per_kPa", "stale_after_s", "min_force_increment_N",
                  "force_window_s", "elevation_contact_width_m", "domain_half_width_m", "domain_depth_m",
                  "element_size_m", "poisson_ratio", "iterations", "warm_start", "warm_iterations",
                  "warm_detail_kept", "cold_start_every", "average_s"});
  s.boolean("enabled", m.enabled);
  s.real("rate_hz", m.rate_hz, 0.0, 40.0, true);
  int law = static_cast<int>(m.render_law);
  s.choice("render_law", law, {"strain_ratio", "modulus"}); // in haptics::RenderLaw order
  m.render_law = static_cast<haptics::RenderLaw>(law);
  s.real("k_per_kPa", m.k_per_kPa, 0.0, 1e3, true);
  s.real("stale_after_s", m.stale_after_s, 0.0, 60.0, true);
  s.real("min_force_increment_N", m.min_force_increment_N, 0.0, 10.0, true);
  s.real("force_window_s", m.force_window_s, 0.0, 0.5);
  s.real("average_s", m.average_s, 0.0, ModulusSetup::kMaxAverage_s);
  auto& p = m.params;
  s.real("elevation_contact_width_m", p.probe.elevation_contact_width_m, 0.0, 0.2, true);
  double half_width = 0.5 * (p.domain_x_max_m - p.domain_x_min_m);
  s.real("domain_half_width_m", half_width, 0.01, 1.0);
  p.domain_x_min_m = -half_width;
  p.domain_x_max_m = half_width;
  s.real("domain_depth_m", p.domain_depth_m, 0.01, 1.0);
  s.real("element_size_m", p.element_size_m, 5e-4, 0.02);
  s.real("poisson_ratio", p.poisson_ratio, 0.0, 0.4999, true);
  s.integer("iterations", p.iterations, 1, 50);
  s.boolean("warm_start", m.warm_start);
  s.integer("warm_iterations", p.warm_iterations, 1, 50);
  s.real("warm_detail_kept", p.warm_detail_kept, 0.0, 0.99);
  s.integer("cold_start_every", m.cold_start_every, 1, 1000);
}

} // namespace palpa::runtime
