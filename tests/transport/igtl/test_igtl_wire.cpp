// The OpenIGTLink codec (wire.hpp) against what we did not write: the CRC-64
// catalogue check value, header and IMAGE/TRANSFORM bytes laid out by hand
// from the protocol description, and messages packed and unpacked by
// libOpenIGTLink 1.11.
#include <bit>
#include <cmath>
#include <cstring>
#include <span>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <igtl_util.h>

#include "igtl_peer.hpp"
#include "palpa/transport/igtl/wire.hpp"

namespace {

using namespace palpa::transport::igtl;
using palpa::test::make_rf_image;
using palpa::test::random_rf;
using palpa::test::RfImageSpec;

std::uint64_t be64_at(const std::vector<std::uint8_t>& b, std::size_t at) {
  std::uint64_t v = 0;
  for (std::size_t k = 0; k < 8; ++k) {
    v = (v << 8) | b[at + k];
  }
  return v;
}
std::uint32_t be32_at(const std::vector<std::uint8_t>& b, std::size_t at) {
  return (std::uint32_t{b[at]} << 24) | (std::uint32_t{b[at + 1]} << 16) | (std::uint32_t{b[at + 2]} << 8) |
         b[at + 3];
}
std::uint16_t be16_at(const std::vector<std::uint8_t>& b, std::size_t at) {
  return static_cast<std::uint16_t>((b[at] << 8) | b[at + 1]);
}
std::vector<std::uint8_t> packed(igtl::MessageBase* m) {
  const auto* p = static_cast<const std::uint8_t*>(m->GetPackPointer());
  return {p, p + m->GetPackSize()};
}

TEST(IgtlWire, Crc64IsEcma182CheckValueAndTheLibrarys) {
  // CRC-64/ECMA-182 (poly 0x42F0E1EBA9EA3693, init 0, no reflection, no
  // xorout): the catalogue's check value of "123456789".
  const std::string check = "123456789";
  const std::span<const std::uint8_t> bytes(reinterpret_cast<const std::uint8_t*>(check.data()),
                                            check.size());
  EXPECT_EQ(crc64(bytes), 0x6C40DF5F0B497347ULL);
  // The library's C implementation on random data, whole and in two parts.
  auto data = random_rf(4099, 7);
  std::vector<std::uint8_t> raw(data.size() * 2);
  std::memcpy(raw.data(), data.data(), raw.size());
  const auto lib = ::crc64(raw.data(), raw.size(), 0ULL);
  EXPECT_EQ(crc64(raw), lib);
  EXPECT_EQ(crc64(std::span(raw).subspan(1000), crc64(std::span(raw).first(1000))), lib);
  // Every length around the 8-byte slices, and splits off the 8-byte grid.
  for (std::size_t n = 0; n < 40; ++n) {
    EXPECT_EQ(crc64(std::span(raw).first(n)), ::crc64(raw.data(), n, 0ULL)) << n;
  }
  EXPECT_EQ(crc64(std::span(raw).subspan(13), crc64(std::span(raw).first(13))), lib);
}

TEST(IgtlWire, TimestampIsSecondsAndFractionOfTwoToThe32) {
  EXPECT_EQ(to_timestamp(5.5), (std::uint64_t{5} << 32) | 0x80000000ULL);
  EXPECT_DOUBLE_EQ(from_timestamp((std::uint64_t{12} << 32) | 0x40000000ULL), 12.25);
  EXPECT_EQ(to_timestamp(-1.0), 0u);
}

TEST(IgtlWire, TransformBytesMatchTheProtocolByHand) {
  // A rotation of 90 deg about z and a translation (1, 2, 3) m as mm.
  const double m[16] = {0, -1, 0, 1000, 1, 0, 0, 2000, 0, 0, 1, 3000, 0, 0, 0, 1};
  std::vector<std::uint8_t> b(kTransformMessageSize);
  write_transform_message("ProbeToReference", (std::uint64_t{7} << 32) | 3u, m,
                          std::span<std::uint8_t, kTransformMessageSize>(b.data(), b.size()));
  ASSERT_EQ(b.size(), 58u + 48u);
  EXPECT_EQ(be16_at(b, 0), 1); // header version 1, big-endian
  const char type[12] = {'T', 'R', 'A', 'N', 'S', 'F', 'O', 'R', 'M', 0, 0, 0};
  EXPECT_EQ(std::memcmp(b.data() + 2, type, 12), 0); // NUL-padded to 12
  const char dev[20] = {'P', 'r', 'o', 'b', 'e', 'T', 'o', 'R', 'e', 'f',
                        'e', 'r', 'e', 'n', 'c', 'e', 0,   0,   0,   0};
  EXPECT_EQ(std::memcmp(b.data() + 14, dev, 20), 0);
  EXPECT_EQ(be64_at(b, 34), (std::uint64_t{7} << 32) | 3u);
  EXPECT_EQ(be64_at(b, 42), 48u);
  EXPECT_EQ(be64_at(b, 50), crc64(std::span(b).subspan(58)));
  // Body: R11 R21 R31 R12 R22 R32 R13 R23 R33 TX TY TZ, float32 big-endian.
  const float expect[12] = {0, 1, 0, -1, 0, 0, 0, 0, 1, 1000, 2000, 3000};
  for (std::size_t k = 0; k < 12; ++k) {
    EXPECT_EQ(be32_at(b, 58 + 4 * k), std::bit_cast<std::uint32_t>(expect[k])) << k;
  }
  // The library reads the same matrix, CRC checked.
  auto t = igtl::TransformMessage::New();
  auto h = igtl::MessageHeader::New();
  h->InitPack();
  std::memcpy(h->GetPackPointer(), b.data(), 58);
  h->Unpack();
  t->SetMessageHeader(h);
  t->AllocatePack();
  std::memcpy(t->GetPackBodyPointer(), b.data() + 58, 48);
  ASSERT_TRUE(t->Unpack(1) & igtl::MessageHeader::UNPACK_BODY);
  igtl::Matrix4x4 lm;
  t->GetMatrix(lm);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 4; ++c) {
      EXPECT_FLOAT_EQ(lm[r][c], static_cast<float>(m[4 * r + c])) << r << "," << c;
    }
  }
}

