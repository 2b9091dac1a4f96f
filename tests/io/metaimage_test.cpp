// Tests for the MetaImage reader/writer (src/palpa/io/metaimage.hpp).
//
// Oracles: exact equality after a round trip (the writer prints reals in
// their shortest round-trip form, so no tolerance is needed); hand-computed
// byte layouts of the .raw file; the RF_2D file UsTK itself wrote
// (tests/fixtures/ustk/: palpa must read it and reproduce its .raw bytes); a
// header written by hand the way UsTK's usMetaHeaderParser writes RF_2D
// images; and, for every rejection rule, a file that breaks exactly that rule.

#include "palpa/io/metaimage.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <initializer_list>
#include <iterator>
#include <limits>
#include <ostream>
#include <random>
#include <sstream>
#include <string>
#include <typeinfo>
#include <unistd.h>
#include <vector>

namespace palpa::io {
namespace {

namespace fs = std::filesystem;

ProbeGeometry convex_probe() {
  return ProbeGeometry{};
} // paper's 4DC7-3/40 defaults

ProbeGeometry linear_probe() {
  ProbeGeometry g;
  g.convex = false;
  g.transducer_radius_m = 0.0;
  g.scan_line_pitch = 3.0e-4;
  g.transmit_frequency_hz = 7.2e6;
  g.sampling_frequency_hz = 4.0e7 / 3.0; // not an integer: fixed notation must round-trip
  g.axial_resolution_m = 1540.0 / 2.0 / (4.0e7 / 3.0);
  return g;
}

RfFrame random_rf(const ProbeGeometry& g, int lines, int samples, unsigned seed) {
  RfFrame f(g, lines, samples);
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> d(std::numeric_limits<std::int16_t>::min(),
                                       std::numeric_limits<std::int16_t>::max());
  for (auto& x : f.data) {
    x = static_cast<std::int16_t>(d(rng));
  }
  f.data.front() = std::numeric_limits<std::int16_t>::min(); // extremes survive
  f.data.back() = std::numeric_limits<std::int16_t>::max();
  f.timestamp_s = 1702459023.123456789; // epoch-like, sub-ms part
  f.frame_id = (std::uint64_t{1} << 63) + 5;
  return f;
}

FloatMap random_map(const ProbeGeometry& g, int lines, int samples, unsigned seed) {
  FloatMap m(g, lines, samples);
  std::mt19937 rng(seed);
  std::normal_distribution<float> d(0.0f, 0.01f);
  for (auto& x : m.data) {
    x = d(rng);
  }
  m.data[1] = std::numeric_limits<float>::denorm_min();
  m.data[2] = -0.0f;
  m.data[3] = std::numeric_limits<float>::max();
  m.timestamp_s = 12.3456789;
  m.frame_id = 42;
  m.offset[0] = 2.5;
  m.offset[1] = 64.0;
  m.spacing[0] = 1.0;
  m.spacing[1] = 0.1 * 3.0; // 0.30000000000000004: shortest form must keep every digit
  return m;
}

template <class T>
std::vector<std::uint32_t> bits(const std::vector<T>& v) {
  std::vector<std::uint32_t> out;
  for (const T x : v) {
    if constexpr (sizeof(T) == 4) {
      out.push_back(std::bit_cast<std::uint32_t>(x));
    } else {
      out.push_back(std::bit_cast<std::uint16_t>(x));
    }
  }
  return out;
}

template <class T>
void expect_same_image(const PreScanImage<T>& a, const PreScanImage<T>& b) {
  EXPECT_EQ(a.geometry, b.geometry);
  EXPECT_EQ(a.lines, b.lines);
  EXPECT_EQ(a.samples, b.samples);
  EXPECT_EQ(a.timestamp_s, b.timestamp_s);
  EXPECT_EQ(a.frame_id, b.frame_id);
  EXPECT_EQ(a.offset[0], b.offset[0]);
  EXPECT_EQ(a.offset[1], b.offset[1]);
  EXPECT_EQ(a.spacing[0], b.spacing[0]);
  EXPECT_EQ(a.spacing[1], b.spacing[1]);
  EXPECT_EQ(bits(a.data), bits(b.data)); // bitwise: -0, denormals and NaN payloads included
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::vector<unsigned char> read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_text(const fs::path& p, const std::string& s) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << s;
}

void write_bytes(const fs::path& p, const std::vector<unsigned char>& b) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

/// Little-endian bytes of int16 values.
std::vector<unsigned char> le16(const std::vector<std::int16_t>& v) {
  std::vector<unsigned char> out;
  for (const auto x : v) {
    const auto u = static_cast<std::uint16_t>(x);
    out.push_back(static_cast<unsigned char>(u & 0xff));
    out.push_back(static_cast<unsigned char>(u >> 8));
  }
  return out;
}

class MetaImage : public ::testing::Test {
protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = std::string(info->test_suite_name()) + "_" + info->name();
    std::replace(name.begin(), name.end(), '/', '_');
    dir_ = fs::temp_directory_path() / ("palpa_io_test_" + std::to_string(::getpid()) + "_" + name) / "data";
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_.parent_path()); }

  [[nodiscard]] fs::path path(const std::string& name) const { return dir_ / name; }
  /// The data file as the reader resolves it (names it in messages).
  [[nodiscard]] std::string canon(const std::string& name) const {
    return fs::weakly_canonical(dir_ / name).string();
  }

  /// A valid 2 x 3 RF header (UsTK order) and its raw file; `edit` changes the text.
  fs::path rf_case(const std::function<void(std::string&)>& edit = {},
                   const std::string& element_type = "MET_SHORT", const std::string& image_type = "RF_2D") {
    std::string h = "ObjectType = Image\n"
                    "NDims = 2\n"
                    "DimSize = 2 3\n"
                    "ElementSpacing = 1 1\n"
                    "Offset = 0 0\n"
                    "ElementType = " +
                    element_type +
                    "\n"
                    "ElementByteOrderMSB = False\n"
                    "ElementDataFile = case.raw\n"
                    "UltrasoundImageType = " +
                    image_type +
                    "\n"
                    "IsTransducerConvex = 1\n"
                    "TransducerRadius = 0.0398\n"
                    "ScanLinePitch = 0.01068\n"
                    "TransmitFrequency = 4500000\n"
                    "SamplingFrequency = 40000000\n"
                    "AxialResolution = 1.953e-05\n"
                    "Timestamp = 1500\n";
    if (edit) {
      edit(h);
    }
    write_text(path("case.mhd"), h);
    const std::size_t elem = element_type == "MET_FLOAT" ? 4 : 2;
    write_bytes(path("case.raw"), std::vector<unsigned char>(6 * elem, 0));
    return path("case.mhd");
  }

  fs::path dir_;
};

