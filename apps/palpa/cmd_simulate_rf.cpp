// palpa simulate-rf: an RF sequence of the simulated phantom under a
// sinusoidal (palpation-like) indentation, with the ground truth for each
// consecutive pair of frames (axial strain map, contact force). Thin wiring
// of palpa::sim: load the scenario, solve the section once (the probe only
// moves along its axis here), then per frame synthesise and write.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>

#include <fmt/format.h>

#include "commands.hpp"
#include "palpa/io/metaimage.hpp"
#include "palpa/runtime/session_config.hpp"
#include "palpa/sim/contact.hpp"
#include "palpa/sim/rf.hpp"
#include "palpa/sim/scenario.hpp"

namespace palpa::apps {

void add_simulate_rf(CLI::App& app, CommandList& commands) {
  auto* sub = app.add_subcommand(
      "simulate-rf", "RF frames of the simulated phantom under a sinusoidal indentation, with the "
                     "ground-truth axial strain map and contact force of each consecutive pair");
  struct Options {
    std::string scenario;
    int frames = 10;
    std::string out;
    int strain_step = 16;
  };
  auto opt = std::make_shared<Options>();
  sub->add_option("--scenario", opt->scenario, "Scenario file (YAML), e.g. scenarios/default.yaml")
      ->required();
  sub->add_option("--frames", opt->frames, "Number of RF frames (>= 2 for one pair)")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  sub->add_option("--out", opt->out, "Output folder")->required();
  sub->add_option("--strain-step", opt->strain_step,
                  "Axial step of the strain maps in RF samples (lines are kept)")
      ->check(CLI::Range(1, 4096))
      ->capture_default_str();
  commands.add(sub, [opt] {
    // A session scenario (scenarios/paper.yaml) also works: its session sections are skipped.
    const sim::Scenario sc = sim::load_scenario(opt->scenario, runtime::session_sections());
    const std::filesystem::path dir(opt->out);
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec) {
      throw std::runtime_error("cannot create output folder '" + dir.string() + "': " + ec.message());
    }
    // Probe pose: the scenario's lateral/elevation position and yaw, apex at depth d(t).
    Eigen::Isometry3d ph_M_cp = Eigen::Isometry3d::Identity();
    ph_M_cp.linear() = Eigen::AngleAxisd(sc.pose.yaw_rad, Eigen::Vector3d::UnitY()).toRotationMatrix();
    ph_M_cp.translation() = Eigen::Vector3d(sc.pose.lateral_m, 0.0, sc.pose.elevation_m);

    sim::ContactSolver solver(sc.probe, sc.fem);
    sim::ContactSolution solution;
    solver.solve(sc.phantom, ph_M_cp, solution);
    sim::RfSimulator rf(sc);
    io::RfFrame frame = rf.make_frame();
    const int map_samples = (sc.probe.samples + opt->strain_step - 1) / opt->strain_step;
    io::FloatMap strain(frame.geometry, sc.probe.lines, map_samples);
    strain.spacing[1] = opt->strain_step;
    sim::StrainWorkspace ws(solution.mesh.dofs());

    const auto frames_csv = dir / "frames.csv";
    const auto pairs_csv = dir / "pairs.csv";
    std::ofstream fcsv(frames_csv);
    std::ofstream pcsv(pairs_csv);
    if (!fcsv || !pcsv) {
      throw std::runtime_error("cannot write '" + frames_csv.string() + "' or '" + pairs_csv.string() + "'");
    }
    fcsv << "frame,frame_id,t_s,indentation_m,force_N,rf_file\n";
    pcsv << "pair,frame_a,frame_b,t_a_s,t_b_s,indentation_a_m,indentation_b_m,force_a_N,force_b_N,"
            "strain_file\n";
    const double period_s = 1.0 / sc.rf.frame_rate_hz;
    double prev_d = 0.0;
    double prev_t = 0.0;
    for (int k = 0; k < opt->frames; ++k) {
      const double t = k * period_s;
      const double d = sc.palpation.indentation_m(t);
      ph_M_cp.translation().y() = d;
      if (!rf.synthesize(solution, ph_M_cp, t, static_cast<std::uint64_t>(k) + 1, frame)) {
        throw std::runtime_error("RF synthesis failed (frame or mesh size mismatch)");
      }
      const std::string rf_name = fmt::format("rf_{:05d}.mhd", k);
      io::write(dir / rf_name, frame);
      const double f = solution.force_N(d);
      fcsv << fmt::format("{},{},{:.6f},{:.9g},{:.9g},{}\n", k, k + 1, t, d, f, rf_name);
      if (k > 0) {
        // Ground truth of pair (k-1, k) on the geometry of frame k-1.
        ph_M_cp.translation().y() = prev_d;
        sim::axial_strain_map(solution, sc.probe, ph_M_cp, prev_d, d, ws, strain);
        strain.timestamp_s = prev_t;
        strain.frame_id = static_cast<std::uint64_t>(k); // id of frame a
        const std::string s_name = fmt::format("strain_{:05d}_{:05d}.mhd", k - 1, k);
        io::write(dir / s_name, strain);
        pcsv << fmt::format("{},{},{},{:.6f},{:.6f},{:.9g},{:.9g},{:.9g},{:.9g},{}\n", k - 1, k - 1, k,
                            prev_t, t, prev_d, d, solution.force_N(prev_d), f, s_name);
      }
      prev_d = d;
      prev_t = t;
    }
    fcsv.close();
    pcsv.close();
    if (!fcsv || !pcsv) {
      throw std::runtime_error("error while writing '" + frames_csv.string() + "' or '" + pairs_csv.string() +
                               "'");
    }
    std::cout << fmt::format("simulate-rf: {} frames of {} x {} written to {} ({} pairs of truth)\n",
                             opt->frames, sc.probe.lines, sc.probe.samples, dir.string(),
                             std::max(0, opt->frames - 1));
    std::cout << fmt::format("  FEM: {} dofs, {} contact candidates; force {:.3f}..{:.3f} N over "
                             "indentation {:.2f}..{:.2f} mm\n",
                             solution.mesh.dofs(), solution.candidate_dof.size(),
                             solution.force_N(sc.palpation.mean_indentation_m - sc.palpation.amplitude_m),
                             solution.force_N(sc.palpation.mean_indentation_m + sc.palpation.amplitude_m),
                             1e3 * (sc.palpation.mean_indentation_m - sc.palpation.amplitude_m),
                             1e3 * (sc.palpation.mean_indentation_m + sc.palpation.amplitude_m));
    return 0;
  });
}

} // namespace palpa::apps
