// palpa replay: re-runs the imaging pipeline offline on a recording (a PLUS
// sequence file, `.igs.mha`, e.g. from `palpa sim --record-rf`): the
// sequence elastography with the estimator settings given here, and, with
// --roi-center, the haptic ROI strain and the rendered stiffness (the
// virtual probe of Eq. 12-13 and the strain ratio of Eq. 17) at a fixed ROI.
// Frames are read one at a time: memory is one frame and the estimator's
// history whatever the length of the recording.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <memory>
#include <numbers>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "commands.hpp"
#include "palpa/elasto/estimator.hpp"
#include "palpa/elasto/sequence.hpp"
#include "palpa/haptics/stiffness.hpp"
#include "palpa/haptics/virtual_probe.hpp"
#include "palpa/io/metaimage.hpp"
#include "palpa/io/plus_sequence.hpp"

namespace palpa::apps {
namespace {

namespace fs = std::filesystem;

struct Options {
  std::string file, out, pairing = "consecutive", roi_center;
  elasto::EstimatorParams est{};
  int map_every = 1; ///< write every n-th strain map (0: none)
};

elasto::Pairing pairing_of(const std::string& s) {
  if (s == "band") {
    return elasto::Pairing::band;
  }
  if (s == "persistence") {
    return elasto::Pairing::persistence;
  }
  return elasto::Pairing::consecutive;
}

// "U,V" in RF pixels (scan line, sample).
std::pair<double, double> parse_centre(const std::string& text, const io::RfFrame& f) {
  const auto comma = text.find(',');
  double u = std::nan(""), v = std::nan("");
  try {
    std::size_t a = 0, b = 0;
    if (comma != std::string::npos) {
      u = std::stod(text.substr(0, comma), &a);
      v = std::stod(text.substr(comma + 1), &b);
      if (a != comma || b != text.size() - comma - 1) {
        u = std::nan("");
      }
    }
  } catch (const std::exception&) {
    u = std::nan("");
  }
  if (!(std::isfinite(u) && std::isfinite(v)) || u < 0 || v < 0 || u > f.lines - 1 || v > f.samples - 1) {
    throw std::runtime_error(fmt::format("--roi-center '{}': expected U,V in RF pixels inside the frame "
                                         "(scan line 0..{}, sample 0..{})",
                                         text, f.lines - 1, f.samples - 1));
  }
  return {u, v};
}

std::string num(double x) {
  return std::isfinite(x) ? fmt::format("{:.9g}", x) : std::string();
}

int run(const Options& o) {
  io::PlusSequenceReader seq(o.file);
  if (seq.frames() < 2) {
    throw std::runtime_error(
        fmt::format("'{}': {} frame(s), a replay needs at least 2", o.file, seq.frames()));
  }
  const fs::path out =
      o.out.empty() ? fs::path(o.file).parent_path() / (fs::path(o.file).stem().stem().string() + "_replay")
                    : fs::path(o.out);
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) {
    throw std::runtime_error("cannot create output folder '" + out.string() + "': " + ec.message());
  }
  if (!seq.header().geometry) {
    std::cerr << "replay: no probe keys in the file: a linear probe with the ElementSpacing pitch and axial "
                 "spacing is assumed\n";
  }
  io::RfFrame frame;
  seq.read_frame(0, frame);
  elasto::SequenceParams sp;
  sp.pairing = pairing_of(o.pairing);
  elasto::SequenceEstimator est(sp, o.est, frame.geometry, frame.lines, frame.samples);

  std::optional<std::pair<double, double>> centre;
  if (!o.roi_center.empty()) {
    centre = parse_centre(o.roi_center, frame);
  }
  std::unique_ptr<haptics::VirtualProbe> probe;
  const haptics::StiffnessParams stiffness{};
  const haptics::VirtualProbeParams vp{};

