#include "palpa/console/protocol.hpp"

#include <cmath>
#include <cstring>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

namespace palpa::console {

using nlohmann::json;

const char* to_string(CommandName c) noexcept {
  switch (c) {
  case CommandName::start_palpation: return "start_palpation";
  case CommandName::teleoperation: return "teleoperation";
  case CommandName::haptic_feedback: return "haptic_feedback";
  case CommandName::stop: return "stop";
  case CommandName::reset: return "reset";
  }
  return "unknown";
}

const char* to_string(Param p) noexcept {
  switch (p) {
  case Param::f0_N: return "f0_N";
  case Param::delta_f_N: return "delta_f_N";
  case Param::period_s: return "period_s";
  case Param::lambda_f_per_s: return "lambda_f_per_s";
  case Param::lambda_te_per_s: return "lambda_te_per_s";
  }
  return "unknown";
}

const char* to_string(ImageKind k) noexcept {
  switch (k) {
  case ImageKind::bmode_fan: return "bmode_fan";
  case ImageKind::strain_fan: return "strain_fan";
  case ImageKind::strain_map: return "strain_map";
  case ImageKind::modulus_map: return "modulus_map";
  }
  return "unknown";
}

namespace {

/// Reads the fields of one message, naming them in errors.
class Fields {
public:
  Fields(const json& j, std::optional<long> id, std::string type) : j_(j), id_(id), type_(std::move(type)) {}

