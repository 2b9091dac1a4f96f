#include "palpa/runtime/modulus_report.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <fmt/format.h>

#include "palpa/io/metaimage.hpp"
#include "palpa/mechanics/fem.hpp"

namespace palpa::runtime {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double median(std::vector<double>& v) {
  if (v.empty()) {
    return kNaN;
  }
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// The interior medians of inclusion k of the maps of one phase (MapMedians
// is ModulusSnapshots' own: deduced, not named).
template <class Maps>
std::vector<double> interior_medians(const Maps& maps, Mode phase, std::size_t k) {
  std::vector<double> in;
  for (const auto& mm : maps) {
    if (mm.phase == phase && std::isfinite(mm.interior[k])) {
      in.push_back(mm.interior[k]);
    }
  }
  return in;
}

std::string kpa(double pa) {
  return std::isfinite(pa) ? fmt::format("{:.1f}", pa * 1e-3) : "n/a";
}

} // namespace

void true_modulus_map(const sim::Phantom& phantom, const sim::ProbeParams& probe,
                      const Eigen::Isometry3d& ph_M_cp, io::FloatMap& truth, std::vector<int>& region) {
  region.assign(truth.data.size(), -2);
  for (int i = 0; i < truth.lines; ++i) {
    for (int j = 0; j < truth.samples; ++j) {
      const Eigen::Vector3d p_ph = ph_M_cp * sim::map_pixel(probe, truth, i, j).p_cp;
      const std::size_t k =
          static_cast<std::size_t>(i) * static_cast<std::size_t>(truth.samples) + static_cast<std::size_t>(j);
      if (phantom.inside(p_ph)) {
        region[k] = phantom.region(p_ph);
        truth.data[k] = static_cast<float>(phantom.modulus_at(p_ph));
      } else {
        truth.data[k] = std::numeric_limits<float>::quiet_NaN();
      }
    }
  }
}

void inclusion_interiors(const sim::Phantom& phantom, const sim::ProbeParams& probe, const FrameTruth& f,
                         const io::FloatMap& grid, std::vector<int>& interior) {
  interior.assign(grid.data.size(), -1);
  if (!f.solution || f.solution->empty() || phantom.inclusions.empty()) {
    return;
  }
  // The scoring regions with no margin: label k >= 0 is inclusion k's
  // interior, the tissue the pixel images traced back to its material point.
  sim::StrainWorkspace ws(f.solution->mesh.dofs());
  std::vector<std::int16_t> labels(grid.data.size());
  sim::imaged_regions(phantom, *f.solution, probe, f.ph_M_cp, f.indentation_m, 0.0, grid, ws, labels);
  std::transform(labels.begin(), labels.end(), interior.begin(),
                 [](std::int16_t l) { return l >= 0 ? static_cast<int>(l) : -1; });
}

ModulusSnapshots::ModulusSnapshots(std::filesystem::path run_dir, const SessionConfig& cfg,
                                   const io::RfFrame& frame_tpl, const io::FloatMap& strain_tpl,
                                   const mechanics::ModulusParams& params)
    : dir_(std::move(run_dir)), cfg_(cfg), ring_(256), modes_(256, Mode::idle), truth_(strain_tpl),
      params_(params), ws_(params, {frame_tpl.geometry, frame_tpl.lines}, strain_tpl),
      truth_strain_(strain_tpl) {
  // The simulator's true strain maps are per reference length at material
  // points (sim::axial_strain_map), not of the deformed tissue as imaged.
  params_.deformed_configuration = false;
  std::filesystem::create_directories(dir_ / "modulus");
  const std::filesystem::path csv = dir_ / "modulus" / "maps.csv";
  maps_csv_.open(csv);
  if (!maps_csv_) {
    throw std::runtime_error(fmt::format("cannot write {}", csv.string()));
  }
  maps_csv_ << "t_s,phase,warm,pre_push,post_push,pair_dt_s,force_pre_N,force_increment_N,force_pre_true_N,"
               "force_increment_true_N,background_est_pa,background_true_pa";
  for (std::size_t i = 1; i <= cfg.world.scenario.phantom.inclusions.size(); ++i) {
    maps_csv_ << fmt::format(",inclusion{0}_est_pa,inclusion{0}_true_pa", i);
  }
  for (std::size_t i = 1; i <= cfg.world.scenario.phantom.inclusions.size(); ++i) {
    maps_csv_ << fmt::format(",inclusion{0}_interior_est_pa,inclusion{0}_interior_pixels", i);
  }
  maps_csv_ << '\n';
}

void ModulusSnapshots::on_published(const PublishedModulus& m) {
  const FrameTruth& f = ring_[m.post_push % ring_.size()];
  true_modulus_map(cfg_.world.scenario.phantom, cfg_.world.scenario.probe, f.ph_M_cp, truth_, region_);
  const std::size_t n_inc = cfg_.world.scenario.phantom.inclusions.size();
  std::vector<std::vector<double>> est(n_inc + 1), tru(n_inc + 1); // [0] background
  for (std::size_t k = 0; k < region_.size(); ++k) {
    const float e = m.modulus.data[k];
    if (region_[k] < -1 || !std::isfinite(e)) {
      continue;
    }
    const int label = region_[k] + 1; // 0: background
    const auto slot = static_cast<std::size_t>(label);
    est[slot].push_back(e);
    tru[slot].push_back(truth_.data[k]);
  }
  MapMedians mm{modes_[m.post_push % modes_.size()], {}, {}, {}};
  for (std::size_t i = 0; i <= n_inc; ++i) {
    mm.est.push_back(median(est[i]));
    mm.tru.push_back(median(tru[i]));
  }
  // Interiors: the pixels at their material points in the pre frame (the
  // reconstruction's configuration, modulus.hpp).
  const FrameTruth& pre_f = ring_[m.pre_push % ring_.size()];
  inclusion_interiors(cfg_.world.scenario.phantom, cfg_.world.scenario.probe, pre_f, m.modulus, interior_);
  std::vector<std::vector<double>> in_est(n_inc);
  for (std::size_t k = 0; k < interior_.size(); ++k) {
    const float e = m.modulus.data[k];
    if (interior_[k] >= 0 && std::isfinite(e)) {
      in_est[static_cast<std::size_t>(interior_[k])].push_back(e);
    }
  }
  std::vector<int> in_pixels;
  for (std::size_t i = 0; i < n_inc; ++i) {
    in_pixels.push_back(static_cast<int>(in_est[i].size()));
    mm.interior.push_back(median(in_est[i]));
  }
  // The per-map log: the forces the stage took beside the frames' true ones.
  const auto true_force = [](const FrameTruth& t) {
    return t.solution ? t.solution->force_N(t.indentation_m) : kNaN;
  };
  maps_csv_ << fmt::format("{:.4f},{},{},{},{},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.0f},{:.0f}",
                           m.timestamp_s - clock0_, to_string(mm.phase), m.warm ? 1 : 0, m.pre_push,
                           m.post_push, m.timestamp_s - m.pre_timestamp_s, m.force_pre_N, m.force_increment_N,
                           true_force(pre_f), true_force(f) - true_force(pre_f), mm.est[0], mm.tru[0]);
  for (std::size_t i = 1; i <= n_inc; ++i) {
    maps_csv_ << fmt::format(",{:.0f},{:.0f}", mm.est[i], mm.tru[i]);
  }
  for (std::size_t i = 0; i < n_inc; ++i) {
    maps_csv_ << fmt::format(",{:.0f},{}", mm.interior[i], in_pixels[i]);
  }
  maps_csv_ << '\n' << std::flush;
  maps_.push_back(std::move(mm));
  if (pending_.empty()) {
    return;
  }
  const Request r = pending_.front();
  pending_.erase(pending_.begin());
  ModulusComparison c;
  c.label = r.label;
  c.t_s = r.t;
  c.map_t_s = m.timestamp_s - clock0_;
  c.force_pre_N = m.force_pre_N;
  c.force_increment_N = m.force_increment_N;
  c.file = fmt::format("modulus/{}_t{:06.2f}.mhd", r.label, r.t);
  io::write(dir_ / c.file, m.modulus);
  io::write(dir_ / fmt::format("modulus/{}_t{:06.2f}_truth.mhd", r.label, r.t), truth_);
  // The same pair from its true strain (same forces), if one FEM solution holds both frames.
  const FrameTruth& pre = ring_[m.pre_push % ring_.size()];
  std::vector<std::vector<double>> from_truth(n_inc + 1);
  if (pre.solution && pre.solution == f.solution) {
    const auto dofs = static_cast<Eigen::Index>(pre.solution->mesh.dofs());
    if (!strain_ws_ || strain_ws_->u1.size() != dofs) {
      strain_ws_ = std::make_unique<sim::StrainWorkspace>(static_cast<int>(dofs));
    }
    sim::axial_strain_map(*pre.solution, cfg_.world.scenario.probe, pre.ph_M_cp, pre.indentation_m,
                          f.indentation_m, *strain_ws_, truth_strain_);
    c.from_truth = mechanics::reconstruct(params_, ws_, truth_strain_, m.force_pre_N, m.force_increment_N) ==
                   mechanics::ModulusStatus::ok;
    for (std::size_t k = 0; c.from_truth && k < region_.size(); ++k) {
      const float e = ws_.modulus.data[k];
      const int label = region_[k] + 1;
      if (label >= 0 && std::isfinite(e)) {
        from_truth[static_cast<std::size_t>(label)].push_back(e);
      }
    }
  }
  c.background_from_truth = median(from_truth[0]);
  for (std::size_t i = 1; i <= n_inc; ++i) {
    c.inclusion_from_truth.push_back(median(from_truth[i]));
  }
  c.background_est = median(est[0]);
  c.background_true = median(tru[0]);
  for (std::size_t i = 1; i <= n_inc; ++i) {
    c.inclusion_pixels.push_back(static_cast<int>(est[i].size()));
    c.inclusion_est.push_back(median(est[i]));
    c.inclusion_true.push_back(median(tru[i]));
    c.interior_est.push_back(maps_.back().interior[i - 1]);
  }
  comparisons.push_back(std::move(c));
}

std::vector<ModulusPhaseSummary> ModulusSnapshots::phase_summaries() const {
  std::vector<ModulusPhaseSummary> out;
  const std::size_t n_inc = cfg_.world.scenario.phantom.inclusions.size();
  std::vector<Mode> order;
  for (const MapMedians& mm : maps_) {
    if (std::find(order.begin(), order.end(), mm.phase) == order.end()) {
      order.push_back(mm.phase);
    }
  }
  for (const Mode phase : order) {
    ModulusPhaseSummary ps;
    ps.phase = phase;
    for (std::size_t i = 0; i <= n_inc; ++i) {
      std::vector<double> est, tru;
      for (const MapMedians& mm : maps_) {
        if (mm.phase == phase && std::isfinite(mm.est[i])) {
          est.push_back(mm.est[i]);
          tru.push_back(mm.tru[i]);
        }
      }
      if (i == 0) {
        ps.maps = static_cast<int>(std::count_if(
            maps_.begin(), maps_.end(), [phase](const MapMedians& mm) { return mm.phase == phase; }));
        ps.background_est = median(est);
        ps.background_true = median(tru);
      } else {
        ps.inclusion_maps.push_back(static_cast<int>(est.size()));
        ps.inclusion_est.push_back(median(est));
        ps.inclusion_true.push_back(median(tru));
        std::vector<double> in = interior_medians(maps_, phase, i - 1);
        ps.interior_maps.push_back(static_cast<int>(in.size()));
        ps.interior_est.push_back(median(in));
      }
    }
    out.push_back(std::move(ps));
  }
  return out;
}

std::string modulus_stage_note(const ModulusStage& stage, double simulated_s) {
  const double span = stage.last_published_s() - stage.first_published_s();
  return fmt::format(
      "modulus stage: {} maps published in {:.1f} s of timeline ({:.2f} maps/s over the span of their "
      "frames; {} of them warm-started from the map before; each the mean of {:.1f} reconstructions, "
      "those of the last {:.1f} s), {:.0f} ms wall per reconstruction (mean, "
      "its own thread: at most {:.1f} maps/s) of which {:.0f} ms CPU (the thread had {:.0f} % of a core "
      "while busy); pairs taken {}, dropped while busy {}, skipped for |dF| too small or no force sample "
      "{}, failed {}",
      stage.published(), simulated_s, stage.published() > 1 ? (stage.published() - 1) / span : 0.0,
      stage.warm_maps(), stage.mean_maps_averaged(), stage.average_s(), stage.mean_ms_per_map(),
      1000.0 / stage.mean_ms_per_map(), stage.mean_cpu_ms_per_map(),
      100.0 * stage.mean_cpu_ms_per_map() / stage.mean_ms_per_map(), stage.taken(), stage.dropped_busy(),
      stage.skipped_force(), stage.failed());
}

void modulus_notes(const ModulusStage& stage, const ModulusSnapshots& snaps, double simulated_s,
                   std::vector<std::string>& notes) {
  notes.push_back(modulus_stage_note(stage, simulated_s));
  const auto vs = [](double est, double tru) {
    return std::isfinite(est) && std::isfinite(tru) && tru > 0.0
               ? fmt::format("{} kPa (true {}, {:+.1f} %)", kpa(est), kpa(tru), 100.0 * (est / tru - 1.0))
               : std::string("n/a");
  };
  for (const ModulusPhaseSummary& ps : snaps.phase_summaries()) {
    std::string line = fmt::format("modulus vs truth per phase, {} ({} maps, medians of the maps' medians): "
                                   "background {}",
                                   to_string(ps.phase), ps.maps, vs(ps.background_est, ps.background_true));
    for (std::size_t i = 0; i < ps.inclusion_est.size(); ++i) {
      line += ps.inclusion_maps[i] > 0
                  ? fmt::format("; inclusion {} {} in {} maps, interior {} in {} maps", i + 1,
                                vs(ps.inclusion_est[i], ps.inclusion_true[i]), ps.inclusion_maps[i],
                                vs(ps.interior_est[i], ps.inclusion_true[i]), ps.interior_maps[i])
                  : fmt::format("; inclusion {} not imaged", i + 1);
    }
    notes.push_back(line);
  }
  for (const ModulusComparison& c : snaps.comparisons) {
    std::string line = fmt::format(
        "modulus vs truth, {} at t = {:.2f} s ({}, map of t = {:.2f} s, F_pre {:.2f} N, dF {:.3f} N): "
        "background {} kPa (true {})",
        c.label, c.t_s, c.file, c.map_t_s, c.force_pre_N, c.force_increment_N, kpa(c.background_est),
        kpa(c.background_true));
    for (std::size_t i = 0; i < c.inclusion_est.size(); ++i) {
      line += c.inclusion_pixels[i] > 0
                  ? fmt::format("; inclusion {} {} kPa (true {}, interior {} kPa)", i + 1,
                                kpa(c.inclusion_est[i]), kpa(c.inclusion_true[i]), kpa(c.interior_est[i]))
                  : fmt::format("; inclusion {} not imaged", i + 1);
    }
    if (c.from_truth) {
      line += fmt::format("; the same pair from its true strain: background {} kPa",
                          kpa(c.background_from_truth));
      for (std::size_t i = 0; i < c.inclusion_from_truth.size(); ++i) {
        line += fmt::format(", inclusion {} {}", i + 1, kpa(c.inclusion_from_truth[i]));
      }
    }
    notes.push_back(line);
  }
}

} // namespace palpa::runtime
