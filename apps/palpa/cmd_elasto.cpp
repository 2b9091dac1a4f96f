// palpa elasto: strain from an RF pair (or a recorded/simulated sequence), as
// MetaImage float maps, with optional overlay PNG, truth metrics and JSON.
// A thin adapter over palpa::elasto (issue 4): parse, read, estimate, write.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <limits>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "palpa/elasto/bmode.hpp"
#include "palpa/elasto/estimator.hpp"
#include "palpa/elasto/metrics.hpp"
#include "palpa/elasto/overlay.hpp"
#include "palpa/elasto/scan_convert.hpp"
#include "palpa/elasto/sequence.hpp"
#include "palpa/io/metaimage.hpp"

namespace palpa::apps {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct Options {
  std::string pre, post, out, roi, truth, png, sequence, pairing = "consecutive", method = "plain";
  bool json = false;
};

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

std::string describe(const io::ProbeGeometry& g) {
  return fmt::format("convex={} radius={} m pitch={} fs={} Hz f0={} Hz axial={} m", g.convex,
                     g.transducer_radius_m, g.scan_line_pitch, g.sampling_frequency_hz,
                     g.transmit_frequency_hz, g.axial_resolution_m);
}

// "u0,v0,width,height" in RF pixels (scan line, sample), checked against the frame.
elasto::Region parse_roi(const std::string& text, const io::RfFrame& frame) {
  std::vector<long> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::size_t used = 0;
    long x = 0;
    try {
      x = std::stol(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != item.size() || item.empty()) {
      throw std::runtime_error(
          fmt::format("--roi '{}': '{}' is not an integer (expected u0,v0,width,height)", text, item));
    }
    v.push_back(x);
  }
  if (v.size() != 4) {
    throw std::runtime_error("--roi '" + text + "': expected 4 integers u0,v0,width,height, got " +
                             std::to_string(v.size()));
  }
  if (v[0] < 0 || v[1] < 0 || v[2] < 1 || v[3] < 1 || v[0] + v[2] > frame.lines ||
      v[1] + v[3] > frame.samples) {
    throw std::runtime_error(
        fmt::format("--roi {}: lines [{}, {}) x samples [{}, {}) is outside the frame of {} "
                    "lines x {} samples",
                    text, v[0], v[0] + v[2], v[1], v[1] + v[3], frame.lines, frame.samples));
  }
  return {static_cast<int>(v[0]), static_cast<int>(v[2]), static_cast<int>(v[1]), static_cast<int>(v[3])};
}

void check_pair(const io::RfFrame& pre, const io::RfFrame& post, const std::string& pre_name,
                const std::string& post_name) {
  if (pre.lines != post.lines || pre.samples != post.samples) {
    throw std::runtime_error(fmt::format("size mismatch: {} is {} x {} but {} is {} x {} (lines x samples)",
                                         pre_name, pre.lines, pre.samples, post_name, post.lines,
                                         post.samples));
  }
  if (!(pre.geometry == post.geometry)) {
    throw std::runtime_error(fmt::format("geometry mismatch: {} has [{}] but {} has [{}]", pre_name,
                                         describe(pre.geometry), post_name, describe(post.geometry)));
  }
}

// NaN becomes null in nlohmann::json dumps.
double json_number(double x) {
  return x;
}

// Overlay colour scale: [0, 2 x mean strain] (or [2 x mean, 0] for a decompression), at
// least 0.1 % wide; 1 % if the map has no valid value.
constexpr double kOverlayRangeOfMean = 2.0;
constexpr double kOverlayMinRange = 1e-3;
constexpr double kOverlayFallbackStrain = 0.01;

// Overlay PNG: B-mode of `pre` with the strain map on top, colour range from the mean strain.
void write_overlay(const fs::path& png, const io::RfFrame& pre, const io::FloatMap& strain,
                   double mean_strain) {
  const elasto::BmodeParams bp;
  elasto::BmodeWorkspace bws(bp, pre.geometry, pre.lines, pre.samples);
  (void)elasto::compute_bmode(bp, bws, pre);
  const elasto::ScanConvertParams sp;
  const elasto::ScanConverter sc_b(sp, pre.geometry, pre.lines, pre.samples, bws.image);
  const elasto::ScanConverter sc_s(sp, pre.geometry, pre.lines, pre.samples, strain);
  const auto n = static_cast<std::size_t>(sc_b.width()) * static_cast<std::size_t>(sc_b.height());
  std::vector<float> b(n), s(n);
  (void)sc_b.apply(bws.image, 0.0f, b.data(), n);
  (void)sc_s.apply(strain, std::numeric_limits<float>::quiet_NaN(), s.data(), n);
  elasto::OverlayParams op;
  const double m = std::isfinite(mean_strain) ? mean_strain : kOverlayFallbackStrain;
  op.strain_min = std::min(0.0, kOverlayRangeOfMean * m);
  op.strain_max = std::max(0.0, kOverlayRangeOfMean * m);
  if (op.strain_max - op.strain_min < kOverlayMinRange) {
    op.strain_max = op.strain_min + kOverlayMinRange;
  }
  elasto::OverlayRenderer r(op, sc_b.width(), sc_b.height());
  (void)r.render(b.data(), s.data(), n);
  elasto::write_png(png, r.image());
}

// --method: the displacement estimator (elasto::Method).
elasto::Method parse_method(const std::string& s) {
  if (s == "plain") {
    return elasto::Method::plain;
  }
  if (s == "robust") {
    return elasto::Method::robust;
  }
  throw std::runtime_error("--method '" + s + "': expected plain or robust");
}

int run_pair(const Options& o) {
  const io::RfFrame pre = io::read_rf(o.pre);
  const io::RfFrame post = io::read_rf(o.post);
  check_pair(pre, post, o.pre, o.post);
  const elasto::Region roi =
      o.roi.empty() ? elasto::Region{0, pre.lines, 0, pre.samples} : parse_roi(o.roi, pre);
  elasto::EstimatorParams p;
  p.method = parse_method(o.method);
  elasto::Workspace ws(p, pre.geometry, pre.lines, pre.samples);
  double prestretch = 0.0;
  const auto t0 = Clock::now();
  const elasto::Status st = elasto::estimate_two_pass(p, ws, pre, post, roi, &prestretch);
  const double elapsed_ms = ms_since(t0);
  if (st != elasto::Status::ok) {
    throw std::runtime_error(std::string("estimation failed: ") + elasto::to_string(st));
  }
  io::write(o.out, ws.strain);
  const io::FloatMap& m = ws.strain;
  std::size_t valid = 0;
  for (const float v : m.data) {
    valid += std::isfinite(v) ? 1u : 0u;
  }
  const double mean = elasto::mean_valid(m);
  const double valid_fraction = static_cast<double>(valid) / static_cast<double>(m.size());
  nlohmann::json j;
  j["elapsed_ms"] = elapsed_ms;
  j["mean_strain"] = json_number(mean);
  j["valid_fraction"] = valid_fraction;
  j["prestretch_strain"] = prestretch;
  j["method"] = elasto::to_string(p.method);
  j["grid"] = {{"lines", m.lines},
               {"samples", m.samples},
               {"offset", {m.offset[0], m.offset[1]}},
               {"spacing", {m.spacing[0], m.spacing[1]}}};
  if (!o.truth.empty()) {
    // NaN marks "no truth here" (palpa's map convention: simulate-rf writes NaN
    // outside the phantom); ±Inf, or a truth with no finite value, is an error.
    const io::FloatMap truth = io::read_float_map(o.truth, io::NanPolicy::allow);
    if (std::none_of(truth.data.begin(), truth.data.end(), [](float t) { return std::isfinite(t); })) {
      throw std::runtime_error("--truth " + o.truth + ": no finite strain value (every element is NaN)");
    }
    const auto c = elasto::compare_to_truth(m, truth, elasto::kernel_half_span_samples(ws.grid()));
    j["snre"] = json_number(c.snre);
    j["cnr_db"] = json_number(c.cnr_db);
    j["bias"] = json_number(c.bias);
    j["rmse"] = json_number(c.rmse);
    j["strain_ratio"] = json_number(c.strain_ratio);
    j["truth_strain_ratio"] = json_number(c.truth_ratio);
    j["regions"] = {{"compared", c.compared}, {"background", c.background}, {"target", c.target}};
  }
  if (!o.png.empty()) {
    write_overlay(o.png, pre, m, mean);
  }
  if (o.json) {
    std::cout << j.dump() << "\n";
  } else {
    std::cout << fmt::format(
        "elasto: {} x {} RF -> {} x {} strain grid (offset {} {}, spacing {} {} RF pixels) "
        "in {:.2f} ms; mean strain {:.4f} %, valid {:.1f} %\n",
        pre.lines, pre.samples, m.lines, m.samples, m.offset[0], m.offset[1], m.spacing[0], m.spacing[1],
        elapsed_ms, 100.0 * mean, 100.0 * valid_fraction);
    if (!o.truth.empty()) {
      std::cout << "truth: " << j["snre"] << " SNRe, " << j["cnr_db"] << " dB CNR, bias " << j["bias"]
                << ", rmse " << j["rmse"] << ", strain ratio " << j["strain_ratio"] << "\n";
    }
  }
  return 0;
}

elasto::Pairing parse_pairing(const std::string& s) {
  if (s == "consecutive") {
    return elasto::Pairing::consecutive;
  }
  if (s == "band") {
    return elasto::Pairing::band;
  }
  if (s == "persistence") {
    return elasto::Pairing::persistence;
  }
  throw std::runtime_error("--pairing '" + s + "': expected consecutive, band or persistence");
}

int run_sequence(const Options& o) {
  const fs::path dir(o.sequence);
  if (!fs::is_directory(dir)) {
    throw std::runtime_error("--sequence '" + dir.string() + "' is not a folder");
  }
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.is_regular_file() && e.path().extension() == ".mhd") {
      files.push_back(e.path());
    }
  }
  std::sort(files.begin(), files.end());
  if (files.size() < 2) {
    throw std::runtime_error("--sequence '" + dir.string() + "': needs at least 2 .mhd RF frames, found " +
                             std::to_string(files.size()));
  }
  const fs::path out(o.out);
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) {
    throw std::runtime_error("cannot create output folder '" + out.string() + "': " + ec.message());
  }
  elasto::SequenceParams sp;
  sp.pairing = parse_pairing(o.pairing);
  const io::RfFrame first = io::read_rf(files[0]);
  elasto::EstimatorParams ep;
  ep.method = parse_method(o.method);
  elasto::SequenceEstimator seq(sp, ep, first.geometry, first.lines, first.samples);
  nlohmann::json frames = nlohmann::json::array();
  for (std::size_t n = 0; n < files.size(); ++n) {
    const io::RfFrame f = n == 0 ? first : io::read_rf(files[n]);
    check_pair(first, f, files[0].string(), files[n].string());
    const auto t0 = Clock::now();
    const auto r = seq.push(f);
    const double elapsed_ms = ms_since(t0);
    if (r.status != elasto::Status::ok) {
      throw std::runtime_error(files[n].string() + ": estimation failed: " + elasto::to_string(r.status));
    }
    if (!r.has_output) {
      continue;
    }
    const fs::path strain_file = out / fmt::format("strain_{:04d}.mhd", n);
    io::write(strain_file, seq.output());
    nlohmann::json fj = {{"output", strain_file.string()},
                         {"post_frame", r.post_frame},
                         {"pre_frame", r.pre_frame},
                         {"post_file", files[r.post_frame].string()},
                         {"pre_file", files[r.pre_frame].string()},
                         {"mean_strain", json_number(r.mean_strain)},
                         {"predicted_strain", r.predicted_strain},
                         {"elapsed_ms", elapsed_ms}};
    if (sp.pairing == elasto::Pairing::band) {
      fj["in_band"] = r.in_band;
    }
    if (sp.pairing == elasto::Pairing::persistence) {
      fj["persistence_updated"] = r.persistence_updated;
    }
    if (!o.json) {
      std::cout << fmt::format(
          "frame {:4d}: pair ({:4d}, {:4d}) mean strain {:+.4f} %{} in {:.2f} ms -> {}\n", n, r.pre_frame,
          r.post_frame, 100.0 * r.mean_strain,
          sp.pairing == elasto::Pairing::band && !r.in_band ? " (no pair in band)" : "", elapsed_ms,
          strain_file.string());
    }
    frames.push_back(fj);
  }
  if (o.json) {
    std::cout << nlohmann::json{{"pairing", o.pairing}, {"frames", frames}}.dump() << "\n";
  }
  return 0;
}

} // namespace

