// palpa modulus: Young's modulus maps (Pa) from an RF pair and the measured
// contact force increment, or over a recorded/simulated sequence with its
// forces (pairs.csv of `palpa simulate-rf`). A thin adapter over
// palpa::elasto (strain) and palpa::mechanics (reconstruction): parse, read,
// estimate, reconstruct, write.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "palpa/elasto/estimator.hpp"
#include "palpa/io/metaimage.hpp"
#include "palpa/mechanics/modulus.hpp"

namespace palpa::apps {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct Options {
  std::string pre, post, out, sequence, strain;
  double force_increment_N = std::numeric_limits<double>::quiet_NaN();
  double force_pre_N = 5.0; // the paper's F0
  bool truth_strain = false;
  double min_force_increment_N = 0.02;
  bool json = false;
  mechanics::ModulusParams params;
};

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

void check_pair(const io::RfFrame& pre, const io::RfFrame& post, const std::string& pre_name,
                const std::string& post_name) {
  if (pre.lines != post.lines || pre.samples != post.samples || !(pre.geometry == post.geometry)) {
    throw std::runtime_error(fmt::format("{} ({} x {}) and {} ({} x {}) differ in size or probe geometry",
                                         pre_name, pre.lines, pre.samples, post_name, post.lines,
                                         post.samples));
  }
}

// Axial strain of a pair (elasto's two-pass estimate), compression positive.
io::FloatMap estimate_strain(const io::RfFrame& pre, const io::RfFrame& post, const std::string& what) {
  const elasto::EstimatorParams p;
  elasto::Workspace ws(p, pre.geometry, pre.lines, pre.samples);
  double prestretch = 0.0;
  const elasto::Status st =
      elasto::estimate_two_pass(p, ws, pre, post, elasto::Region{0, pre.lines, 0, pre.samples}, &prestretch);
  if (st != elasto::Status::ok) {
    throw std::runtime_error(what + ": strain estimation failed: " + elasto::to_string(st));
  }
  return ws.strain;
}

// A strain map given on the command line or in pairs.csv: MET_FLOAT,
// PALPA_MAP_2D, NaN allowed (invalid), of the RF frame's probe.
io::FloatMap read_strain(const fs::path& file, const io::RfFrame& rf) {
  io::FloatMap s = io::read_float_map(file, io::NanPolicy::allow);
  if (s.geometry.convex != rf.geometry.convex ||
      s.geometry.transducer_radius_m != rf.geometry.transducer_radius_m ||
      s.geometry.scan_line_pitch != rf.geometry.scan_line_pitch) {
    throw std::runtime_error(fmt::format("{}: probe geometry differs from the RF frame's", file.string()));
  }
  return s;
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  const auto k = static_cast<std::size_t>(std::clamp(q, 0.0, 1.0) * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

// Reconstruction of one pair and its summary.
nlohmann::json reconstruct_one(const Options& o, const io::FloatMap& strain, int rf_lines, double force_pre_N,
                               double force_increment_N, const std::string& what, const fs::path& out) {
  // The indenter is the transducer of the frames: its arc and aperture.
  mechanics::ModulusParams params = o.params;
  // The simulator's true strain maps (--truth-strain) are in the reference
  // configuration (sim::axial_strain_map); estimated strain is of the
  // deformed tissue (modulus.hpp "Configuration").
  params.deformed_configuration = !o.truth_strain;
  params.probe.radius_m = strain.geometry.transducer_radius_m;
  params.probe.half_aperture_rad = 0.5 * (rf_lines - 1) * strain.geometry.scan_line_pitch;
  const auto t0 = Clock::now();
  mechanics::ModulusWorkspace ws(params, {strain.geometry, rf_lines}, strain);
  const mechanics::ModulusStatus st =
      mechanics::reconstruct(params, ws, strain, force_pre_N, force_increment_N);
  const double elapsed_ms = ms_since(t0);
  if (st != mechanics::ModulusStatus::ok) {
    throw std::runtime_error(what + ": modulus reconstruction failed: " + mechanics::to_string(st));
  }
  if (!out.empty()) {
    io::write(out, ws.modulus);
  }
  std::vector<double> valid;
  valid.reserve(ws.modulus.size());
  for (const float v : ws.modulus.data) {
    if (std::isfinite(v)) {
      valid.push_back(v);
    }
  }
  nlohmann::json j;
  if (!out.empty()) {
    j["output"] = out.string();
  }
  j["elapsed_ms"] = elapsed_ms;
  j["median_modulus_pa"] = percentile(valid, 0.5);
  j["p10_modulus_pa"] = percentile(valid, 0.1);
  j["p90_modulus_pa"] = percentile(valid, 0.9);
  j["valid_fraction"] = static_cast<double>(valid.size()) / static_cast<double>(ws.modulus.size());
  j["force_pre_N"] = force_pre_N;
  j["force_increment_N"] = force_increment_N;
  j["model_indentation_pre_m"] = ws.indentation_pre_m;
  j["model_indentation_post_m"] = ws.indentation_post_m;
  j["updated_elements"] = ws.updated_elements;
  j["last_update"] = ws.update_history.empty() ? 0.0 : ws.update_history.back();
  j["grid"] = {{"lines", ws.modulus.lines},
               {"samples", ws.modulus.samples},
               {"offset", {ws.modulus.offset[0], ws.modulus.offset[1]}},
               {"spacing", {ws.modulus.spacing[0], ws.modulus.spacing[1]}}};
  return j;
}

nlohmann::json assumptions(const Options& o) {
  const auto& p = o.params;
  return {{"poisson_ratio", p.poisson_ratio},
          {"elevation_contact_width_m", p.probe.elevation_contact_width_m},
          {"domain_m", {p.domain_x_min_m, p.domain_x_max_m, p.domain_depth_m}},
          {"element_size_m", p.element_size_m},
          {"iterations", p.iterations},
          {"base", "fixed"}};
}

int run_pair(const Options& o) {
  if (!std::isfinite(o.force_increment_N) || o.force_increment_N == 0.0) {
    throw std::runtime_error(
        fmt::format("--force-increment {}: expected a non-zero force change in N between --pre and --post",
                    o.force_increment_N));
  }
  if (!std::isfinite(o.force_pre_N) || o.force_pre_N < 0.0) {
    throw std::runtime_error(fmt::format("--force-pre {}: expected a contact force >= 0 N", o.force_pre_N));
  }
  const io::RfFrame pre = io::read_rf(o.pre);
  io::FloatMap strain;
  if (!o.strain.empty()) {
    strain = read_strain(o.strain, pre);
  } else {
    const io::RfFrame post = io::read_rf(o.post);
    check_pair(pre, post, o.pre, o.post);
    strain = estimate_strain(pre, post, o.pre + " -> " + o.post);
  }
  nlohmann::json j = reconstruct_one(o, strain, pre.lines, o.force_pre_N, o.force_increment_N, o.pre,
                                     o.out.empty() ? fs::path{} : fs::path(o.out));
  j["strain_source"] = o.strain.empty() ? "estimated from RF" : o.strain;
  j["assumptions"] = assumptions(o);
  if (o.json) {
    std::cout << j.dump() << "\n";
  } else {
    std::cout << fmt::format(
        "modulus: median {:.1f} kPa (p10 {:.1f}, p90 {:.1f}) on {:.1f} % of the {} x {} grid, "
        "F_pre {:.3f} N, dF {:+.3f} N, in {:.0f} ms{}\n",
        1e-3 * j["median_modulus_pa"].get<double>(), 1e-3 * j["p10_modulus_pa"].get<double>(),
        1e-3 * j["p90_modulus_pa"].get<double>(), 100.0 * j["valid_fraction"].get<double>(), strain.lines,
        strain.samples, o.force_pre_N, o.force_increment_N, j["elapsed_ms"].get<double>(),
        o.out.empty() ? "" : " -> " + o.out);
  }
  return 0;
}

// pairs.csv of `palpa simulate-rf` (or a recording in its layout): a header
// row, comma-separated, no quoting.
struct PairRow {
  int frame_a = 0, frame_b = 0;
  double force_a_N = 0.0, force_b_N = 0.0;
  std::string strain_file;
};

std::vector<PairRow> read_pairs(const fs::path& csv) {
  std::ifstream in(csv);
  if (!in) {
    throw std::runtime_error("--sequence: cannot read '" + csv.string() +
                             "' (pairs.csv with the contact forces)");
  }
  const auto split = [](const std::string& line) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) {
      cells.push_back(c);
    }
    return cells;
  };
  std::string line;
  std::getline(in, line);
  const auto header = split(line);
  std::map<std::string, std::size_t> col;
  for (std::size_t i = 0; i < header.size(); ++i) {
    col[header[i]] = i;
  }
  for (const char* need : {"frame_a", "frame_b", "force_a_N", "force_b_N"}) {
    if (col.count(need) == 0) {
      throw std::runtime_error(fmt::format("{}: no column '{}' in the header", csv.string(), need));
    }
  }
  std::vector<PairRow> rows;
  int line_no = 1;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty()) {
      continue;
    }
    const auto cells = split(line);
    const auto number = [&](const char* name) {
      const std::size_t c = col.at(name);
      std::size_t used = 0;
      double v = std::numeric_limits<double>::quiet_NaN();
      try {
        v = c < cells.size() ? std::stod(cells[c], &used) : v;
      } catch (const std::exception&) {
        used = 0;
      }
      if (c >= cells.size() || used != cells[c].size() || !std::isfinite(v)) {
        throw std::runtime_error(fmt::format("{}:{}: column '{}' = '{}' is not a finite number", csv.string(),
                                             line_no, name, c < cells.size() ? cells[c] : ""));
      }
      return v;
    };
    PairRow r;
    r.frame_a = static_cast<int>(number("frame_a"));
    r.frame_b = static_cast<int>(number("frame_b"));
    r.force_a_N = number("force_a_N");
    r.force_b_N = number("force_b_N");
    if (col.count("strain_file") != 0 && col["strain_file"] < cells.size()) {
      r.strain_file = cells[col["strain_file"]];
    }
    rows.push_back(r);
  }
  if (rows.empty()) {
    throw std::runtime_error(csv.string() + ": no pair rows");
  }
  return rows;
}