/// Replaces the first line starting with `key + " ="` by `line` ("" deletes it).
void set_line(std::string& h, const std::string& key, const std::string& line) {
  const std::string start = key + " =";
  std::size_t pos = std::string::npos;
  if (h.compare(0, start.size(), start) == 0) {
    pos = 0;
  } else if (const std::size_t p = h.find("\n" + start); p != std::string::npos) {
    pos = p + 1;
  }
  ASSERT_NE(pos, std::string::npos) << "test header has no key " << key;
  const std::size_t end = h.find('\n', pos);
  h.replace(pos, end - pos + 1, line.empty() ? "" : line + "\n");
}

/// Runs `f`, expects a MetaImageError whose message contains every `parts`.
template <class F>
void expect_error(F&& f, std::initializer_list<std::string> parts) {
  try {
    f();
    ADD_FAILURE() << "expected MetaImageError";
  } catch (const MetaImageError& e) {
    const std::string msg = e.what();
    for (const auto& p : parts) {
      EXPECT_NE(msg.find(p), std::string::npos) << "message '" << msg << "' lacks '" << p << "'";
    }
  }
}

// ------------------------------------------------------------- round trips

TEST_F(MetaImage, RoundTripRfConvexIsLossless) {
  const RfFrame f = random_rf(convex_probe(), 7, 13, 1);
  write(path("rf.mhd"), f);
  expect_same_image(read_rf(path("rf.mhd")), f);
}

TEST_F(MetaImage, RoundTripRfLinearIsLossless) {
  RfFrame f = random_rf(linear_probe(), 5, 11, 2);
  f.timestamp_s = 0.0;
  f.frame_id = 0;
  write(path("rf.mhd"), f);
  expect_same_image(read_rf(path("rf.mhd")), f);
}

TEST_F(MetaImage, RoundTripFloatMapConvexIsLossless) {
  const FloatMap m = random_map(convex_probe(), 6, 9, 3);
  write(path("strain.mhd"), m);
  expect_same_image(read_float_map(path("strain.mhd")), m);
}

TEST_F(MetaImage, RoundTripFloatMapLinearWithNanIsLosslessUnderAllow) {
  FloatMap m = random_map(linear_probe(), 4, 10, 4);
  m.data[7] = std::numeric_limits<float>::quiet_NaN(); // palpa's invalid-estimate marker
  write(path("strain.mhd"), m);
  expect_same_image(read_float_map(path("strain.mhd"), NanPolicy::allow), m);
}

TEST_F(MetaImage, RoundTripKeepsLinearProbeRadius) {
  // Decision: a linear probe with a positive radius is not contradictory.
  ProbeGeometry g = linear_probe();
  g.transducer_radius_m = 0.05;
  const RfFrame f = random_rf(g, 2, 2, 5);
  write(path("rf.mhd"), f);
  EXPECT_EQ(read_rf(path("rf.mhd")).geometry.transducer_radius_m, 0.05);
}

TEST_F(MetaImage, WrittenHeaderHasUstkKeysInOrderAndRelativeDataFile) {
  RfFrame f = random_rf(convex_probe(), 3, 4, 6);
  f.timestamp_s = 2.0015;
  write(path("frame.mhd"), f);
  const std::string h = read_text(path("frame.mhd"));
  const std::vector<std::string> lines = {"ObjectType = Image\n",
                                          "NDims = 2\n",
                                          "DimSize = 3 4\n",
                                          "ElementSpacing = 1 1\n",
                                          "Offset = 0 0\n",
                                          "ElementType = MET_SHORT\n",
                                          "ElementByteOrderMSB = False\n",
                                          "ElementDataFile = frame.raw\n",
                                          "UltrasoundImageType = RF_2D\n",
                                          "PalpaDataOrder = SampleFastest\n",
                                          "IsTransducerConvex = 1\n",
                                          "TransducerRadius = 0.0398\n",
                                          "ScanLinePitch = 0.01068\n",
                                          "TransmitFrequency = 4500000\n",
                                          "SamplingFrequency = 40000000\n",
                                          "AxialResolution = 1.953e-05\n",
                                          "Timestamp = 2001\n",
                                          "PalpaTimestamp = 2.0015\n",
                                          "PalpaFrameId = 9223372036854775813\n"};
  std::size_t pos = 0;
  for (const auto& l : lines) {
    const std::size_t at = h.find(l, pos);
    ASSERT_NE(at, std::string::npos) << "missing or out of order: " << l << "in\n" << h;
    pos = at + l.size();
  }
  EXPECT_TRUE(fs::exists(path("frame.raw")));
  EXPECT_FALSE(fs::exists(path("frame.raw.tmp")));
  EXPECT_FALSE(fs::exists(path("frame.mhd.tmp")));
}

// ------------------------------------------------------------ data layouts
// RF_2D: each scan line contiguous on disk (UsTK); PALPA_MAP_2D: MetaIO order.

/// Reads the little-endian int16 at element `k` of `raw`.
std::int16_t le16_at(const std::vector<unsigned char>& raw, std::size_t k) {
  return static_cast<std::int16_t>(raw[2 * k] | (raw[2 * k + 1] << 8));
}

TEST_F(MetaImage, RfWriterPutsSampleIndexFastestOnDisk) {
  constexpr int lines = 3;
  constexpr int samples = 5;
  RfFrame f(convex_probe(), lines, samples);
  for (int u = 0; u < lines; ++u) {
    for (int v = 0; v < samples; ++v) {
      f.at(u, v) = static_cast<std::int16_t>(-1000 * u - v - 300); // distinct, negative
    }
  }
  write(path("t.mhd"), f);
  const auto raw = read_bytes(path("t.raw"));
  ASSERT_EQ(raw.size(), std::size_t{lines * samples * 2});
  for (int u = 0; u < lines; ++u) {
    for (int v = 0; v < samples; ++v) {
      const auto k = static_cast<std::size_t>(u * samples + v); // UsTK order: line u contiguous
      EXPECT_EQ(le16_at(raw, k), -1000 * u - v - 300) << "u=" << u << " v=" << v;
    }
  }
  const std::string h = read_text(path("t.mhd"));
  EXPECT_NE(h.find("PalpaDataOrder = SampleFastest\n"), std::string::npos) << h;
  EXPECT_NE(h.find("sample index varies fastest"), std::string::npos) << h;
}

