// `palpa simulate-rf` as a user runs it: files written and readable with the
// io API, truth consistent with the indentation, clear errors on bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "cli_support.hpp"
#include "palpa/io/metaimage.hpp"

using palpa::test::read_csv;
using palpa::test::run_palpa;
using palpa::test::TempDir;

namespace {

/// A small scenario (48 lines x 2400 samples) so the test stays fast.
std::filesystem::path small_scenario(const TempDir& dir, const std::string& extra = "",
                                     const std::string& name = "small.yaml") {
  const auto p = dir.path() / name;
  std::ofstream(p) << "probe: {lines: 48, samples: 2400}\n"
                      "palpation: {mean_indentation_m: 0.004, amplitude_m: 0.002, period_s: 0.4}\n"
                   << extra;
  return p;
}

TEST(SimulateRfCli, WritesFramesStrainMapsAndForces) {
  const TempDir dir("simulate-rf");
  const auto sc = small_scenario(dir);
  const auto out = dir.path() / "out";
  const auto r = run_palpa("simulate-rf --scenario " + sc.string() + " --frames 4 --out " + out.string() +
                           " --strain-step 8");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto frames = read_csv(out / "frames.csv");
  ASSERT_EQ(frames.rows.size(), 4u);
  const auto pairs = read_csv(out / "pairs.csv");
  ASSERT_EQ(pairs.rows.size(), 3u);
  for (int k = 0; k < 4; ++k) {
    const auto rf = palpa::io::read_rf(out / frames.rows[static_cast<std::size_t>(k)][5]);
    EXPECT_EQ(rf.lines, 48);
    EXPECT_EQ(rf.samples, 2400);
    EXPECT_EQ(rf.frame_id, static_cast<std::uint64_t>(k + 1));
    EXPECT_NEAR(rf.timestamp_s, 0.025 * k, 1e-9);
  }
  // Indentation rises over the first frames (sin from 0): so do the forces,
  // and every pair's truth is a compression under the probe.
  for (std::size_t p = 0; p < pairs.rows.size(); ++p) {
    const auto& row = pairs.rows[p];
    EXPECT_GT(std::stod(row[6]), std::stod(row[5]));
    EXPECT_GT(std::stod(row[8]), std::stod(row[7]));
    const auto strain = palpa::io::read_float_map(out / row[9], palpa::io::NanPolicy::allow);
    EXPECT_EQ(strain.lines, 48);
    EXPECT_EQ(strain.samples, 300);
    EXPECT_DOUBLE_EQ(strain.spacing[1], 8.0);
    // Centre line, 10-30 mm deep: compressive, of the order of Δd / H.
    const double dd = std::stod(row[6]) - std::stod(row[5]);
    for (int v = 65; v < 195; v += 10) {
      const float e = strain.at(24, v);
      EXPECT_GT(e, 0.0f); // compression positive
      EXPECT_LT(e, 10.0 * dd / 0.1);
    }
  }
}

/// Normalised autocorrelation at `lag` of the int16 stream in `raw` (little-endian).
double stream_autocorrelation(const std::vector<char>& raw, std::size_t lag) {
  std::vector<double> x(raw.size() / 2);
  for (std::size_t k = 0; k < x.size(); ++k) {
    const auto lo = static_cast<unsigned char>(raw[2 * k]), hi = static_cast<unsigned char>(raw[2 * k + 1]);
    x[k] = static_cast<std::int16_t>(static_cast<std::uint16_t>(lo | (hi << 8)));
  }
  double sxy = 0.0, sxx = 0.0;
  for (std::size_t k = 0; k + lag < x.size(); ++k) {
    sxy += x[k] * x[k + lag];
    sxx += x[k] * x[k];
  }
  return sxy / sxx;
}

TEST(SimulateRfCli, WritesRfInTheUstkLayout) {
  // Read the .raw bytes without palpa's reader. In UsTK's RF_2D layout
  // consecutive values are consecutive samples of one scan line, so the RF
  // carrier shows in the byte stream: at 4.5 MHz and 40 MHz a lag of 4
  // samples is nearly half a period (correlation ~ cos(2 pi 4.5 4 / 40) times
  // the envelope's, ~ -0.8) and a lag of 9 about one period (positive). In the
  // MetaIO order (line index fastest) consecutive values would be neighbouring
  // scan lines at one depth, 4 lines apart being several beam widths: ~ 0.
  const TempDir dir("simulate-rf-layout");
  const auto sc = small_scenario(dir);
  const auto out = dir.path() / "out";
  const auto r = run_palpa("simulate-rf --scenario " + sc.string() + " --frames 1 --out " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto frames = read_csv(out / "frames.csv");
  ASSERT_EQ(frames.rows.size(), 1u);
  auto raw_path = out / frames.rows[0][5];
  std::ifstream mhd(raw_path);
  const std::string header((std::istreambuf_iterator<char>(mhd)), std::istreambuf_iterator<char>());
  EXPECT_NE(header.find("DimSize = 48 2400\n"), std::string::npos) << header;
  EXPECT_NE(header.find("PalpaDataOrder = SampleFastest\n"), std::string::npos) << header;
  raw_path.replace_extension(".raw");
  std::ifstream in(raw_path, std::ios::binary);
  const std::vector<char> raw((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  ASSERT_EQ(raw.size(), 48u * 2400u * 2u);
  EXPECT_LT(stream_autocorrelation(raw, 4), -0.5);
  EXPECT_GT(stream_autocorrelation(raw, 9), 0.3);
}

TEST(SimulateRfCli, RejectsBadArguments) {
  const TempDir dir("simulate-rf-bad");
  const auto sc = small_scenario(dir);
  const auto zero =
      run_palpa("simulate-rf --scenario " + sc.string() + " --frames 0 --out " + (dir.path() / "o").string());
  EXPECT_NE(zero.exit_code, 0);
  EXPECT_NE(zero.output.find("--frames"), std::string::npos) << zero.output;
  const auto missing =
      run_palpa("simulate-rf --scenario /nonexistent/s.yaml --frames 2 --out " + (dir.path() / "o").string());
  EXPECT_NE(missing.exit_code, 0);
  EXPECT_NE(missing.output.find("/nonexistent/s.yaml"), std::string::npos) << missing.output;
  const auto bad = small_scenario(dir, "rf: {frame_rate_hz: 500}\n", "bad.yaml");
  const auto rate = run_palpa("simulate-rf --scenario " + bad.string() + " --frames 2 --out " +
                              (dir.path() / "o").string());
  EXPECT_NE(rate.exit_code, 0);
  EXPECT_NE(rate.output.find("rf.frame_rate_hz"), std::string::npos) << rate.output;
  const auto no_out = run_palpa("simulate-rf --scenario " + sc.string() + " --frames 2");
  EXPECT_NE(no_out.exit_code, 0);
  EXPECT_NE(no_out.output.find("--out"), std::string::npos) << no_out.output;
  const auto proc = run_palpa("simulate-rf --scenario " + sc.string() + " --frames 2 --out /proc/palpa-no");
  EXPECT_NE(proc.exit_code, 0);
  EXPECT_NE(proc.output.find("/proc/palpa-no"), std::string::npos) << proc.output;
}

} // namespace
