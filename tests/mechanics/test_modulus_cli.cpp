// `palpa modulus` as a user runs it, on the files `palpa simulate-rf` wrote
// (another program's RF frames, true strain and forces): modulus maps in Pa
// with the strain maps' layout, JSON, and clear errors on bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "cli_support.hpp"
#include "palpa/io/metaimage.hpp"

using palpa::test::read_csv;
using palpa::test::run_palpa;
using palpa::test::TempDir;

namespace {

nlohmann::json last_json_line(const std::string& out) {
  const auto pos = out.rfind('{');
  const auto start = out.rfind('\n', pos);
  return nlohmann::json::parse(out.substr(start == std::string::npos ? 0 : start + 1));
}

// The default phantom (25 kPa background) imaged 46 mm deep by 48 lines,
// four frames of a loading palpation.
std::filesystem::path simulate(const TempDir& dir) {
  const auto sc = dir.path() / "small.yaml";
  std::ofstream(sc) << "probe: {lines: 48, samples: 2400}\n"
                       "palpation: {mean_indentation_m: 0.004, amplitude_m: 0.002, period_s: 2.0}\n";
  const auto out = dir.path() / "seq";
  const auto r = run_palpa("simulate-rf --scenario " + sc.string() + " --frames 4 --out " + out.string() +
                           " --strain-step 8");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  return out;
}

TEST(ModulusCli, SequenceWithTrueStrainRecoversTheBackgroundAndPairWritesAMapOnTheStrainGrid) {
  const TempDir dir("modulus-cli");
  const auto seq = simulate(dir);
  const auto out = dir.path() / "maps";
  // default.yaml's elevation contact width is 12 mm.
  const auto r = run_palpa("modulus --sequence " + seq.string() + " --out " + out.string() +
                           " --truth-strain --elevation-width 0.012 --json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto j = last_json_line(r.output);
  ASSERT_EQ(j["maps"].size(), 3u) << r.output;
  const auto pairs = read_csv(seq / "pairs.csv");
  for (std::size_t k = 0; k < 3; ++k) {
    const auto& m = j["maps"][k];
    const double median = m["median_modulus_pa"].get<double>();
    std::printf("pair %zu: median %.1f kPa (true background 25 kPa)\n", k, 1e-3 * median);
    EXPECT_NEAR(median, 25e3, 0.15 * 25e3) << m.dump();
    EXPECT_NEAR(m["force_increment_N"].get<double>(),
                std::stod(pairs.rows[k][8]) - std::stod(pairs.rows[k][7]), 1e-6);
    const auto map = palpa::io::read_float_map(m["output"].get<std::string>(), palpa::io::NanPolicy::allow);
    const auto strain = palpa::io::read_float_map(seq / pairs.rows[k][9], palpa::io::NanPolicy::allow);
    EXPECT_EQ(map.lines, strain.lines);
    EXPECT_EQ(map.samples, strain.samples);
    EXPECT_EQ(map.spacing[1], strain.spacing[1]);
    EXPECT_EQ(map.geometry, strain.geometry);
  }
  // One pair, strain estimated from the RF frames.
  const double f0 = std::stod(pairs.rows[0][7]);
  const double df = std::stod(pairs.rows[0][8]) - f0;
  const auto e = dir.path() / "e.mhd";
  const auto p = run_palpa("modulus --pre " + (seq / "rf_00000.mhd").string() + " --post " +
                           (seq / "rf_00001.mhd").string() + " --force-increment " + std::to_string(df) +
                           " --force-pre " + std::to_string(f0) + " --elevation-width 0.012 --out " +
                           e.string() + " --json");
  ASSERT_EQ(p.exit_code, 0) << p.output;
  const auto pj = last_json_line(p.output);
  std::printf("RF pair: median %.1f kPa, valid %.2f\n", 1e-3 * pj["median_modulus_pa"].get<double>(),
              pj["valid_fraction"].get<double>());
  const auto map = palpa::io::read_float_map(e, palpa::io::NanPolicy::allow);
  EXPECT_EQ(map.lines, pj["grid"]["lines"].get<int>());
  EXPECT_GT(pj["valid_fraction"].get<double>(), 0.3);
  EXPECT_GT(pj["median_modulus_pa"].get<double>(), 0.5 * 25e3);
  EXPECT_LT(pj["median_modulus_pa"].get<double>(), 2.0 * 25e3);
}

TEST(ModulusCli, BadInputsFailWithAMessage) {
  const TempDir dir("modulus-cli-bad");
  const auto seq = simulate(dir);
  const std::string pre = (seq / "rf_00000.mhd").string();
  const std::string post = (seq / "rf_00001.mhd").string();
  auto r = run_palpa("modulus --pre " + pre + " --post " + post);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--force-increment"), std::string::npos) << r.output;
  r = run_palpa("modulus --pre " + pre + " --post " + post + " --force-increment 0");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("non-zero"), std::string::npos) << r.output;
  r = run_palpa("modulus --pre " + pre + " --post " + (dir.path() / "missing.mhd").string() +
                " --force-increment 0.1");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("missing.mhd"), std::string::npos) << r.output;
  r = run_palpa("modulus --sequence " + dir.path().string() + " --out " + (dir.path() / "o").string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("pairs.csv"), std::string::npos) << r.output;
  r = run_palpa("modulus --sequence " + seq.string() + " --out " + (dir.path() / "o").string() +
                " --min-force-increment 1000");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--min-force-increment"), std::string::npos) << r.output;
  r = run_palpa("modulus --pre " + pre + " --post " + post + " --force-increment 0.1 --poisson 0.5");
  EXPECT_NE(r.exit_code, 0);
}

} // namespace