TEST_F(MetaImage, RfReaderTakesEachScanLineContiguousFromDisk) {
  constexpr int lines = 4;
  constexpr int samples = 3;
  std::vector<std::int16_t> disk(lines * samples);
  for (int u = 0; u < lines; ++u) {
    for (int v = 0; v < samples; ++v) {
      disk[static_cast<std::size_t>(u * samples + v)] = static_cast<std::int16_t>(100 * u + v);
    }
  }
  rf_case([](std::string& h) { set_line(h, "DimSize", "DimSize = 4 3"); });
  write_bytes(path("case.raw"), le16(disk));
  const RfFrame f = read_rf(path("case.mhd"));
  ASSERT_EQ(f.lines, lines);
  ASSERT_EQ(f.samples, samples);
  for (int u = 0; u < lines; ++u) {
    for (int v = 0; v < samples; ++v) {
      EXPECT_EQ(f.at(u, v), 100 * u + v) << "u=" << u << " v=" << v;
    }
  }
  EXPECT_EQ(parse_header(path("case.mhd")).order, DataOrder::sample_fastest);
}

TEST_F(MetaImage, MapWriterPutsLineIndexFastestOnDiskAndSaysSo) {
  constexpr int lines = 3;
  constexpr int samples = 4;
  FloatMap m(convex_probe(), lines, samples);
  for (int u = 0; u < lines; ++u) {
    for (int v = 0; v < samples; ++v) {
      m.at(u, v) = static_cast<float>(10 * u + v) + 0.5f;
    }
  }
  write(path("m.mhd"), m);
  const auto raw = read_bytes(path("m.raw"));
  ASSERT_EQ(raw.size(), std::size_t{lines * samples * 4});
  for (int v = 0; v < samples; ++v) {
    for (int u = 0; u < lines; ++u) {
      const auto k = static_cast<std::size_t>(u + v * lines) * 4; // MetaIO order
      std::uint32_t b = 0;
      for (int i = 3; i >= 0; --i) {
        b = (b << 8) | raw[k + static_cast<std::size_t>(i)];
      }
      EXPECT_EQ(std::bit_cast<float>(b), static_cast<float>(10 * u + v) + 0.5f) << "u=" << u << " v=" << v;
    }
  }
  const std::string h = read_text(path("m.mhd"));
  EXPECT_NE(h.find("PalpaDataOrder = LineFastest\n"), std::string::npos) << h;
  EXPECT_NE(h.find("scan-line index varies fastest"), std::string::npos) << h;
  // The order comment comes before ElementDataFile, where MetaIO readers still parse.
  EXPECT_LT(h.find("scan-line index varies fastest"), h.find("ElementDataFile"));
  EXPECT_EQ(parse_header(path("m.mhd")).order, DataOrder::line_fastest);
}

TEST_F(MetaImage, MapReaderTakesLineIndexFastestFromDisk) {
  rf_case([](std::string& h) { set_line(h, "DimSize", "DimSize = 3 2"); }, "MET_FLOAT", "PALPA_MAP_2D");
  std::vector<unsigned char> raw;
  for (int k = 0; k < 6; ++k) { // disk element k = (u k % 3, v k / 3)
    const auto b = std::bit_cast<std::uint32_t>(static_cast<float>(100 * (k % 3) + k / 3));
    for (int i = 0; i < 4; ++i) {
      raw.push_back(static_cast<unsigned char>((b >> (8 * i)) & 0xff));
    }
  }
  write_bytes(path("case.raw"), raw);
  const FloatMap m = read_float_map(path("case.mhd"));
  for (int u = 0; u < 3; ++u) {
    for (int v = 0; v < 2; ++v) {
      EXPECT_EQ(m.at(u, v), static_cast<float>(100 * u + v)) << "u=" << u << " v=" << v;
    }
  }
}

TEST_F(MetaImage, DataOrderKeyMustMatchTheImageType) {
  // Accepted: the key naming the type's own order, in either type.
  const auto rf = rf_case([](std::string& h) { h += "PalpaDataOrder = SampleFastest\n"; });
  EXPECT_EQ(read_rf(rf).lines, 2);
  const auto map =
      rf_case([](std::string& h) { h += "PalpaDataOrder = LineFastest\n"; }, "MET_FLOAT", "PALPA_MAP_2D");
  EXPECT_EQ(read_float_map(map).lines, 2);
  // Rejected: the other order (a transposed file), an unknown value, a key on an unknown type.
  const auto rf_bad = rf_case([](std::string& h) { h += "PalpaDataOrder = LineFastest\n"; });
  expect_error([&] { (void)read_rf(rf_bad); }, {rf_bad.string(), "'PalpaDataOrder' = 'LineFastest'",
                                                "SampleFastest for UltrasoundImageType = RF_2D"});
  const auto map_bad =
      rf_case([](std::string& h) { h += "PalpaDataOrder = SampleFastest\n"; }, "MET_FLOAT", "PALPA_MAP_2D");
  expect_error(
      [&] { (void)read_float_map(map_bad); },
      {map_bad.string(), "'PalpaDataOrder' = 'SampleFastest'", "LineFastest for UltrasoundImageType"});
  const auto odd = rf_case([](std::string& h) { h += "PalpaDataOrder = ColumnMajor\n"; });
  expect_error([&] { (void)read_rf(odd); },
               {odd.string(), "'PalpaDataOrder' = 'ColumnMajor'", "SampleFastest or LineFastest"});
  const auto other =
      rf_case([](std::string& h) { h += "PalpaDataOrder = LineFastest\n"; }, "MET_SHORT", "PRESCAN_2D");
  expect_error([&] { (void)parse_header(other); }, {other.string(), "'PalpaDataOrder'", "PRESCAN_2D"});
}

// ------------------------------------------------ the fixture UsTK wrote

/// tests/fixtures/ustk/: written by UsTK's usImageIo::write (README there).
fs::path ustk_fixture_dir() {
  return fs::path(PALPA_SOURCE_DIR) / "tests" / "fixtures" / "ustk";
}

ProbeGeometry ustk_fixture_geometry() {
  ProbeGeometry g;
  g.convex = true;
  g.transducer_radius_m = 0.0398;
  g.scan_line_pitch = 0.01068;
  g.transmit_frequency_hz = 4.5e6;
  g.sampling_frequency_hz = 40e6;
  g.axial_resolution_m = 1.925e-5;
  return g;
}

TEST_F(MetaImage, ReadsTheRfFileUstkWrote) {
  const RfFrame f = read_rf(ustk_fixture_dir() / "ustk_rf2d_8x64.mhd");
  ASSERT_EQ(f.lines, 8);
  ASSERT_EQ(f.samples, 64);
  EXPECT_EQ(f.geometry, ustk_fixture_geometry());
  EXPECT_EQ(f.timestamp_s, 0.0); // UsTK leaves Timestamp empty
  int wrong = 0;
  for (int l = 0; l < f.lines; ++l) {
    for (int n = 0; n < f.samples; ++n) {
      wrong += f.at(l, n) == 100 * l + n ? 0 : 1;
    }
  }
  EXPECT_EQ(wrong, 0) << "value at (l, n) must be 100 l + n";
  EXPECT_EQ(f.at(1, 0), 100);
  EXPECT_EQ(f.at(7, 63), 763);
}