  const fs::path csv_path = out / "replay.csv";
  std::ofstream csv(csv_path);
  csv << "index,frame_number,t,contact_force,pre_frame,post_frame,mean_strain,roi_strain,k_render,map\n";
  long maps = 0, estimates = 0, skipped = 0;
  for (int i = 0; i < seq.frames(); ++i) {
    const io::SequenceFrameInfo& info = seq.info(i);
    if (!info.image_ok) {
      ++skipped; // PLUS marks a frame without image data INVALID: nothing to pair
      continue;
    }
    seq.read_frame(i, frame);
    const elasto::SequenceResult r = est.push(frame);
    if (r.status != elasto::Status::ok) {
      throw std::runtime_error(
          fmt::format("'{}' frame {}: estimation failed: {}", o.file, i, elasto::to_string(r.status)));
    }
    if (!r.has_output) {
      continue;
    }
    ++estimates;
    const io::FloatMap& strain = est.output();
    double roi = std::nan(""), k = std::nan("");
    if (centre) {
      if (!probe) {
        probe = std::make_unique<haptics::VirtualProbe>(vp, haptics::GridGeometry::of(strain),
                                                        centre->second * frame.geometry.axial_resolution_m);
        probe->start(centre->first, centre->second);
      }
      const haptics::RoiStrain rs = probe->strain(strain, nullptr);
      if (rs.valid) {
        roi = rs.mean;
        const double area_m2 = std::numbers::pi * probe->sigma_x_m() * probe->sigma_y_m(); // A = π σx σy
        const haptics::StiffnessEstimate ke =
            haptics::stiffness_from_strain(stiffness, area_m2, rs.mean, haptics::reference_strain(strain));
        k = ke.valid ? ke.k_render_N_per_m : std::nan("");
      }
    }
    std::string map_name;
    if (o.map_every > 0 && (estimates - 1) % o.map_every == 0) {
      map_name = fmt::format("strain_{:06d}.mhd", i);
      io::write(out / map_name, strain);
      ++maps;
    }
    csv << fmt::format("{},{},{},{},{},{},{},{},{},{}\n", i, info.frame_number, num(info.timestamp_s),
                       num(info.contact_force_N), r.pre_frame, r.post_frame, num(r.mean_strain), num(roi),
                       num(k), map_name);
  }
  csv.close();
  if (!csv) {
    throw std::runtime_error("cannot write '" + csv_path.string() + "'");
  }
  std::cout << fmt::format("replay: {} frames ({} without image skipped), {} strain estimates ({} pairing), "
                           "{} maps -> {}\n",
                           seq.frames(), skipped, estimates, o.pairing, maps, out.string());
  return 0;
}

} // namespace

void add_replay(CLI::App& app, CommandList& commands) {
  auto* sub = app.add_subcommand(
      "replay", "Re-run the elastography (and the haptic ROI strain) offline on an RF recording (.igs.mha)");
  auto opt = std::make_shared<Options>();
  sub->add_option("FILE", opt->file, "PLUS sequence file (.igs.mha: RF_REAL, FM, MET_SHORT)")
      ->required()
      ->check(CLI::ExistingFile);
  sub->add_option("--out", opt->out, "Output folder (default: <FILE stem>_replay beside FILE)");
  sub->add_option("--pairing", opt->pairing, "Sequence pairing: consecutive, band or persistence")
      ->check(CLI::IsMember({"consecutive", "band", "persistence"}))
      ->capture_default_str();
  sub->add_option("--window-length-m", opt->est.window_length_m, "NCC window length, m")
      ->check(CLI::Range(1e-4, 2e-2))
      ->capture_default_str();
  sub->add_option("--window-overlap", opt->est.window_overlap, "Fraction of a window shared with the next")
      ->check(CLI::Range(0.0, 0.95))
      ->capture_default_str();
  sub->add_option("--strain-kernel-length-m", opt->est.strain_kernel_length_m, "LS strain kernel span, m")
      ->check(CLI::Range(1e-4, 5e-2))
      ->capture_default_str();
  sub->add_option("--min-correlation", opt->est.min_correlation, "Peak NCC below this: invalid estimate")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  sub->add_option("--max-displacement-m", opt->est.max_displacement_m, "Half range of the wide lag search, m")
      ->check(CLI::Range(1e-5, 1e-2))
      ->capture_default_str();
  sub->add_option("--pool-half-lines", opt->est.pool_half_lines, "2-D NCC pooling over u-h..u+h")
      ->check(CLI::Range(0, 4))
      ->capture_default_str();
  sub->add_option("--roi-center", opt->roi_center,
                  "U,V in RF pixels: also the haptic ROI strain and rendered stiffness per frame");
  sub->add_option("--map-every", opt->map_every, "Write every n-th strain map (.mhd); 0: none")
      ->check(CLI::Range(0, 1000000))
      ->capture_default_str();
  commands.add(sub, [opt] { return run(*opt); });
}

} // namespace palpa::apps
