// The console protocol (web/PROTOCOL.md): every client message type parsed,
// every class of bad message refused with a message naming the field and
// what is expected; image framing and strain encoding.
#include <cmath>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "palpa/console/protocol.hpp"

using namespace palpa::console;

namespace {
const ProtocolLimits kLimits{};

std::string error_of(const std::string& text) {
  try {
    (void)parse_client_message(text, kLimits);
  } catch (const ProtocolError& e) {
    return e.what();
  }
  return "(accepted)";
}
} // namespace

TEST(ConsoleProtocol, ParsesEveryMessageType) {
  auto m = parse_client_message(R"({"type":"take_control"})", kLimits);
  EXPECT_EQ(m.type, ClientMessage::Type::take_control);
  EXPECT_FALSE(m.id.has_value());
  m = parse_client_message(R"({"type":"command","id":7,"name":"haptic_feedback"})", kLimits);
  EXPECT_EQ(m.type, ClientMessage::Type::command);
  EXPECT_EQ(m.command, CommandName::haptic_feedback);
  EXPECT_EQ(*m.id, 7);
  m = parse_client_message(R"({"type":"set_params","id":8,"params":{"f0_N":4.5,"lambda_te_per_s":6}})",
                           kLimits);
  EXPECT_EQ(m.type, ClientMessage::Type::set_params);
  EXPECT_DOUBLE_EQ(*m.params[static_cast<std::size_t>(Param::f0_N)], 4.5);
  EXPECT_DOUBLE_EQ(*m.params[static_cast<std::size_t>(Param::lambda_te_per_s)], 6.0);
  EXPECT_FALSE(m.params[static_cast<std::size_t>(Param::period_s)].has_value());
  m = parse_client_message(
      R"({"type":"handler","deadman":true,"translation_m":[0.01,-0.02,0],"rotation_rad":[0,0,0.3]})",
      kLimits);
  EXPECT_EQ(m.type, ClientMessage::Type::handler);
  EXPECT_TRUE(m.handler.deadman);
  EXPECT_DOUBLE_EQ(m.handler.translation_m[1], -0.02);
  EXPECT_DOUBLE_EQ(m.handler.rotation_rad[2], 0.3);
  m = parse_client_message(R"({"type":"roi","id":9,"u":63.5,"v":1700})", kLimits);
  EXPECT_DOUBLE_EQ(m.u, 63.5);
  EXPECT_DOUBLE_EQ(m.v, 1700.0);
  m = parse_client_message(R"({"type":"recording","id":10,"on":false})", kLimits);
  EXPECT_FALSE(m.on);
  EXPECT_EQ(parse_client_message(R"({"type":"release_control","id":2})", kLimits).type,
            ClientMessage::Type::release_control);
  for (const ImageKind k :
       {ImageKind::bmode_fan, ImageKind::strain_fan, ImageKind::strain_map, ImageKind::modulus_map}) {
    m = parse_client_message(std::string(R"({"type":"image_ack","kind":")") + to_string(k) + "\"}", kLimits);
    EXPECT_EQ(m.type, ClientMessage::Type::image_ack);
    EXPECT_EQ(m.image, k);
  }
}

TEST(ConsoleProtocol, BadMessagesAreNamedAndCarryTheirId) {
  struct Case {
    const char* text;
    const char* expect;
  };
  for (const Case& c : {
           Case{"{not json", "not JSON"},
           Case{R"({"type":"roi","id":1,"u":1e400,"v":0})", "not JSON"}, // found by fuzz_console_message
           Case{"[1,2]", "expected a JSON object"},
           Case{R"({"id":1})", "'type' is missing"},
           Case{R"({"type":"dance","id":1})", "unknown message type 'dance'"},
           Case{R"({"type":"command","name":"stop"})", "'id' is missing"},
           Case{R"({"type":"command","id":"x","name":"stop"})", "'id' = \"x\": expected an integer"},
           Case{R"({"type":"command","id":1,"name":"fly"})", "expected one of start_palpation"},
           Case{R"({"type":"command","id":1,"name":"stop","force":3})", "'force' is not a field"},
           Case{R"({"type":"set_params","id":1,"params":{"f0_N":50}})", "expected a number in [1, 10]"},
           Case{R"({"type":"set_params","id":1,"params":{"f0_N":"5"}})", "expected a number"},
           Case{R"({"type":"set_params","id":1,"params":{"gain":5}})", "'params.gain' is not a parameter"},
           Case{R"({"type":"set_params","id":1,"params":{}})", "at least one of"},
           Case{R"({"type":"handler","deadman":1,"translation_m":[0,0,0],"rotation_rad":[0,0,0]})",
                "expected true or false"},
           Case{R"({"type":"handler","deadman":true,"translation_m":[0,0],"rotation_rad":[0,0,0]})",
                "array of 3 numbers"},
           Case{R"({"type":"handler","deadman":true,"translation_m":[0.2,0,0],"rotation_rad":[0,0,0]})",
                "'translation_m[0]'"},
           Case{R"({"type":"handler","deadman":true,"translation_m":[0,0,0],"rotation_rad":[0.4,0.4,0]})",
                "has norm"},
           Case{R"({"type":"roi","id":1,"u":200,"v":10})", "'u' = 200"},
           Case{R"({"type":"roi","id":1,"u":10})", "'v' is missing"},
           Case{R"({"type":"recording","id":1,"on":"yes"})", "expected true or false"},
           Case{R"({"type":"image_ack","kind":"thumbnail"})",
                "'kind' = \"thumbnail\": expected one of bmode_fan"},
           Case{R"({"type":"image_ack","kind":3})", "'kind' = 3: expected one of"},
           Case{R"({"type":"image_ack"})", "'kind' is missing"},
           Case{R"({"type":"image_ack","kind":"bmode_fan","all":true})", "'all' is not a field"},
       }) {
    const std::string e = error_of(c.text);
    EXPECT_NE(e.find(c.expect), std::string::npos) << c.text << " -> " << e;
  }
  try {
    (void)parse_client_message(R"({"type":"set_params","id":42,"params":{"period_s":0.01}})", kLimits);
    FAIL() << "accepted";
  } catch (const ProtocolError& e) {
    ASSERT_TRUE(e.id().has_value());
    EXPECT_EQ(*e.id(), 42);
  }
}