TEST_F(MetaImage, WritesTheRfBytesUstkWrote) {
  RfFrame f(ustk_fixture_geometry(), 8, 64);
  for (int l = 0; l < f.lines; ++l) {
    for (int n = 0; n < f.samples; ++n) {
      f.at(l, n) = static_cast<std::int16_t>(100 * l + n);
    }
  }
  write(path("palpa_rf2d_8x64.mhd"), f);
  const auto ours = read_bytes(path("palpa_rf2d_8x64.raw"));
  const auto ustk = read_bytes(ustk_fixture_dir() / "ustk_rf2d_8x64.raw");
  ASSERT_EQ(ustk.size(), std::size_t{8 * 64 * 2});
  EXPECT_EQ(ours, ustk);
  // And the image UsTK's file holds is the one palpa wrote.
  expect_same_image(read_rf(ustk_fixture_dir() / "ustk_rf2d_8x64.mhd"), f);
}

TEST_F(MetaImage, UstkHeaderWithPalpaWrittenDataReadsTheSameImage) {
  // A palpa-written .raw behind UsTK's own header: what UsTK's reader gets.
  fs::copy_file(ustk_fixture_dir() / "ustk_rf2d_8x64.mhd", path("u.mhd"));
  RfFrame f(ustk_fixture_geometry(), 8, 64);
  for (std::size_t k = 0; k < f.data.size(); ++k) {
    f.data[k] = static_cast<std::int16_t>(static_cast<int>(k * 37 % 4001) - 2000);
  }
  write(path("p.mhd"), f);
  fs::copy_file(path("p.raw"), path("ustk_rf2d_8x64.raw"));
  EXPECT_EQ(read_rf(path("u.mhd")).data, f.data);
}

// ------------------------------------------------------- UsTK compatibility

/// Exactly what UsTK's usMetaHeaderParser::parse() writes for an RF_2D image
/// from usImageIo::write: no ObjectType/Offset, "%d %d " and "%f %f " with a
/// trailing blank, booleans streamed as 0/1, std::scientific reals, integer
/// frequencies, Comment lines, and an empty Timestamp (usImageIo does not set one).
std::string ustk_rf2d_header(const std::string& eol, const std::string& timestamp_value) {
  const std::vector<std::string> l = {
      "NDims = 2",
      "DimSize = 3 2 ",
      "ElementSpacing = 1.000000 1.000000 ",
      "ElementType = MET_SHORT",
      "ElementByteOrderMSB = 0",
      "ElementDataFile = ustk.raw",
      "Comment = Availables ultrasound image types are RF_2D, RF_3D, PRESCAN_2D, PRESCAN_3D, "
      "POSTSCAN_2D and POSTSCAN_3D.",
      "UltrasoundImageType = RF_2D",
      "Comment = True if probe transducer is convex, false if linear. ",
      "IsTransducerConvex = 1",
      "Comment = Radius between the scan lines intersection and the first pixel of each line "
      "acquired (in meters). 0 if linear probe.",
      "TransducerRadius = 3.980000e-02",
      "Comment = Distance between 2 scan lines (in radians or meters).",
      "ScanLinePitch = 1.068000e-02",
      "Comment = Frequency of the ultrasound wave sent (Hz).",
      "TransmitFrequency = 4500000",
      "Comment = Frequency used to sample the ultrasound wave received (Hz).",
      "SamplingFrequency = 40000000",
      "Comment = The axial resolution is the distance in meters between two successives "
      "RF-samples in a scan line.",
      "AxialResolution = 1.953000e-05",
      "Comment = The timestamp is expressed in ms since epoch.",
      "Timestamp = " + timestamp_value};
  std::string out;
  for (const auto& s : l) {
    out += s + eol;
  }
  return out;
}

void check_ustk_frame(const RfFrame& f, double timestamp_s) {
  EXPECT_EQ(f.lines, 3);
  EXPECT_EQ(f.samples, 2);
  EXPECT_TRUE(f.geometry.convex);
  EXPECT_EQ(f.geometry.transducer_radius_m, 0.0398);
  EXPECT_EQ(f.geometry.scan_line_pitch, 0.01068);
  EXPECT_EQ(f.geometry.transmit_frequency_hz, 4.5e6);
  EXPECT_EQ(f.geometry.sampling_frequency_hz, 4.0e7);
  EXPECT_EQ(f.geometry.axial_resolution_m, 1.953e-5);
  EXPECT_EQ(f.timestamp_s, timestamp_s);
  EXPECT_EQ(f.offset[0], 0.0);
  EXPECT_EQ(f.spacing[1], 1.0);
  // disk (each line contiguous, UsTK): 10 11 | 20 21 | 30 31  ->  at(u, v) = 10 * (u + 1) + v
  for (int u = 0; u < 3; ++u) {
    for (int v = 0; v < 2; ++v) {
      EXPECT_EQ(f.at(u, v), 10 * (u + 1) + v);
    }
  }
}

TEST_F(MetaImage, ReadsHeaderWrittenTheWayUstkWritesIt) {
  write_text(path("ustk.mhd"), ustk_rf2d_header("\n", ""));
  write_bytes(path("ustk.raw"), le16({10, 11, 20, 21, 30, 31}));
  check_ustk_frame(read_rf(path("ustk.mhd")), 0.0);
}

TEST_F(MetaImage, ReadsUstkHeaderWithCrLfAndOneTimestamp) {
  write_text(path("ustk.mhd"), ustk_rf2d_header("\r\n", "1702459023123 "));
  write_bytes(path("ustk.raw"), le16({10, 11, 20, 21, 30, 31}));
  check_ustk_frame(read_rf(path("ustk.mhd")), 1702459023.123);
}

// ------------------------------------------------------ byte order, offsets

TEST_F(MetaImage, BigEndianRfIsSwapped) {
  rf_case([](std::string& h) { set_line(h, "ElementByteOrderMSB", "ElementByteOrderMSB = True"); });
  write_bytes(path("case.raw"), {0x01, 0x02, 0xff, 0xfe, 0, 3, 0, 0, 0, 0, 0x80, 0x00});
  const RfFrame f = read_rf(path("case.mhd"));
  EXPECT_EQ(f.at(0, 0), 0x0102);
  EXPECT_EQ(f.at(0, 1), static_cast<std::int16_t>(0xfffe)); // -2
  EXPECT_EQ(f.at(0, 2), 3);
  EXPECT_EQ(f.at(1, 0), 0);
  EXPECT_EQ(f.at(1, 2), std::numeric_limits<std::int16_t>::min());
}