int run_sequence(const Options& o) {
  const fs::path dir(o.sequence);
  if (!fs::is_directory(dir)) {
    throw std::runtime_error("--sequence '" + dir.string() + "' is not a folder");
  }
  if (o.out.empty()) {
    throw std::runtime_error("--sequence needs --out DIR (the folder for the modulus maps)");
  }
  const std::vector<PairRow> pairs = read_pairs(dir / "pairs.csv");
  const fs::path out(o.out);
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) {
    throw std::runtime_error("cannot create output folder '" + out.string() + "': " + ec.message());
  }
  const auto rf_path = [&](int k) { return dir / fmt::format("rf_{:05d}.mhd", k); };
  nlohmann::json maps = nlohmann::json::array();
  int skipped = 0;
  for (const PairRow& r : pairs) {
    const double df = r.force_b_N - r.force_a_N;
    if (std::abs(df) < o.min_force_increment_N) {
      ++skipped;
      continue;
    }
    const io::RfFrame pre = io::read_rf(rf_path(r.frame_a));
    io::FloatMap strain;
    if (o.truth_strain) {
      if (r.strain_file.empty()) {
        throw std::runtime_error(fmt::format("--truth-strain: pair ({}, {}) of {} has no strain_file",
                                             r.frame_a, r.frame_b, (dir / "pairs.csv").string()));
      }
      strain = read_strain(dir / r.strain_file, pre);
    } else {
      const io::RfFrame post = io::read_rf(rf_path(r.frame_b));
      check_pair(pre, post, rf_path(r.frame_a).string(), rf_path(r.frame_b).string());
      strain = estimate_strain(pre, post, rf_path(r.frame_a).string());
    }
    const fs::path file = out / fmt::format("modulus_{:05d}_{:05d}.mhd", r.frame_a, r.frame_b);
    nlohmann::json j =
        reconstruct_one(o, strain, pre.lines, r.force_a_N, df, rf_path(r.frame_a).string(), file);
    j["pre_frame"] = r.frame_a;
    j["post_frame"] = r.frame_b;
    if (!o.json) {
      std::cout << fmt::format(
          "pair ({:5d}, {:5d}): F_pre {:.3f} N, dF {:+.3f} N: median {:.1f} kPa in {:.0f} ms -> {}\n",
          r.frame_a, r.frame_b, r.force_a_N, df, 1e-3 * j["median_modulus_pa"].get<double>(),
          j["elapsed_ms"].get<double>(), file.string());
    }
    maps.push_back(j);
  }
  if (maps.empty()) {
    throw std::runtime_error(fmt::format("--sequence '{}': no pair with |force increment| >= {} N "
                                         "(--min-force-increment)",
                                         dir.string(), o.min_force_increment_N));
  }
  if (o.json) {
    std::cout << nlohmann::json{{"maps", maps},
                                {"skipped_pairs", skipped},
                                {"strain_source",
                                 o.truth_strain ? "truth (strain_file)" : "estimated from RF"},
                                {"assumptions", assumptions(o)}}
                     .dump()
              << "\n";
  } else if (skipped > 0) {
    std::cout << fmt::format("{} pair(s) skipped: |force increment| < {} N\n", skipped,
                             o.min_force_increment_N);
  }
  return 0;
}

} // namespace