  [[noreturn]] void fail(const std::string& field, const std::string& what) const {
    throw ProtocolError(fmt::format("'{}' message: field '{}' {}", type_, field, what), id_);
  }
  const json& need(const char* f) const {
    const auto it = j_.find(f);
    if (it == j_.end()) {
      fail(f, "is missing");
    }
    return *it;
  }
  [[nodiscard]] double number(const char* f, double lo, double hi) const {
    return number_of(need(f), f, lo, hi);
  }
  [[nodiscard]] double number_of(const json& v, const std::string& f, double lo, double hi) const {
    if (!v.is_number()) {
      fail(f, fmt::format("= {}: expected a number", v.dump()));
    }
    const double x = v.get<double>();
    if (!(std::isfinite(x) && x >= lo && x <= hi)) {
      fail(f, fmt::format("= {}: expected a number in [{}, {}]", v.dump(), lo, hi));
    }
    return x;
  }
  [[nodiscard]] bool boolean(const char* f) const {
    const json& v = need(f);
    if (!v.is_boolean()) {
      fail(f, fmt::format("= {}: expected true or false", v.dump()));
    }
    return v.get<bool>();
  }
  [[nodiscard]] std::array<double, 3> vec3(const char* f, double bound) const {
    const json& v = need(f);
    if (!v.is_array() || v.size() != 3) {
      fail(f, fmt::format("= {}: expected an array of 3 numbers", v.dump()));
    }
    std::array<double, 3> out{};
    for (std::size_t i = 0; i < 3; ++i) {
      out[i] = number_of(v[i], fmt::format("{}[{}]", f, i), -bound, bound);
    }
    return out;
  }
  /// Only these keys (and "type", "id") may appear.
  void only(std::initializer_list<const char*> keys) const {
    for (const auto& [k, v] : j_.items()) {
      bool known = k == "type" || k == "id";
      for (const char* a : keys) {
        known = known || k == a;
      }
      if (!known) {
        std::string list;
        for (const char* a : keys) {
          list += (list.empty() ? "" : ", ") + std::string(a);
        }
        fail(k, fmt::format("is not a field of this message (fields: {})", list.empty() ? "id" : list));
      }
    }
  }

private:
  const json& j_;
  std::optional<long> id_;
  std::string type_;
};

} // namespace

ClientMessage parse_client_message(std::string_view text, const ProtocolLimits& limits) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) { // parse_error, and out_of_range for a number beyond double (1e400)
    throw ProtocolError(fmt::format("not JSON ({}): expected one JSON object with a 'type'", e.what()),
                        std::nullopt);
  }
  if (!j.is_object()) {
    throw ProtocolError("expected a JSON object with a 'type', got " + std::string(j.type_name()),
                        std::nullopt);
  }
  std::optional<long> id;
  if (const auto it = j.find("id"); it != j.end()) {
    if (!it->is_number_integer()) {
      throw ProtocolError(fmt::format("field 'id' = {}: expected an integer", it->dump()), std::nullopt);
    }
    id = it->get<long>();
  }
  const auto t = j.find("type");
  if (t == j.end() || !t->is_string()) {
    throw ProtocolError("field 'type' is missing or not a string", id);
  }
  const std::string type = t->get<std::string>();
  const Fields f(j, id, type);
  ClientMessage m;
  m.id = id;
  const auto need_id = [&] {
    if (!id) {
      f.fail("id", "is missing: commands carry an integer id");
    }
  };
  if (type == "take_control" || type == "release_control") {
    m.type =
        type == "take_control" ? ClientMessage::Type::take_control : ClientMessage::Type::release_control;
    f.only({});
  } else if (type == "command") {
    need_id();
    f.only({"name"});
    m.type = ClientMessage::Type::command;
    const json& n = f.need("name");
    const std::string name = n.is_string() ? n.get<std::string>() : n.dump();
    bool known = false;
    for (const auto c : {CommandName::start_palpation, CommandName::teleoperation,
                         CommandName::haptic_feedback, CommandName::stop, CommandName::reset}) {
      if (n.is_string() && name == to_string(c)) {
        m.command = c;
        known = true;
      }
    }
    if (!known) {
      f.fail("name", fmt::format("= {}: expected one of start_palpation, teleoperation, haptic_feedback, "
                                 "stop, reset",
                                 n.dump()));
    }
  } else if (type == "set_params") {
    need_id();
    f.only({"params"});
    m.type = ClientMessage::Type::set_params;
    const json& p = f.need("params");
    if (!p.is_object() || p.empty()) {
      f.fail("params", "must be an object with at least one of f0_N, delta_f_N, period_s, lambda_f_per_s, "
                       "lambda_te_per_s");
    }
    for (const auto& [k, v] : p.items()) {
      bool known = false;
      for (std::size_t i = 0; i < kParamCount; ++i) {
        if (k == to_string(static_cast<Param>(i))) {
          m.params[i] = f.number_of(v, "params." + k, limits.params[i].lo, limits.params[i].hi);
          known = true;
        }
      }
      if (!known) {
        f.fail("params." + k,
               "is not a parameter (f0_N, delta_f_N, period_s, lambda_f_per_s, lambda_te_per_s)");
      }
    }
  } else if (type == "handler") {
    f.only({"deadman", "translation_m", "rotation_rad"});
    m.type = ClientMessage::Type::handler;
    m.handler.deadman = f.boolean("deadman");
    m.handler.translation_m = f.vec3("translation_m", limits.handler_translation_m);
    m.handler.rotation_rad = f.vec3("rotation_rad", limits.handler_rotation_rad);
    const auto& r = m.handler.rotation_rad;
    const double norm = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    if (norm > limits.handler_rotation_rad) {
      f.fail("rotation_rad",
             fmt::format("has norm {}: expected at most {} rad", norm, limits.handler_rotation_rad));
    }
  } else if (type == "roi") {
    need_id();
    f.only({"u", "v"});
    m.type = ClientMessage::Type::roi;
    m.u = f.number("u", 0.0, limits.lines - 1.0);
    m.v = f.number("v", 0.0, limits.samples - 1.0);
  } else if (type == "recording") {
    need_id();
    f.only({"on"});
    m.type = ClientMessage::Type::recording;
    m.on = f.boolean("on");
  } else if (type == "image_ack") {
    f.only({"kind"});
    m.type = ClientMessage::Type::image_ack;
    const json& k = f.need("kind");
    bool known = false;
    for (std::size_t i = 0; i < kImageKinds; ++i) {
      if (k.is_string() && k.get<std::string>() == to_string(static_cast<ImageKind>(i))) {
        m.image = static_cast<ImageKind>(i);
        known = true;
      }
    }
    if (!known) {
      f.fail("kind",
             fmt::format("= {}: expected one of bmode_fan, strain_fan, strain_map, modulus_map", k.dump()));
    }
  } else {
    throw ProtocolError(
        fmt::format("unknown message type '{}': expected take_control, release_control, command, "
                    "set_params, handler, roi, recording or image_ack",
                    type),
        id);
  }
  return m;
}