TEST_F(MetaImage, BigEndianFloatViaBinaryDataByteOrderMsbIsSwapped) {
  rf_case(
      [](std::string& h) {
        set_line(h, "ElementByteOrderMSB", "BinaryDataByteOrderMSB = True");
        set_line(h, "UltrasoundImageType", "UltrasoundImageType = PALPA_MAP_2D");
      },
      "MET_FLOAT");
  std::vector<unsigned char> raw;
  for (int k = 0; k < 6; ++k) {
    const auto b = std::bit_cast<std::uint32_t>(0.25f * static_cast<float>(k) - 0.5f);
    for (int s = 24; s >= 0; s -= 8) {
      raw.push_back(static_cast<unsigned char>((b >> s) & 0xff));
    }
  }
  write_bytes(path("case.raw"), raw);
  const FloatMap m = read_float_map(path("case.mhd"));
  for (int k = 0; k < 6; ++k) {
    EXPECT_EQ(m.at(k % 2, k / 2), 0.25f * static_cast<float>(k) - 0.5f);
  }
}

TEST_F(MetaImage, HeaderSizeSkipsLeadingBytes) {
  rf_case([](std::string& h) { h += "HeaderSize = 3\n"; });
  write_bytes(path("case.raw"), {9, 9, 9, 1, 0, 2, 0, 3, 0, 4, 0, 5, 0, 6, 0});
  const RfFrame f = read_rf(path("case.mhd"));
  EXPECT_EQ(f.at(0, 0), 1);
  EXPECT_EQ(f.at(0, 1), 2);
  EXPECT_EQ(f.at(1, 0), 4);
  EXPECT_EQ(f.at(1, 2), 6);
}

TEST_F(MetaImage, HeaderSizeMinusOneReadsTheTail) {
  rf_case([](std::string& h) { h += "HeaderSize = -1\n"; });
  write_bytes(path("case.raw"), {9, 9, 9, 9, 9, 1, 0, 2, 0, 3, 0, 4, 0, 5, 0, 6, 0});
  const RfFrame f = read_rf(path("case.mhd"));
  EXPECT_EQ(f.at(0, 0), 1);
  EXPECT_EQ(f.at(1, 2), 6);
}

TEST_F(MetaImage, PositionIsASynonymOfOffsetAndUnknownKeysAreIgnored) {
  rf_case([](std::string& h) {
    set_line(h, "Offset", "Position = 1.5 -2");
    h += "AnatomicalOrientation = RAI\nSomeVendorKey = whatever 1 2 3\n";
  });
  const RfFrame f = read_rf(path("case.mhd"));
  EXPECT_EQ(f.offset[0], 1.5);
  EXPECT_EQ(f.offset[1], -2.0);
}

TEST_F(MetaImage, ParseHeaderExposesTheResolvedDataFile) {
  const MetaHeader h = parse_header(rf_case());
  EXPECT_EQ(h.data_file, fs::weakly_canonical(path("case.raw")));
  EXPECT_EQ(h.lines, 2);
  EXPECT_EQ(h.samples, 3);
  EXPECT_EQ(h.image_type, "RF_2D");
  EXPECT_EQ(h.timestamp_s, 1.5);
}

// -------------------------------------------------------------- rejections

class MissingKey : public MetaImage, public ::testing::WithParamInterface<const char*> {};

TEST_P(MissingKey, IsRejectedNamingKeyAndFile) {
  const std::string key = GetParam();
  const auto mhd = rf_case([&](std::string& h) { set_line(h, key, ""); });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "missing required key '" + key + "'"});
}

INSTANTIATE_TEST_SUITE_P(Required, MissingKey,
                         ::testing::Values("NDims", "DimSize", "ElementType", "ElementDataFile",
                                           "UltrasoundImageType", "IsTransducerConvex", "TransducerRadius",
                                           "ScanLinePitch", "TransmitFrequency", "SamplingFrequency",
                                           "AxialResolution"));

TEST_F(MetaImage, LinearProbeMayOmitTransducerRadius) {
  const auto mhd = rf_case([](std::string& h) {
    set_line(h, "IsTransducerConvex", "IsTransducerConvex = 0");
    set_line(h, "TransducerRadius", "");
  });
  EXPECT_EQ(read_rf(mhd).geometry.transducer_radius_m, 0.0);
}

TEST_F(MetaImage, RejectsDuplicatedKey) {
  const auto mhd = rf_case([](std::string& h) { h += "ScanLinePitch = 0.01068\n"; });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'ScanLinePitch' given twice"});
}

TEST_F(MetaImage, RejectsOffsetGivenTwiceThroughSynonyms) {
  const auto mhd = rf_case([](std::string& h) { h += "Origin = 0 0\n"; });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'Origin'", "only one of Offset"});
}

TEST_F(MetaImage, RejectsNDimsDifferentFromDimSizeCount) {
  const auto mhd = rf_case([](std::string& h) { set_line(h, "DimSize", "DimSize = 2 3 1"); });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'DimSize'", "NDims = 2 entries"});
}

TEST_F(MetaImage, RejectsNDimsOtherThanTwo) {
  const auto mhd = rf_case([](std::string& h) { set_line(h, "NDims", "NDims = 3"); });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'NDims' = '3'", "expected 2"});
}

TEST_F(MetaImage, RejectsElementSpacingCountDifferentFromNDims) {
  const auto mhd = rf_case([](std::string& h) { set_line(h, "ElementSpacing", "ElementSpacing = 1"); });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'ElementSpacing'", "NDims = 2"});
}

TEST_F(MetaImage, ReadRfRejectsFloatElements) {
  const auto mhd = rf_case({}, "MET_FLOAT");
  expect_error([&] { (void)read_rf(mhd); },
               {mhd.string(), "'ElementType' = MET_FLOAT", "expected MET_SHORT"});
}

TEST_F(MetaImage, ReadFloatMapRejectsShortElements) {
  const auto mhd = rf_case({}, "MET_SHORT", "PALPA_MAP_2D");
  expect_error([&] { (void)read_float_map(mhd); },
               {mhd.string(), "'ElementType' = MET_SHORT", "expected MET_FLOAT"});
}

TEST_F(MetaImage, RejectsUnsupportedElementType) {
  const auto mhd = rf_case({}, "MET_UCHAR");
  expect_error([&] { (void)read_rf(mhd); },
               {mhd.string(), "'ElementType' = 'MET_UCHAR'", "MET_SHORT or MET_FLOAT"});
}

TEST_F(MetaImage, ReadFloatMapRejectsRfImageType) {
  const auto mhd = rf_case({}, "MET_FLOAT", "RF_2D");
  expect_error([&] { (void)read_float_map(mhd); },
               {mhd.string(), "'UltrasoundImageType' = 'RF_2D'", "expected PALPA_MAP_2D"});
}