TEST(IgtlWire, ImageHeaderBytesMatchTheProtocolByHand) {
  ImageLayout l;
  l.scalar = static_cast<std::uint8_t>(ScalarType::uint8);
  l.size[0] = 3;
  l.size[1] = 2;
  l.size[2] = 1;
  for (int k = 0; k < 12; ++k) {
    l.matrix[k] = 0.5f * static_cast<float>(k + 1);
  }
  const std::vector<std::uint8_t> px = {1, 2, 3, 4, 5, 6};
  std::vector<std::uint8_t> b(image_message_size(l));
  ASSERT_TRUE(write_image_message("Bmode", 0, l, px, b));
  ASSERT_EQ(b.size(), 58u + 72u + 6u);
  EXPECT_EQ(std::memcmp(b.data() + 2, "IMAGE\0\0\0\0\0\0\0", 12), 0);
  EXPECT_EQ(std::memcmp(b.data() + 14, "Bmode\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0", 20), 0);
  EXPECT_EQ(be64_at(b, 42), 78u);
  const std::size_t o = 58;
  EXPECT_EQ(be16_at(b, o + 0), 1); // image header version
  EXPECT_EQ(b[o + 2], 1);          // components
  EXPECT_EQ(b[o + 3], 3);          // uint8
  EXPECT_EQ(b[o + 4], 2);          // little-endian pixels
  EXPECT_EQ(b[o + 5], 1);          // RAS
  EXPECT_EQ(be16_at(b, o + 6), 3);
  EXPECT_EQ(be16_at(b, o + 8), 2);
  EXPECT_EQ(be16_at(b, o + 10), 1);
  for (std::size_t k = 0; k < 12; ++k) {
    EXPECT_EQ(be32_at(b, o + 12 + 4 * k), std::bit_cast<std::uint32_t>(0.5f * static_cast<float>(k + 1)));
  }
  for (std::size_t k = 0; k < 3; ++k) {
    EXPECT_EQ(be16_at(b, o + 60 + 2 * k), 0);                           // sub-volume offset
    EXPECT_EQ(be16_at(b, o + 66 + 2 * k), k == 0 ? 3 : k == 1 ? 2 : 1); // sub-volume size
  }
  EXPECT_EQ(std::memcmp(b.data() + o + 72, px.data(), 6), 0); // i fastest
  EXPECT_EQ(be64_at(b, 50), crc64(std::span(b).subspan(58)));
}

TEST(IgtlWire, DecodesTheLibrarysRfImageInEitherByteOrder) {
  const int lines = 7, samples = 33;
  const auto data = random_rf(static_cast<std::size_t>(lines * samples), 11);
  for (const bool big : {false, true}) {
    RfImageSpec spec{lines, samples};
    spec.big_endian = big;
    spec.sec = 100;
    spec.frac = 0x80000000u;
    auto m = make_rf_image(spec, data);
    const auto bytes = packed(m);
    std::vector<std::int16_t> out(data.size(), 0);
    Header h;
    const WireResult r = decode_rf_message(bytes, RfShape{lines, samples}, h, out.data());
    ASSERT_TRUE(r.ok()) << describe(r);
    EXPECT_EQ(out, data) << "big-endian: " << big;
    EXPECT_EQ(h.device_name(), "Image");
    EXPECT_DOUBLE_EQ(from_timestamp(h.timestamp), 100.5);
  }
}

struct Case {
  const char* what;
  RfImageSpec spec;
  WireError error;
  const char* says; ///< part of describe()
};