void add_elasto(CLI::App& app, CommandList& commands) {
  auto* sub =
      app.add_subcommand("elasto", "Axial strain from RF frames (MetaImage): a pre/post pair or a sequence");
  auto opt = std::make_shared<Options>();
  auto* pre = sub->add_option("--pre", opt->pre, "Pre-compression RF frame (.mhd, MET_SHORT RF_2D)");
  auto* post = sub->add_option("--post", opt->post, "Post-compression RF frame (.mhd)");
  auto* seq = sub->add_option("--sequence", opt->sequence, "Folder of RF frames (.mhd, in name order)");
  sub->add_option("--out", opt->out, "Strain map (.mhd) for a pair, output folder for a sequence")
      ->required();
  sub->add_option("--roi", opt->roi, "Region u0,v0,width,height in RF pixels (scan line, sample)");
  sub->add_option("--truth", opt->truth, "Ground-truth strain map (.mhd, MET_FLOAT) for metrics");
  sub->add_option("--png", opt->png, "Overlay PNG: B-mode with the colour-coded strain and a legend");
  sub->add_option("--pairing", opt->pairing, "Sequence pairing: consecutive, band or persistence")
      ->check(CLI::IsMember({"consecutive", "band", "persistence"}))
      ->capture_default_str();
  sub->add_option("--method", opt->method,
                  "Displacement estimator: plain (windowed NCC) or robust (lateral search, regularised)")
      ->check(CLI::IsMember({"plain", "robust"}))
      ->capture_default_str();
  sub->add_flag("--json", opt->json, "Print one JSON object on stdout");
  pre->needs(post);
  post->needs(pre);
  seq->excludes(pre);
  seq->excludes(post);
  commands.add(sub, [opt, seq] {
    if (seq->count() > 0) {
      if (!opt->roi.empty() || !opt->truth.empty() || !opt->png.empty()) {
        throw std::runtime_error("--roi, --truth and --png apply to a --pre/--post pair, not to --sequence");
      }
      return run_sequence(*opt);
    }
    if (opt->pre.empty()) {
      throw std::runtime_error("give --pre and --post, or --sequence");
    }
    return run_pair(*opt);
  });
}

} // namespace palpa::apps