std::string encode_ack(long id) {
  return json{{"type", "ack"}, {"id", id}}.dump();
}

std::string encode_error(std::optional<long> id, std::string_view message) {
  json j{{"type", "error"}, {"message", std::string(message)}};
  j["id"] = id ? json(*id) : json(nullptr);
  return j.dump();
}

std::string encode_refused(std::optional<long> id, std::string_view reason) {
  json j{{"type", "refused"}, {"reason", std::string(reason)}};
  j["id"] = id ? json(*id) : json(nullptr);
  return j.dump();
}

std::string encode_control(std::optional<int> controller_id, int viewers) {
  json j{{"type", "control"}, {"viewers", viewers}};
  j["controller_id"] = controller_id ? json(*controller_id) : json(nullptr);
  return j.dump();
}

std::string encode_image(std::string_view header_json, const std::uint8_t* pixels, std::size_t count) {
  std::string out;
  out.resize(4 + header_json.size() + count);
  const auto n = static_cast<std::uint32_t>(header_json.size());
  for (int i = 0; i < 4; ++i) {
    out[static_cast<std::size_t>(i)] = static_cast<char>((n >> (8 * i)) & 0xffU);
  }
  std::memcpy(out.data() + 4, header_json.data(), header_json.size());
  if (count > 0) {
    std::memcpy(out.data() + 4 + header_json.size(), pixels, count);
  }
  return out;
}

DecodedImage decode_image(std::string_view message) {
  if (message.size() < 4) {
    throw ProtocolError("image message shorter than its 4-byte header length", std::nullopt);
  }
  std::uint32_t n = 0;
  for (int i = 0; i < 4; ++i) {
    n |= static_cast<std::uint32_t>(static_cast<unsigned char>(message[static_cast<std::size_t>(i)]))
         << (8 * i);
  }
  if (n > message.size() - 4) {
    throw ProtocolError(
        fmt::format("image header length {} exceeds the message ({} bytes)", n, message.size()),
        std::nullopt);
  }
  DecodedImage d;
  d.header_json = std::string(message.substr(4, n));
  const auto* p = reinterpret_cast<const std::uint8_t*>(message.data()) + 4 + n;
  d.pixels.assign(p, p + (message.size() - 4 - n));
  return d;
}

std::uint8_t encode_strain(float strain, float lo, float hi) noexcept {
  if (!std::isfinite(strain) || !(hi > lo)) {
    return 255;
  }
  const float x = (strain - lo) / (hi - lo);
  const float c = x < 0.0f ? 0.0f : (x > 1.0f ? 1.0f : x);
  return static_cast<std::uint8_t>(std::lround(c * 254.0f));
}

std::uint8_t encode_modulus(float modulus_pa, float min_kPa, float max_kPa) noexcept {
  if (!std::isfinite(modulus_pa) || !(modulus_pa > 0.0f) || !(min_kPa > 0.0f) || !(max_kPa > min_kPa)) {
    return 255;
  }
  const double x = std::log(1e-3 * modulus_pa / min_kPa) / std::log(static_cast<double>(max_kPa) / min_kPa);
  const double c = x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x);
  return static_cast<std::uint8_t>(std::lround(c * 254.0));
}

} // namespace palpa::console