TEST_F(MetaImage, ReadRfRejectsOtherImageType) {
  const auto mhd = rf_case({}, "MET_SHORT", "PRESCAN_2D");
  expect_error([&] { (void)read_rf(mhd); },
               {mhd.string(), "'UltrasoundImageType' = 'PRESCAN_2D'", "expected RF_2D"});
}

TEST_F(MetaImage, RejectsObjectTypeOtherThanImage) {
  const auto mhd = rf_case([](std::string& h) { set_line(h, "ObjectType", "ObjectType = Mesh"); });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'ObjectType' = 'Mesh'", "Image"});
}

TEST_F(MetaImage, RejectsSeveralChannels) {
  const auto mhd = rf_case([](std::string& h) { h += "ElementNumberOfChannels = 2\n"; });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'ElementNumberOfChannels'", "1"});
}

TEST_F(MetaImage, RejectsCompressedData) {
  const auto mhd = rf_case([](std::string& h) { h += "CompressedData = True\n"; });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'CompressedData'", "False"});
}

TEST_F(MetaImage, RejectsAsciiData) {
  const auto mhd = rf_case([](std::string& h) { h += "BinaryData = False\n"; });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'BinaryData'", "True"});
}

TEST_F(MetaImage, RejectsContradictoryByteOrders) {
  const auto mhd = rf_case([](std::string& h) { h += "BinaryDataByteOrderMSB = True\n"; });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'BinaryDataByteOrderMSB'", "same byte order"});
}

TEST_F(MetaImage, RejectsNonBooleanValue) {
  const auto mhd =
      rf_case([](std::string& h) { set_line(h, "IsTransducerConvex", "IsTransducerConvex = yes"); });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'IsTransducerConvex'", "a boolean"});
}

TEST_F(MetaImage, RejectsHeaderSizeBelowMinusOne) {
  const auto mhd = rf_case([](std::string& h) { h += "HeaderSize = -2\n"; });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'HeaderSize'", ">= -1"});
}

struct BadValue {
  const char* key;
  const char* value;
  const char* expected; ///< fragment of the message
};

class RejectsValue : public MetaImage, public ::testing::WithParamInterface<BadValue> {};

std::ostream& operator<<(std::ostream& os, const BadValue& b) {
  return os << b.key << " = '" << b.value << "'";
}

std::string case_name(const ::testing::TestParamInfo<BadValue>& param) {
  return std::string(param.param.key) + std::to_string(param.index);
}

TEST_P(RejectsValue, NamingKeyValueAndExpectation) {
  const BadValue p = GetParam();
  const auto mhd = rf_case([&](std::string& h) { set_line(h, p.key, std::string(p.key) + " = " + p.value); });
  std::string quoted_key = "'"; // built with append: GCC 12 -Wrestrict false positive on "'" + s
  quoted_key.append(p.key).append("'");
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), quoted_key, p.value, p.expected});
}

INSTANTIATE_TEST_SUITE_P(NonPositive, RejectsValue,
                         ::testing::Values(BadValue{"DimSize", "0 3", "[1, 2147483647]"},
                                           BadValue{"DimSize", "2 -3", "[1, 2147483647]"},
                                           BadValue{"DimSize", "2 2147483648", "[1, 2147483647]"},
                                           BadValue{"AxialResolution", "0", "> 0"},
                                           BadValue{"AxialResolution", "-1.953e-05", "> 0"},
                                           BadValue{"TransmitFrequency", "0", "> 0"},
                                           BadValue{"SamplingFrequency", "-40000000", "> 0"},
                                           BadValue{"ScanLinePitch", "0", "> 0"},
                                           BadValue{"ElementSpacing", "1 0", "> 0"},
                                           BadValue{"TransducerRadius", "0", "convex probe"},
                                           BadValue{"TransducerRadius", "-0.0398", "convex probe"}),
                         case_name);

INSTANTIATE_TEST_SUITE_P(NonNumeric, RejectsValue,
                         ::testing::Values(BadValue{"NDims", "two", "integer"},
                                           BadValue{"DimSize", "2 3x", "integers"},
                                           BadValue{"DimSize", "2 3.0", "integers"},
                                           BadValue{"ElementSpacing", "1 abc", "finite numbers"},
                                           BadValue{"Offset", "0 nan", "finite numbers"},
                                           BadValue{"TransducerRadius", "4cm", "finite number"},
                                           BadValue{"ScanLinePitch", "", "finite number"},
                                           BadValue{"TransmitFrequency", "inf", "finite number"},
                                           BadValue{"SamplingFrequency", "40 MHz", "finite number"},
                                           BadValue{"AxialResolution", "1e999", "finite number"},
                                           BadValue{"Timestamp", "12.5", "unsigned integer"},
                                           BadValue{"Timestamp", "-3", "unsigned integer"},
                                           BadValue{"Timestamp", "1 2", "one value"}),
                         case_name);

TEST_F(MetaImage, RejectsTimestampsThatDisagree) {
  const auto mhd = rf_case([](std::string& h) { h += "PalpaTimestamp = 2.5\n"; }); // vs 1500 ms
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'PalpaTimestamp'", "Timestamp = 1500"});
}

TEST_F(MetaImage, RejectsNegativePalpaTimestamp) {
  const auto mhd = rf_case([](std::string& h) {
    set_line(h, "Timestamp", "");
    h += "PalpaTimestamp = -1\n";
  });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'PalpaTimestamp' = '-1'", ">= 0"});
}

TEST_F(MetaImage, RejectsNonNumericFrameId) {
  const auto mhd = rf_case([](std::string& h) { h += "PalpaFrameId = -7\n"; });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'PalpaFrameId' = '-7'", "unsigned"});
}

TEST_F(MetaImage, RejectsLocalDataFile) {
  const auto mhd = rf_case([](std::string& h) { set_line(h, "ElementDataFile", "ElementDataFile = LOCAL"); });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'ElementDataFile' = 'LOCAL'"});
}

TEST_F(MetaImage, RejectsListDataFile) {
  const auto mhd = rf_case([](std::string& h) { set_line(h, "ElementDataFile", "ElementDataFile = LIST"); });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'ElementDataFile' = 'LIST'"});
}

TEST_F(MetaImage, RejectsDataFilePattern) {
  const auto mhd =
      rf_case([](std::string& h) { set_line(h, "ElementDataFile", "ElementDataFile = s%03d.raw 1 3 1"); });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'ElementDataFile'", "pattern"});
}

TEST_F(MetaImage, RejectsLineWithoutEquals) {
  const auto mhd = rf_case([](std::string& h) { h += "just some words\n"; });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "line 17", "'Key = Value'"});
}

TEST_F(MetaImage, RejectsBadKeyCharacters) {
  const auto mhd = rf_case([](std::string& h) { h += "Dim Size = 2 3\n"; });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'Dim Size'", "letters, digits"});
}