TEST(ConsoleProtocol, RepliesAreJsonWithTheirId) {
  const auto a = nlohmann::json::parse(encode_ack(5));
  EXPECT_EQ(a["type"], "ack");
  EXPECT_EQ(a["id"], 5);
  const auto e = nlohmann::json::parse(encode_error(std::nullopt, "bad \"thing\""));
  EXPECT_EQ(e["type"], "error");
  EXPECT_TRUE(e["id"].is_null());
  EXPECT_EQ(e["message"], "bad \"thing\"");
  const auto c = nlohmann::json::parse(encode_control(3, 2));
  EXPECT_EQ(c["controller_id"], 3);
  EXPECT_EQ(c["viewers"], 2);
}

TEST(ConsoleProtocol, ImageFramingRoundTripsAndRejectsTruncation) {
  const std::uint8_t px[5] = {0, 1, 254, 255, 7};
  const std::string msg = encode_image(R"({"kind":"bmode_fan"})", px, 5);
  ASSERT_EQ(msg.size(), 4u + 20u + 5u);
  EXPECT_EQ(static_cast<unsigned char>(msg[0]), 20u); // little-endian length
  EXPECT_EQ(msg[1], 0);
  const DecodedImage d = decode_image(msg);
  EXPECT_EQ(d.header_json, R"({"kind":"bmode_fan"})");
  ASSERT_EQ(d.pixels.size(), 5u);
  EXPECT_EQ(d.pixels[2], 254);
  EXPECT_THROW((void)decode_image(msg.substr(0, 3)), ProtocolError);
  EXPECT_THROW((void)decode_image(msg.substr(0, 10)), ProtocolError);
}

TEST(ConsoleProtocol, StrainBytesMapTheRangeLinearlyAndMarkInvalid) {
  EXPECT_EQ(encode_strain(-0.04f, -0.04f, 0.04f), 0);
  EXPECT_EQ(encode_strain(0.04f, -0.04f, 0.04f), 254);
  EXPECT_EQ(encode_strain(0.0f, -0.04f, 0.04f), 127);
  EXPECT_EQ(encode_strain(1.0f, -0.04f, 0.04f), 254); // clamped
  EXPECT_EQ(encode_strain(-1.0f, -0.04f, 0.04f), 0);
  EXPECT_EQ(encode_strain(std::nanf(""), -0.04f, 0.04f), 255);
  // Decoding as PROTOCOL.md says recovers the strain within half a step.
  for (float s = -0.04f; s <= 0.04f; s += 0.0013f) {
    const int b = encode_strain(s, -0.04f, 0.04f);
    const float back = -0.04f + static_cast<float>(b) / 254.0f * 0.08f;
    EXPECT_LE(std::abs(back - s), 0.5f * 0.08f / 254.0f + 1e-7f) << s;
  }
}

// modulus_map bytes (PROTOCOL.md): the modulus in Pa on a log scale of kPa.
// Closed forms: b = round(254 log10(E/1 kPa) / 3) for 1-1000 kPa, so 40 kPa
// is byte 136 (the web console's modulusKPaToByte gives the same), the
// geometric mean 31.6 kPa the middle byte 127 (a linear scale would put
// 500 kPa there).
TEST(ConsoleProtocol, ModulusBytesAreALogScaleOfKiloPascalAndMarkNoEstimate) {
  EXPECT_EQ(encode_modulus(1e3f, 1.0f, 1000.0f), 0);
  EXPECT_EQ(encode_modulus(1e6f, 1.0f, 1000.0f), 254);
  EXPECT_EQ(encode_modulus(40e3f, 1.0f, 1000.0f), 136);
  EXPECT_EQ(encode_modulus(31.6228e3f, 1.0f, 1000.0f), 127);
  EXPECT_EQ(encode_modulus(500e3f, 1.0f, 1000.0f), 229); // round(254 · 2.699 / 3)
  EXPECT_EQ(encode_modulus(200.0f, 1.0f, 1000.0f), 0);   // below the range: clamped
  EXPECT_EQ(encode_modulus(5e9f, 1.0f, 1000.0f), 254);   // above: clamped, never 255
  EXPECT_EQ(encode_modulus(std::nanf(""), 1.0f, 1000.0f), 255);
  EXPECT_EQ(encode_modulus(0.0f, 1.0f, 1000.0f), 255);
  EXPECT_EQ(encode_modulus(-40e3f, 1.0f, 1000.0f), 255);
  EXPECT_EQ(encode_modulus(40e3f, 1000.0f, 1.0f), 255); // empty range
  EXPECT_EQ(encode_modulus(40e3f, 0.0f, 1000.0f), 255);
  // Decoding as PROTOCOL.md says recovers E within half a step's ratio.
  const double step = std::pow(1000.0, 1.0 / 254.0);
  for (double e_kpa = 1.0; e_kpa <= 1000.0; e_kpa *= 1.07) {
    const int b = encode_modulus(static_cast<float>(1e3 * e_kpa), 1.0f, 1000.0f);
    const double back = std::pow(1000.0, b / 254.0);
    EXPECT_LE(std::abs(std::log(back / e_kpa)), 0.5 * std::log(step) + 1e-6) << e_kpa;
  }
}