TEST(IgtlWire, NamesWhatIsWrongWithALibraryImage) {
  const int lines = 6, samples = 40;
  const auto data = random_rf(static_cast<std::size_t>(lines * samples), 3);
  RfImageSpec narrow{lines - 1, samples};
  RfImageSpec shorter{lines, samples - 1};
  RfImageSpec u16{lines, samples};
  u16.scalar = igtl::ImageMessage::TYPE_UINT16;
  RfImageSpec f32{lines, samples};
  f32.scalar = igtl::ImageMessage::TYPE_FLOAT32;
  RfImageSpec rgb{lines, samples};
  rgb.scalar = igtl::ImageMessage::TYPE_UINT8;
  rgb.components = 3;
  const Case cases[] = {
      {"fewer lines", narrow, WireError::image_size, "expected 40 x 6 x 1"},
      {"fewer samples", shorter, WireError::image_size, "IMAGE of 39 x 6 x 1"},
      {"uint16", u16, WireError::image_scalar_type, "scalar type 5 (uint16), expected 4 (int16)"},
      {"float32", f32, WireError::image_scalar_type, "(float32)"},
      {"RGB", rgb, WireError::image_components, "3 components"},
  };
  for (const auto& c : cases) {
    auto m = make_rf_image(c.spec, data);
    std::vector<std::int16_t> out(data.size(), 0);
    Header h;
    const WireResult r = decode_rf_message(packed(m), RfShape{lines, samples}, h, out.data());
    EXPECT_EQ(r.error, c.error) << c.what << ": " << describe(r);
    EXPECT_NE(describe(r).find(c.says), std::string::npos) << c.what << ": " << describe(r);
    EXPECT_TRUE(std::all_of(out.begin(), out.end(), [](std::int16_t v) { return v == 0; })) << c.what;
  }
}

TEST(IgtlWire, NamesMalformedHeadersBodiesAndCrc) {
  const int lines = 4, samples = 16;
  const RfShape shape{lines, samples};
  const auto data = random_rf(static_cast<std::size_t>(lines * samples), 5);
  const auto good = packed(make_rf_image(RfImageSpec{lines, samples}, data));
  std::vector<std::int16_t> out(data.size());
  Header h;
  auto decode = [&](const std::vector<std::uint8_t>& b) {
    return decode_rf_message(b, shape, h, out.data());
  };
  ASSERT_TRUE(decode(good).ok());

  auto b = good;
  b[58 + 100] ^= 0x01; // one pixel bit
  auto r = decode(b);
  EXPECT_EQ(r.error, WireError::crc);
  EXPECT_NE(describe(r).find("CRC-64 mismatch"), std::string::npos);

  b = good;
  b[1] = 2; // header version 2 (OpenIGTLink v3 extended header)
  EXPECT_EQ(decode(b).error, WireError::header_version);

  b = good;
  b[2 + 6] = 'X'; // a character after the NUL padding of "IMAGE"
  EXPECT_EQ(decode(b).error, WireError::header_name);
  b = good;
  b[14] = 0x07; // a control character in the device name
  EXPECT_EQ(decode(b).error, WireError::header_name);

  b = std::vector<std::uint8_t>(good.begin(), good.end() - 1); // truncated body
  EXPECT_EQ(decode(b).error, WireError::truncated);
  b = std::vector<std::uint8_t>(good.begin(), good.begin() + 30); // truncated header
  EXPECT_EQ(decode(b).error, WireError::truncated);

  b = good;
  b[42 + 7] = static_cast<std::uint8_t>(b[42 + 7] + 1); // body size one more than the frame
  r = decode(b);
  EXPECT_EQ(r.error, WireError::image_data_size);
  EXPECT_NE(describe(r).find("expected 200"), std::string::npos) << describe(r);

  // A body shorter than the image header: body size 10, CRC of those bytes.
  b = std::vector<std::uint8_t>(good.begin(), good.begin() + 58 + 10);
  for (int k = 0; k < 8; ++k) {
    b[42 + k] = k == 7 ? 10 : 0;
  }
  const std::uint64_t c = crc64(std::span(b).subspan(58));
  for (int k = 0; k < 8; ++k) {
    b[50 + k] = static_cast<std::uint8_t>(c >> (56 - 8 * k));
  }
  EXPECT_EQ(decode(b).error, WireError::image_header);

  // A TRANSFORM where an IMAGE is needed.
  auto t = igtl::TransformMessage::New();
  t->Pack();
  EXPECT_EQ(decode(packed(t)).error, WireError::not_image);
  // A sub-volume: sub-volume offset j = 1 (bytes 58 + 62..63), CRC redone.
  b = good;
  b[58 + 63] = 1;
  const std::uint64_t c2 = crc64(std::span(b).subspan(58));
  for (int k = 0; k < 8; ++k) {
    b[50 + k] = static_cast<std::uint8_t>(c2 >> (56 - 8 * k));
  }
  EXPECT_EQ(decode(b).error, WireError::image_subvolume);
}

} // namespace
