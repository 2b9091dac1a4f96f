// PLUS sequence metafiles (.igs.mha): palpa's writer read back field by field,
// and a file written by hand the way PLUS writes one (not by our writer).
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "palpa/io/plus_sequence.hpp"

using namespace palpa::io;
namespace fs = std::filesystem;

namespace {

fs::path tmp(const std::string& name) {
  return fs::path(::testing::TempDir()) / name;
}

RfFrame random_frame(const ProbeGeometry& g, int lines, int samples, unsigned seed) {
  RfFrame f(g, lines, samples);
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> d(-32768, 32767);
  for (auto& x : f.data) {
    x = static_cast<std::int16_t>(d(rng));
  }
  return f;
}

std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

SequenceFrameInfo info_for(int k) {
  SequenceFrameInfo in;
  in.frame_number = 100 + static_cast<std::uint64_t>(k);
  in.timestamp_s = 12.0 + 0.025 * k;
  // br_M_cp: a rotation about z by 0.1 k rad, translation (0.1, -0.2, 0.05 + 0.001 k) m.
  const double c = std::cos(0.1 * k), s = std::sin(0.1 * k);
  const std::array<double, 16> m = {c, -s, 0, 0.1, s, c, 0, -0.2, 0, 0, 1, 0.05 + 0.001 * k, 0, 0, 0, 1};
  in.probe_to_reference = plus_transform_from_m(m);
  in.contact_force_N = 4.0 + 0.5 * k;
  in.image_ok = k != 1; // one invalid image, as PLUS marks a dropped frame
  return in;
}

} // namespace

TEST(PlusSequence, WriterOutputReadsBackFieldByField) {
  ProbeGeometry g; // convex, the defaults
  const int lines = 5, samples = 7;
  const fs::path file = tmp("seq_roundtrip.igs.mha");
  std::vector<RfFrame> frames;
  {
    PlusSequenceWriter w(file, g, lines, samples);
    for (int k = 0; k < 3; ++k) {
      frames.push_back(random_frame(g, lines, samples, 10 + k));
      w.append(frames.back(), info_for(k));
    }
    EXPECT_EQ(w.frames(), 3);
    w.close();
  }
  EXPECT_FALSE(fs::exists(fs::path(file.string() + ".pixels.part")));
  EXPECT_FALSE(fs::exists(fs::path(file.string() + ".fields.part")));

  PlusSequenceReader r(file);
  EXPECT_EQ(r.frames(), 3);
  EXPECT_EQ(r.header().samples, samples);
  EXPECT_EQ(r.header().lines, lines);
  EXPECT_EQ(r.field("DimSize"), "7 5 3");
  EXPECT_EQ(r.field("Kinds"), "domain domain list");
  EXPECT_EQ(r.field("UltrasoundImageType"), "RF_REAL");
  EXPECT_EQ(r.field("UltrasoundImageOrientation"), "FM");
  EXPECT_EQ(r.field("ElementType"), "MET_SHORT");
  EXPECT_EQ(r.field("ElementDataFile"), "LOCAL");
  ASSERT_TRUE(r.header().geometry.has_value());
  EXPECT_EQ(*r.header().geometry, g);
  EXPECT_DOUBLE_EQ(r.header().spacing_mm[0], g.axial_resolution_m * 1000.0);
  EXPECT_DOUBLE_EQ(r.header().spacing_mm[1], g.scan_line_pitch * g.transducer_radius_m * 1000.0);
  RfFrame got;
  for (int k = 0; k < 3; ++k) {
    const SequenceFrameInfo want = info_for(k);
    const SequenceFrameInfo& in = r.info(k);
    EXPECT_EQ(in.frame_number, want.frame_number);
    EXPECT_EQ(in.timestamp_s, want.timestamp_s);
    EXPECT_EQ(in.probe_to_reference, want.probe_to_reference);
    EXPECT_TRUE(in.transform_ok);
    EXPECT_EQ(in.image_ok, want.image_ok);
    EXPECT_EQ(in.contact_force_N, want.contact_force_N);
    r.read_frame(k, got);
    EXPECT_EQ(got.data, frames[static_cast<std::size_t>(k)].data) << k;
    EXPECT_EQ(got.timestamp_s, want.timestamp_s);
  }
  // The translation is in mm, as PLUS and Slicer expect.
  EXPECT_EQ(r.frame_field(2, "ProbeToReferenceTransformStatus"), "OK");
  EXPECT_DOUBLE_EQ(r.info(2).probe_to_reference[3], 100.0);
  EXPECT_DOUBLE_EQ(r.info(2).probe_to_reference[11], 52.0);
  EXPECT_EQ(r.frame_field(1, "ImageStatus"), "INVALID");
}