TEST_F(MetaImage, RejectsControlBytesInHeader) {
  const auto mhd = rf_case([](std::string& h) { h += std::string("Note = a\0b\n", 11); });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "\\x00", "control byte"});
}

TEST_F(MetaImage, RejectsMissingHeader) {
  expect_error([&] { (void)read_rf(path("nope.mhd")); }, {path("nope.mhd").string(), "not found"});
}

TEST_F(MetaImage, RejectsOversizedHeader) {
  write_text(path("big.mhd"), std::string((1u << 20) + 1, 'x'));
  expect_error([&] { (void)read_rf(path("big.mhd")); }, {path("big.mhd").string(), "at most"});
}

// ------------------------------------------------------------- data files

TEST_F(MetaImage, RejectsRawLargerThanDimSize) {
  const auto mhd = rf_case();
  write_bytes(path("case.raw"), std::vector<unsigned char>(14, 0));
  expect_error([&] { (void)read_rf(mhd); },
               {canon("case.raw"), "size mismatch", "14 bytes", "DimSize = 2 3", "12"});
}

TEST_F(MetaImage, RejectsTruncatedRaw) {
  const auto mhd = rf_case();
  write_bytes(path("case.raw"), std::vector<unsigned char>(11, 0));
  expect_error([&] { (void)read_rf(mhd); }, {canon("case.raw"), "truncated", "11 bytes", "DimSize = 2 3"});
}

TEST_F(MetaImage, RejectsTruncatedRawAfterHeaderSize) {
  const auto mhd = rf_case([](std::string& h) { h += "HeaderSize = 100\n"; });
  expect_error([&] { (void)read_rf(mhd); }, {canon("case.raw"), "truncated", "HeaderSize"});
}

TEST_F(MetaImage, RejectsMissingRaw) {
  const auto mhd = rf_case();
  fs::remove(path("case.raw"));
  expect_error([&] { (void)read_rf(mhd); }, {"case.raw", "not found", mhd.string()});
}

TEST_F(MetaImage, RejectsDirectoryAsRaw) {
  const auto mhd = rf_case([](std::string& h) { set_line(h, "ElementDataFile", "ElementDataFile = sub"); });
  fs::create_directory(path("sub"));
  expect_error([&] { (void)read_rf(mhd); }, {"sub", "regular file", mhd.string()});
}

TEST_F(MetaImage, RejectsDataFileEscapingWithDotDot) {
  write_bytes(dir_.parent_path() / "x.raw", std::vector<unsigned char>(12, 0));
  const auto mhd =
      rf_case([](std::string& h) { set_line(h, "ElementDataFile", "ElementDataFile = ../x.raw"); });
  expect_error([&] { (void)read_rf(mhd); },
               {mhd.string(), "'ElementDataFile' = '../x.raw'", "inside the header's folder"});
}

TEST_F(MetaImage, AcceptsDotDotThatStaysInside) {
  fs::create_directory(path("sub"));
  const auto mhd =
      rf_case([](std::string& h) { set_line(h, "ElementDataFile", "ElementDataFile = sub/../case.raw"); });
  EXPECT_EQ(read_rf(mhd).lines, 2);
}

TEST_F(MetaImage, RejectsAbsoluteDataFile) {
  const fs::path raw = fs::absolute(path("case.raw"));
  const auto mhd =
      rf_case([&](std::string& h) { set_line(h, "ElementDataFile", "ElementDataFile = " + raw.string()); });
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'ElementDataFile'", "absolute"});
}

TEST_F(MetaImage, RejectsSymlinkPointingOutside) {
  const fs::path outside = dir_.parent_path() / "outside.raw";
  write_bytes(outside, std::vector<unsigned char>(12, 0));
  const auto mhd =
      rf_case([](std::string& h) { set_line(h, "ElementDataFile", "ElementDataFile = link.raw"); });
  fs::create_symlink(outside, path("link.raw"));
  expect_error([&] { (void)read_rf(mhd); }, {mhd.string(), "'ElementDataFile' = 'link.raw'", "outside.raw"});
}

TEST_F(MetaImage, AcceptsSymlinkInsideTheFolder) {
  const auto mhd =
      rf_case([](std::string& h) { set_line(h, "ElementDataFile", "ElementDataFile = link.raw"); });
  fs::create_symlink(path("case.raw"), path("link.raw"));
  EXPECT_EQ(read_rf(mhd).samples, 3);
}

// ----------------------------------------------------------- non-finite maps

FloatMap small_map() {
  FloatMap m(convex_probe(), 2, 3);
  for (std::size_t k = 0; k < m.data.size(); ++k) {
    m.data[k] = 0.001f * static_cast<float>(k);
  }
  return m;
}

TEST_F(MetaImage, FloatMapWithNanIsRejectedByDefault) {
  FloatMap m = small_map();
  m.at(1, 2) = std::numeric_limits<float>::quiet_NaN();
  write(path("m.mhd"), m);
  expect_error([&] { (void)read_float_map(path("m.mhd")); },
               {canon("m.raw"), "(line 1, sample 2) = NaN", "NanPolicy::reject"});
}

TEST_F(MetaImage, FloatMapWithInfIsRejectedEvenWhenNanIsAllowed) {
  rf_case({}, "MET_FLOAT", "PALPA_MAP_2D");
  std::vector<unsigned char> raw(24, 0);
  const auto inf = std::bit_cast<std::uint32_t>(-std::numeric_limits<float>::infinity());
  for (int b = 0; b < 4; ++b) { // disk element 3 = (u 1, v 1), little-endian
    raw[static_cast<std::size_t>(12 + b)] = static_cast<unsigned char>((inf >> (8 * b)) & 0xff);
  }
  write_bytes(path("case.raw"), raw);
  expect_error([&] { (void)read_float_map(path("case.mhd"), NanPolicy::allow); },
               {canon("case.raw"), "(line 1, sample 1) = -Inf", "finite value or NaN"});
}

// ------------------------------------------------------------ writer checks

TEST_F(MetaImage, WriterRejectsDataSizeMismatch) {
  RfFrame f = random_rf(convex_probe(), 2, 3, 7);
  f.data.pop_back();
  expect_error([&] { write(path("w.mhd"), f); }, {path("w.mhd").string(), "5 elements", "6"});
  EXPECT_FALSE(fs::exists(path("w.mhd")));
}

TEST_F(MetaImage, WriterRejectsInvalidGeometry) {
  RfFrame f = random_rf(convex_probe(), 2, 3, 8);
  f.geometry.scan_line_pitch = -0.01;
  expect_error([&] { write(path("w.mhd"), f); }, {path("w.mhd").string(), "'ScanLinePitch' = -0.01", "> 0"});
  EXPECT_FALSE(fs::exists(path("w.raw")));
}