void add_modulus(CLI::App& app, CommandList& commands) {
  auto* sub = app.add_subcommand(
      "modulus", "Young's modulus map (Pa) from an RF pair and the measured force increment, or a sequence");
  auto opt = std::make_shared<Options>();
  auto& p = opt->params;
  auto* pre = sub->add_option("--pre", opt->pre, "Pre-compression RF frame (.mhd, MET_SHORT RF_2D)");
  auto* post = sub->add_option("--post", opt->post, "Post-compression RF frame (.mhd)");
  auto* strain =
      sub->add_option("--strain", opt->strain,
                      "Axial strain map of the pair (.mhd, MET_FLOAT) instead of estimating it from "
                      "--pre/--post (--pre still gives the probe and line count)");
  auto* seq = sub->add_option("--sequence", opt->sequence,
                              "Folder of `palpa simulate-rf` (rf_NNNNN.mhd and pairs.csv with the forces)");
  auto* df =
      sub->add_option("--force-increment", opt->force_increment_N,
                      "Contact force at --post minus at --pre, N (along the probe axis, compression +)");
  sub->add_option("--force-pre", opt->force_pre_N,
                  "Contact force at --pre, N (sets the model's contact width)")
      ->capture_default_str();
  sub->add_option("--out", opt->out,
                  "Modulus map (.mhd, MET_FLOAT, Pa) for a pair, output folder for a sequence");
  sub->add_flag("--truth-strain", opt->truth_strain,
                "Sequence: use each pair's strain_file (the simulator's true strain) instead of estimating");
  sub->add_option("--min-force-increment", opt->min_force_increment_N,
                  "Sequence: skip pairs whose |force increment| is below this, N")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--elevation-width", p.probe.elevation_contact_width_m,
                  "Elevation length of the probe's contact patch, m (3-D force = 2-D line load x this)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--poisson", p.poisson_ratio, "Assumed Poisson's ratio of the tissue")
      ->check(CLI::Range(0.0, 0.4999))
      ->capture_default_str();
  sub->add_option("--domain-half-width", p.domain_x_max_m,
                  "Half-width of the tissue block each side of the apex, m")
      ->check(CLI::Range(0.03, 1.0))
      ->capture_default_str();
  sub->add_option("--domain-depth", p.domain_depth_m, "Depth of the tissue block to its fixed base, m")
      ->check(CLI::Range(0.02, 1.0))
      ->capture_default_str();
  sub->add_option("--element-size", p.element_size_m, "Edge of the inversion mesh's elements, m")
      ->check(CLI::Range(0.0005, 0.02))
      ->capture_default_str();
  sub->add_option("--iterations", p.iterations, "Forward solves per map")
      ->check(CLI::Range(1, 200))
      ->capture_default_str();
  sub->add_flag("--json", opt->json, "Print one JSON object on stdout");
  post->excludes(strain);
  seq->excludes(pre);
  seq->excludes(post);
  seq->excludes(strain);
  seq->excludes(df);
  commands.add(sub, [opt, seq, pre, post, strain, df] {
    opt->params.domain_x_min_m = -opt->params.domain_x_max_m; // the block centred under the apex
    if (seq->count() > 0) {
      return run_sequence(*opt);
    }
    if (pre->count() == 0 || (post->count() == 0 && strain->count() == 0)) {
      throw std::runtime_error(
          "give --pre and --post (or --pre and --strain) with --force-increment, or --sequence");
    }
    if (df->count() == 0) {
      throw std::runtime_error("--force-increment N is required with --pre/--post");
    }
    return run_pair(*opt);
  });
}

} // namespace palpa::apps