TEST(PlusSequence, WriterLayoutIsPlusOrderWithSamplesFastest) {
  ProbeGeometry g;
  g.convex = false;
  g.transducer_radius_m = 0.0;
  g.scan_line_pitch = 3e-4;
  const fs::path file = tmp("seq_layout.igs.mha");
  RfFrame f(g, 2, 3);
  for (int u = 0; u < 2; ++u) {
    for (int v = 0; v < 3; ++v) {
      f.at(u, v) = static_cast<std::int16_t>(10 * u + v - 300); // negative too: two's complement LE
    }
  }
  {
    PlusSequenceWriter w(file, g, 2, 3);
    w.append(f, info_for(0));
  }
  const std::string text = slurp(file);
  EXPECT_EQ(text.rfind("ObjectType = Image\nNDims = 3\n", 0), 0U) << text.substr(0, 80);
  const std::string last = "ElementDataFile = LOCAL\n";
  const auto at = text.find(last);
  ASSERT_NE(at, std::string::npos);
  const std::size_t data = at + last.size();
  ASSERT_EQ(text.size(), data + 2 * 3 * 2); // one frame of 2 x 3 int16, nothing after
  EXPECT_LT(text.find("Seq_Frame0000_ProbeToReferenceTransform = "), at);
  EXPECT_LT(text.find("UltrasoundImageType = RF_REAL\n"), text.find("Seq_Frame0000_"));
  EXPECT_NE(text.find("DimSize = 3 2 1\n"), std::string::npos);
  {
    // ElementSpacing in mm: axial sample spacing, scan-line pitch (linear: the pitch), 1.
    const auto sp = text.find("ElementSpacing = ");
    ASSERT_NE(sp, std::string::npos);
    std::istringstream in(text.substr(sp + 17, text.find('\n', sp) - sp - 17));
    double ax = 0, lat = 0, z = 0;
    in >> ax >> lat >> z;
    EXPECT_DOUBLE_EQ(ax, g.axial_resolution_m * 1000.0);
    EXPECT_DOUBLE_EQ(lat, 0.3);
    EXPECT_EQ(z, 1.0);
  }
  // x (the samples of line 0) fastest, little-endian.
  for (int k = 0; k < 6; ++k) {
    const int u = k / 3, v = k % 3;
    const auto lo = static_cast<unsigned char>(text[data + 2 * k]);
    const auto hi = static_cast<unsigned char>(text[data + 2 * k + 1]);
    EXPECT_EQ(static_cast<std::int16_t>(lo | (hi << 8)), f.at(u, v)) << k;
  }
}

// A two-frame RF sequence as PLUS writes it: ObjectType and NDims first, the
// image fields sorted by name, DimSize padded with blanks (room to update it),
// per-frame fields sorted by name with ImageStatus last, then
// ElementDataFile = LOCAL and the pixels. No palpa probe keys.
TEST(PlusSequence, ReadsAFileWrittenAsPlusWritesIt) {
  const std::string header =
      "ObjectType = Image\n"
      "NDims = 3\n"
      "AnatomicalOrientation = RAI\n"
      "BinaryData = True\n"
      "BinaryDataByteOrderMSB = False\n"
      "CenterOfRotation = 0 0 0\n"
      "CompressedData = False\n"
      "DimSize = 4 3 2                         \n"
      "ElementNumberOfChannels = 1\n"
      "ElementSpacing = 0.0385 0.3 1\n"
      "ElementType = MET_SHORT\n"
      "Kinds = domain domain list\n"
      "Offset = 0 0 0\n"
      "TransformMatrix = 1 0 0 0 1 0 0 0 1\n"
      "UltrasoundImageOrientation = FM\n"
      "UltrasoundImageType = RF_REAL\n"
      "Seq_Frame0000_FrameNumber = 17\n"
      "Seq_Frame0000_ProbeToReferenceTransform = -0.208747 -0.972904 0.0993168 229.828 0.481211 -0.190655 "
      "-0.855521 -44.6484 0.851242 -0.130739 0.50794 -25.0031 0 0 0 1\n"
      "Seq_Frame0000_ProbeToReferenceTransformStatus = OK\n"
      "Seq_Frame0000_Timestamp = 1234.5678\n"
      "Seq_Frame0000_UnfilteredTimestamp = 1234.5701\n"
      "Seq_Frame0000_ImageStatus = OK\n"
      "Seq_Frame0001_FrameNumber = 18\n"
      "Seq_Frame0001_ProbeToReferenceTransform = 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n"
      "Seq_Frame0001_ProbeToReferenceTransformStatus = INVALID\n"
      "Seq_Frame0001_Timestamp = 1234.6178\n"
      "Seq_Frame0001_UnfilteredTimestamp = 1234.6190\n"
      "Seq_Frame0001_ImageStatus = OK\n"
      "ElementDataFile = LOCAL\n";
  std::string bytes = header;
  for (int k = 0; k < 2 * 3 * 4; ++k) { // element k = frame*12 + line*4 + sample
    const auto v = static_cast<std::uint16_t>(static_cast<std::int16_t>(k * 1000 - 12000));
    bytes.push_back(static_cast<char>(v & 0xff));
    bytes.push_back(static_cast<char>(v >> 8));
  }
  const fs::path file = tmp("plus_written.igs.mha");
  std::ofstream(file, std::ios::binary) << bytes;

  PlusSequenceReader r(file);
  ASSERT_EQ(r.frames(), 2);
  EXPECT_EQ(r.header().samples, 4);
  EXPECT_EQ(r.header().lines, 3);
  EXPECT_FALSE(r.header().geometry.has_value());
  EXPECT_EQ(r.info(0).frame_number, 17U);
  EXPECT_DOUBLE_EQ(r.info(0).timestamp_s, 1234.5678);
  EXPECT_DOUBLE_EQ(r.info(0).probe_to_reference[3], 229.828);
  EXPECT_DOUBLE_EQ(r.info(0).probe_to_reference[4], 0.481211);
  EXPECT_TRUE(r.info(0).transform_ok);
  EXPECT_FALSE(r.info(1).transform_ok);
  EXPECT_TRUE(std::isnan(r.info(0).contact_force_N)); // PLUS has no force: unknown
  EXPECT_EQ(r.frame_field(1, "UnfilteredTimestamp"), "1234.6190");
  RfFrame f;
  r.read_frame(1, f);
  EXPECT_EQ(f.lines, 3);
  EXPECT_EQ(f.samples, 4);
  for (int u = 0; u < 3; ++u) {
    for (int v = 0; v < 4; ++v) {
      EXPECT_EQ(f.at(u, v), static_cast<std::int16_t>((12 + u * 4 + v) * 1000 - 12000)) << u << "," << v;
    }
  }
  // Geometry from ElementSpacing (mm): a linear probe.
  EXPECT_FALSE(f.geometry.convex);
  EXPECT_DOUBLE_EQ(f.geometry.axial_resolution_m, 0.0385e-3);
  EXPECT_DOUBLE_EQ(f.geometry.scan_line_pitch, 0.3e-3);
}