TEST_F(MetaImage, WriterRejectsNegativeTimestamp) {
  RfFrame f = random_rf(convex_probe(), 2, 3, 9);
  f.timestamp_s = -1.0;
  expect_error([&] { write(path("w.mhd"), f); }, {path("w.mhd").string(), "'PalpaTimestamp'"});
}

TEST_F(MetaImage, WriterRejectsInfInMap) {
  FloatMap m = small_map();
  m.at(0, 1) = std::numeric_limits<float>::infinity();
  expect_error([&] { write(path("w.mhd"), m); }, {path("w.mhd").string(), "(line 0, sample 1) = +Inf"});
}

TEST_F(MetaImage, WriterRejectsMissingFolder) {
  expect_error([&] { write(path("no/such/dir/w.mhd"), random_rf(convex_probe(), 2, 2, 1)); },
               {"w.raw", "cannot open"});
}

TEST_F(MetaImage, WriterRejectsHeaderNamedLikeItsDataFile) {
  expect_error([&] { write(path("w.raw"), random_rf(convex_probe(), 2, 2, 1)); },
               {path("w.raw").string(), "ends in .raw"});
}

// ------------------------------------------------------------------ garbage

/// Runs `f`; success or MetaImageError are fine, anything else is a defect.
template <class F>
void expect_success_or_metaimage_error(F&& f, const std::string& what) {
  try {
    f();
  } catch (const MetaImageError&) {
  } catch (const std::exception& e) {
    ADD_FAILURE() << what << ": unexpected exception " << typeid(e).name() << ": " << e.what();
  } catch (...) {
    ADD_FAILURE() << what << ": unexpected non-std exception";
  }
}

TEST_F(MetaImage, RandomBytesNeverCrash) {
  std::mt19937 rng(20261213);
  std::uniform_int_distribution<int> byte(0, 255);
  std::uniform_int_distribution<int> len(0, 400);
  const auto raw = path("case.raw");
  write_bytes(raw, std::vector<unsigned char>(12, 0));
  int errors = 0;
  for (int i = 0; i < 300; ++i) {
    std::string h(static_cast<std::size_t>(len(rng)), '\0');
    for (auto& c : h) {
      c = static_cast<char>(byte(rng));
    }
    write_text(path("case.mhd"), h);
    try {
      (void)read_rf(path("case.mhd"));
    } catch (const MetaImageError&) {
      ++errors;
    } catch (...) {
      ADD_FAILURE() << "iteration " << i << ": not a MetaImageError";
    }
  }
  EXPECT_EQ(errors, 300); // random bytes are never a complete valid header
}

TEST_F(MetaImage, RandomHeaderLinesNeverCrash) {
  // Mutates a valid header line by line: drop, duplicate, swap values between
  // keys, replace values by random tokens; raw sizes vary too.
  std::mt19937 rng(7);
  const std::vector<std::string> tokens = {"",
                                           "0",
                                           "1",
                                           "-1",
                                           "2",
                                           "3",
                                           "True",
                                           "False",
                                           "nan",
                                           "inf",
                                           "1e308",
                                           "-0",
                                           "999999999999",
                                           "2147483648",
                                           "MET_FLOAT",
                                           "MET_SHORT",
                                           "RF_2D",
                                           "LOCAL",
                                           "../x",
                                           "/etc/passwd",
                                           "case.raw",
                                           "2 3",
                                           "2 3 4",
                                           "0.5 0.5",
                                           "PALPA_MAP_2D",
                                           "=",
                                           "%d",
                                           "1.5e-5",
                                           "18446744073709551616",
                                           "4 3"};
  const std::vector<std::string> keys = {"ObjectType",
                                         "NDims",
                                         "DimSize",
                                         "ElementSpacing",
                                         "Offset",
                                         "ElementType",
                                         "ElementByteOrderMSB",
                                         "ElementDataFile",
                                         "UltrasoundImageType",
                                         "IsTransducerConvex",
                                         "TransducerRadius",
                                         "ScanLinePitch",
                                         "TransmitFrequency",
                                         "SamplingFrequency",
                                         "AxialResolution",
                                         "Timestamp",
                                         "HeaderSize",
                                         "PalpaTimestamp",
                                         "PalpaFrameId",
                                         "BinaryDataByteOrderMSB",
                                         "CompressedData",
                                         "ElementNumberOfChannels",
                                         "Position"};
  const auto base = rf_case();
  const std::string valid = read_text(base);
  std::vector<std::string> lines;
  {
    std::istringstream in(valid);
    for (std::string l; std::getline(in, l);) {
      lines.push_back(l);
    }
  }
  std::uniform_int_distribution<std::size_t> pick_token(0, tokens.size() - 1);
  std::uniform_int_distribution<std::size_t> pick_key(0, keys.size() - 1);
  std::uniform_int_distribution<int> op(0, 4);
  std::uniform_int_distribution<int> n_ops(1, 4);
  std::uniform_int_distribution<int> raw_size(0, 30);
  int ok = 0;
  for (int i = 0; i < 500; ++i) {
    std::vector<std::string> l = lines;
    const int n = n_ops(rng);
    for (int k = 0; k < n && !l.empty(); ++k) {
      std::uniform_int_distribution<std::size_t> pick_line(0, l.size() - 1);
      const std::size_t j = pick_line(rng);
      switch (op(rng)) {
      case 0: l.erase(l.begin() + static_cast<std::ptrdiff_t>(j)); break;
      case 1: l.push_back(l[j]); break;
      case 2: l[j] = l[j].substr(0, l[j].find('=') + 1) + " " + tokens[pick_token(rng)]; break;
      case 3: l.push_back(keys[pick_key(rng)] + " = " + tokens[pick_token(rng)]); break;
      default: l[j] = l[j].substr(0, std::uniform_int_distribution<std::size_t>(0, l[j].size())(rng)); break;
      }
    }
    std::string h;
    for (const auto& s : l) {
      h += s + "\n";
    }
    write_text(path("case.mhd"), h);
    write_bytes(path("case.raw"), std::vector<unsigned char>(static_cast<std::size_t>(raw_size(rng)), 0x7f));
    expect_success_or_metaimage_error(
        [&] {
          (void)read_rf(path("case.mhd"));
          ++ok;
        },
        "read_rf iteration " + std::to_string(i));
    expect_success_or_metaimage_error([&] { (void)read_float_map(path("case.mhd")); },
                                      "read_float_map iteration " + std::to_string(i));
  }
  // The mutations must leave some files valid, or the test would only probe rejections.
  EXPECT_GT(ok, 0);
  EXPECT_LT(ok, 500);
}

} // namespace
} // namespace palpa::io