namespace {
void write_text(const fs::path& p, const std::string& s) {
  std::ofstream(p, std::ios::binary) << s;
}
std::string error_of(const fs::path& p) {
  try {
    const PlusSequenceReader r(p);
  } catch (const MetaImageError& e) {
    return e.what();
  }
  return "";
}
const char* kMinimal = "ObjectType = Image\nNDims = 3\nDimSize = 2 1 1\nElementType = MET_SHORT\n"
                       "UltrasoundImageOrientation = FM\nUltrasoundImageType = RF_REAL\n"
                       "Seq_Frame0000_Timestamp = 1\nElementDataFile = LOCAL\n";
} // namespace

TEST(PlusSequence, RejectsWhatItCannotReadNamingTheField) {
  const fs::path p = tmp("bad.igs.mha");
  write_text(p, std::string(kMinimal) + "abcd");
  EXPECT_EQ(error_of(p), ""); // the minimal file is fine
  write_text(p, std::string(kMinimal) + "abc");
  EXPECT_NE(error_of(p).find("1 frames of 2 x 1 MET_SHORT"), std::string::npos) << error_of(p);
  std::string bmode = kMinimal;
  bmode.replace(bmode.find("RF_REAL"), 7, "BRIGHTNESS");
  write_text(p, bmode + "abcd");
  EXPECT_NE(error_of(p).find("UltrasoundImageType = BRIGHTNESS"), std::string::npos) << error_of(p);
  std::string mf = kMinimal;
  mf.replace(mf.find("= FM"), 4, "= MF");
  write_text(p, mf + "abcd");
  EXPECT_NE(error_of(p).find("UltrasoundImageOrientation = MF"), std::string::npos) << error_of(p);
  std::string no_end = kMinimal;
  no_end.erase(no_end.find("ElementDataFile"));
  write_text(p, no_end);
  EXPECT_NE(error_of(p).find("ElementDataFile"), std::string::npos) << error_of(p);
  std::string no_ts = kMinimal;
  no_ts.erase(no_ts.find("Seq_Frame0000_Timestamp = 1\n"), 28);
  write_text(p, no_ts + "abcd");
  EXPECT_NE(error_of(p).find("Seq_Frame0000_Timestamp is missing"), std::string::npos) << error_of(p);
  std::string bad_tr = kMinimal;
  bad_tr.insert(bad_tr.find("ElementDataFile"), "Seq_Frame0000_ProbeToReferenceTransform = 1 0 0\n");
  write_text(p, bad_tr + "abcd");
  EXPECT_NE(error_of(p).find("3 numbers, expected 16"), std::string::npos) << error_of(p);
  write_text(p, "NDims = 3\n");
  EXPECT_NE(error_of(p).find("ObjectType = Image"), std::string::npos) << error_of(p);
}

TEST(PlusSequence, WriterRejectsAFrameOfAnotherSize) {
  ProbeGeometry g;
  PlusSequenceWriter w(tmp("seq_size.igs.mha"), g, 4, 8);
  const RfFrame f(g, 4, 9);
  try {
    w.append(f, {});
    FAIL();
  } catch (const MetaImageError& e) {
    EXPECT_NE(std::string(e.what()).find("expected 4 x 8"), std::string::npos) << e.what();
  }
}
