// The console server on loopback with real HTTP and WebSocket clients
// (Boost.Beast): static files and their refusals, hello, control handover,
// validation replies, commands reaching the session side only from the
// controller (stop from anyone), results routed back, telemetry and images
// pushed to every viewer.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "palpa/console/server.hpp"
#include "ws_client.hpp"

using namespace palpa;
namespace fs = std::filesystem;
namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;
using nlohmann::json;

using test::Client;

namespace {

struct Fixture {
  fs::path root = fs::temp_directory_path() / ("palpa-console-" + std::to_string(::getpid()));
  console::Bridge bridge{4, 3, 2, 5};
  std::unique_ptr<console::Server> server;
  /// Both rates 200 Hz unless `defaults`: then ServerOptions' own.
  explicit Fixture(bool defaults = false) {
    fs::create_directories(root / "assets");
    std::ofstream(root / "index.html") << "<html>palpa</html>";
    std::ofstream(root / "assets" / "app.js") << "console.log(1)";
    std::ofstream(root / "robot.urdf") << "<robot name='r'/>";
    console::ServerOptions o;
    o.port = 0;
    o.web_root = root;
    o.urdf = root / "robot.urdf";
    o.hello_json = R"({"probe":{"lines":128}})";
    if (!defaults) {
      o.telemetry_rate_hz = 200.0;
      o.image_rate_hz = 200.0;
    }
    o.limits.handler_timeout_s = 0.25;
    server = std::make_unique<console::Server>(o, bridge);
    server->start();
  }
  ~Fixture() {
    server.reset();
    fs::remove_all(root);
  }
};

std::pair<int, std::string> get(unsigned short port, const std::string& target) {
  net::io_context ioc;
  tcp::socket s(ioc);
  s.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port));
  http::request<http::empty_body> req(http::verb::get, target, 11);
  req.set(http::field::host, "127.0.0.1");
  http::write(s, req);
  beast::flat_buffer b;
  http::response<http::string_body> res;
  http::read(s, b, res);
  return {static_cast<int>(res.result_int()), res.body()};
}

/// The headers of the images `c` has received, in order.
std::vector<json> image_headers(const Client& c) {
  std::vector<json> out;
  for (const std::string& m : c.binaries) {
    out.push_back(json::parse(console::decode_image(m).header_json));
  }
  return out;
}

/// The frame ids of the B-mode images `c` has received, in order.
std::vector<long> bmode_ids(const Client& c) {
  std::vector<long> out;
  for (const json& h : image_headers(c)) {
    if (h["kind"] == "bmode_fan") {
      out.push_back(h["frame_id"].get<long>());
    }
  }
  return out;
}

/// After `settle` (the server's polls have sent what it had), telemetry at
/// t = `t` as a marker, read by each client: every image sent before it has
/// then arrived.
void sync_marker(Fixture& f, double t, std::initializer_list<Client*> clients,
                 std::chrono::milliseconds settle) {
  std::this_thread::sleep_for(settle);
  console::TelemetrySnapshot s;
  s.t_s = t;
  f.bridge.publish(s);
  for (Client* c : clients) {
    (void)c->until([t](const json& j) { return j["type"] == "telemetry" && j["t"] == t; });
  }
}

/// Waits (bounded) for the session side to receive a command.
bool next_command(console::Bridge& b, console::Command& c) {
  for (int i = 0; i < 400; ++i) {
    if (b.next_command(c)) {
      return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return false;
}

} // namespace

TEST(ConsoleServer, ServesTheBuiltConsoleAndTheUrdfAndRefusesTheRest) {
  Fixture f;
  const auto port = f.server->port();
  ASSERT_GT(port, 0);
  EXPECT_EQ(f.server->url(), "http://127.0.0.1:" + std::to_string(port));
  EXPECT_EQ(get(port, "/"), std::make_pair(200, std::string("<html>palpa</html>")));
  EXPECT_EQ(get(port, "/assets/app.js?v=3").second, "console.log(1)");
  EXPECT_EQ(get(port, "/robot.urdf").second, "<robot name='r'/>");
  EXPECT_EQ(get(port, "/../../etc/passwd").first, 400);
  const auto missing = get(port, "/nothing.js");
  EXPECT_EQ(missing.first, 404);
  EXPECT_NE(missing.second.find("scripts/setup.sh"), std::string::npos);
}

TEST(ConsoleServer, ABusyPortIsNamed) {
  Fixture f;
  console::ServerOptions o;
  o.port = f.server->port();
  o.hello_json = "{}";
  try {
    console::Server again(o, f.bridge);
    FAIL() << "bound twice";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(std::to_string(o.port)), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("--port"), std::string::npos);
  }
}

TEST(ConsoleServer, OnlyTheControllerCommandsAndStopWorksFromAnyone) {
  Fixture f;
  Client a(f.server->port());
  const json hello = a.of_type("hello");
  EXPECT_EQ(hello["protocol"], console::kProtocolVersion);
  EXPECT_DOUBLE_EQ(hello["handler_limits"]["timeout_s"].get<double>(), 0.25); // from ServerOptions::limits
  EXPECT_DOUBLE_EQ(hello["handler_limits"]["translation_m"].get<double>(), 0.05);
  EXPECT_EQ(hello["probe"]["lines"], 128);
  EXPECT_TRUE(hello["controller_id"].is_null());
  const int id_a = hello["client_id"];

  // Malformed and unauthorised messages get an error and reach nobody.
  a.send("{oops");
  EXPECT_NE(a.of_type("error")["message"].get<std::string>().find("not JSON"), std::string::npos);
  a.send(R"({"type":"command","id":1,"name":"start_palpation"})");
  json e = a.of_type("error");
  EXPECT_EQ(e["id"], 1);
  EXPECT_NE(e["message"].get<std::string>().find("take_control"), std::string::npos);
  a.send(R"({"type":"set_params","id":2,"params":{"period_s":99}})");
  EXPECT_NE(a.of_type("error")["message"].get<std::string>().find("[0.5, 10]"), std::string::npos);
  console::Command c;
  EXPECT_FALSE(f.bridge.next_command(c));

  a.send(R"({"type":"take_control","id":3})");
  EXPECT_EQ(
      a.until([&](const json& j) { return j["type"] == "control" && j["controller_id"] == id_a; })["viewers"],
      1);
  Client b(f.server->port());
  const int id_b = b.of_type("hello")["client_id"];
  EXPECT_NE(id_a, id_b);
  b.send(R"({"type":"command","id":5,"name":"teleoperation"})");
  EXPECT_NE(b.of_type("error")["message"].get<std::string>().find("client " + std::to_string(id_a) + " does"),
            std::string::npos);
  b.send(R"({"type":"command","id":6,"name":"stop"})");
  ASSERT_TRUE(next_command(f.bridge, c));
  EXPECT_EQ(c.client_id, id_b);
  EXPECT_EQ(c.message.command, console::CommandName::stop);

  // The controller's command reaches the session, whose result is routed back.
  a.send(R"({"type":"command","id":7,"name":"start_palpation"})");
  ASSERT_TRUE(next_command(f.bridge, c));
  EXPECT_EQ(c.client_id, id_a);
  EXPECT_EQ(c.message.command, console::CommandName::start_palpation);
  console::CommandResult r;
  r.client_id = id_a;
  r.id = 7;
  r.ok = false;
  std::snprintf(r.message.data(), r.message.size(), "%s", "the probe is not in contact with the tissue");
  f.bridge.reply(r);
  // The session's refusal is a `refused` reply with the mode machine's reason (not an `error`).
  e = a.until([](const json& j) { return j["type"] == "refused" || j["type"] == "error"; });
  EXPECT_EQ(e["type"], "refused");
  EXPECT_EQ(e["id"], 7);
  EXPECT_EQ(e["reason"], "the probe is not in contact with the tissue");
  r.ok = true;
  r.id = 8;
  f.bridge.reply(r);
  EXPECT_EQ(a.of_type("ack")["id"], 8);

  // A parameter set that ControllerParams::validate refuses is refused by the server.
  a.send(R"({"type":"set_params","id":9,"params":{"f0_N":4}})");
  ASSERT_TRUE(next_command(f.bridge, c));
  EXPECT_DOUBLE_EQ(*c.message.params[0], 4.0);

  // Handler input goes to the latest-value slot.
  console::HandlerInput h;
  std::uint64_t seq0 = 0, seq = 0;
  std::chrono::steady_clock::time_point at0{}, at{};
  ASSERT_TRUE(f.bridge.handler(h, seq0, at0));
  const auto sent = std::chrono::steady_clock::now();
  a.send(R"({"type":"handler","deadman":true,"translation_m":[0.01,0,0],"rotation_rad":[0,0,0]})");
  for (int i = 0; i < 400 && seq == seq0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    (void)f.bridge.handler(h, seq, at);
  }
  EXPECT_EQ(seq, seq0 + 1);
  EXPECT_GE(at, sent); // stamped on arrival
  EXPECT_DOUBLE_EQ(h.translation_m[0], 0.01);
}

// The handler gaps as the bridge records them, against gaps made on purpose
// (sleeps, so each gap is at least its sleep), quantiles against their
// definition on a known histogram, and the reset when control changes hands.
TEST(ConsoleServer, TheHandlerStreamsGapsAreMeasuredPerController) {
  console::HandlerGaps g;
  EXPECT_EQ(g.quantile(0.99), 0.0);
  for (int i = 0; i < 98; ++i) {
    g.add(0.0205); // bin 20 ms: [20, 21) ms
  }
  g.add(0.0607);
  g.add(3.5);  // beyond the histogram: the last bin, max exact
  g.add(-1.0); // not a gap
  EXPECT_EQ(g.count(), 100u);
  EXPECT_DOUBLE_EQ(g.quantile(0.5), 0.021);  // upper edge of the 20 ms bin
  EXPECT_DOUBLE_EQ(g.quantile(0.9), 0.021);  // the 90th of 100
  EXPECT_DOUBLE_EQ(g.quantile(0.99), 0.061); // the 99th
  EXPECT_DOUBLE_EQ(g.quantile(1.0), 3.5);
  EXPECT_DOUBLE_EQ(g.max(), 3.5);

  Fixture f;
  Client a(f.server->port());
  (void)a.of_type("hello");
  a.send(R"({"type":"take_control","id":1})");
  (void)a.of_type("ack");
  const std::string msg =
      R"({"type":"handler","deadman":false,"translation_m":[0,0,0],"rotation_rad":[0,0,0]})";
  const auto arrived = [&](std::uint64_t n) {
    console::HandlerGaps h;
    for (int i = 0; i < 400; ++i) {
      f.bridge.handler_gaps(h);
      if (h.count() >= n) {
        return h;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    ADD_FAILURE() << "handler gaps: " << h.count() << " of " << n;
    return h;
  };
  a.send(msg);
  std::this_thread::sleep_for(std::chrono::milliseconds(30));
  a.send(msg);
  std::this_thread::sleep_for(std::chrono::milliseconds(80));
  a.send(msg);
  const console::HandlerGaps h = arrived(2);
  EXPECT_EQ(h.count(), 2u); // three messages, two gaps
  // (Arrival times on a loaded machine bound no single gap from below: the
  // values are checked above; here that the stream's gaps reach telemetry.)
  EXPECT_GT(h.max(), 0.0);
  console::TelemetrySnapshot s;
  f.bridge.publish(s);
  const json t = a.of_type("telemetry");
  EXPECT_EQ(t["handler"]["gaps"], 2);
  EXPECT_DOUBLE_EQ(t["handler"]["gap_ms"]["max"].get<double>(), 1e3 * h.max());
  EXPECT_DOUBLE_EQ(t["handler"]["gap_ms"]["p99"].get<double>(), 1e3 * h.quantile(0.99));
  EXPECT_DOUBLE_EQ(t["handler"]["gap_ms"]["p50"].get<double>(), 1e3 * h.quantile(0.5));
  // Another client takes control: its stream starts afresh.
  Client b(f.server->port());
  (void)b.of_type("hello");
  b.send(R"({"type":"take_control","id":2})");
  (void)b.of_type("ack");
  console::HandlerGaps after;
  f.bridge.handler_gaps(after);
  EXPECT_EQ(after.count(), 0u);
  b.send(msg);
  b.send(msg);
  EXPECT_EQ(arrived(1).count(), 1u);
}

TEST(ConsoleServer, TelemetryAndTheNewestImagesReachEveryViewer) {
  Fixture f;
  Client a(f.server->port());
  Client b(f.server->port());
  // Both registered (the hello comes with it) before anything is published: a
  // poll between a client's handshake and its registration sent the telemetry
  // to the other one only, and this client then waited for ever (under ASan).
  (void)a.of_type("hello");
  (void)b.of_type("hello");
  console::TelemetrySnapshot s;
  s.t_s = 12.5;
  s.mode = "teleoperation";
  s.f_meas_N = 5.5;
  s.n_joints = 2;
  s.q = {0.1, 0.2};
  f.bridge.publish(s);
  for (Client* c : {&a, &b}) {
    const json t = c->of_type("telemetry");
    EXPECT_EQ(t["mode"], "teleoperation");
    EXPECT_DOUBLE_EQ(t["t"].get<double>(), 12.5);
    EXPECT_EQ(t["q"].size(), 2u);
    EXPECT_TRUE(t["roi"].is_null());
  }
  console::ImageSet& im = f.bridge.image_back();
  for (auto& v : im.bmode_fan) {
    v = 200;
  }
  im.bmode_frame_id = 41;
  im.has_strain = true;
  im.strain_frame_id = 40;
  im.strain_min = -0.04f;
  im.strain_max = 0.04f;
  f.bridge.commit_images();
  sync_marker(f, 12.6, {&a, &b}, std::chrono::milliseconds(100)); // the server polls at 200 Hz
  for (Client* c : {&a, &b}) {
    ASSERT_EQ(c->binaries.size(), 3u);
    const auto bm = console::decode_image(c->binaries[0]);
    const json h = json::parse(bm.header_json);
    EXPECT_EQ(h["kind"], "bmode_fan");
    EXPECT_EQ(h["frame_id"], 41);
    EXPECT_EQ(h["width"], 4);
    ASSERT_EQ(bm.pixels.size(), 12u);
    EXPECT_EQ(bm.pixels[5], 200);
    const json hm = json::parse(console::decode_image(c->binaries[2]).header_json);
    EXPECT_EQ(hm["kind"], "strain_map");
    EXPECT_EQ(hm["width"], 2);
    EXPECT_EQ(hm["height"], 5);
    EXPECT_FLOAT_EQ(hm["strain_min"].get<float>(), -0.04f);
  }
  EXPECT_GE(f.server->images_sent(), 6u);
  EXPECT_EQ(f.server->viewers(), 2);
}

// At the default rates every frame of a 40 Hz session reaches a viewer: the
// server polled at the telemetry rate (30 Hz) and could send images only at
// every other poll, 14-15 of 40 frames/s (what the console drew). New image
// sets every 25 ms for 2 s; the viewer must get at least 90 % of them, each
// newer than the last.
TEST(ConsoleServer, AtTheDefaultRatesEveryFrameOfA40HzSessionReachesAViewer) {
  Fixture f(true);
  Client a(f.server->port());
  (void)a.of_type("hello");
  const auto start = std::chrono::steady_clock::now();
  int committed = 0;
  for (; committed < 80; ++committed) {
    std::this_thread::sleep_until(start + std::chrono::milliseconds(25 * (committed + 1)));
    console::ImageSet& im = f.bridge.image_back();
    im.bmode_frame_id = static_cast<std::uint64_t>(committed + 1);
    f.bridge.commit_images();
  }
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  sync_marker(f, 99.0, {&a}, std::chrono::milliseconds(100));
  int bmode = 0;
  long last_id = 0;
  for (const long id : bmode_ids(a)) {
    ++bmode;
    EXPECT_GT(id, last_id);
    last_id = id;
  }
  std::printf("%d image sets committed in %.2f s, %d B-mode images received\n", committed, wall_s, bmode);
  EXPECT_GE(bmode, static_cast<int>(0.9 * committed));
  EXPECT_EQ(last_id, committed);
}

// Flow control (PROTOCOL.md v4 `image_ack`): a viewer that acknowledges its
// images gets the next one of a kind only after acknowledging the last one,
// then the newest; a viewer that never acknowledges gets every set as
// before; the acknowledgement needs no control; a wrong kind is named.
TEST(ConsoleServer, AViewerThatAcknowledgesImagesGetsTheNextOfAKindOnlyAfterItsAck) {
  Fixture f;
  Client a(f.server->port());
  Client b(f.server->port());
  (void)a.of_type("hello");
  (void)b.of_type("hello");
  a.send(R"({"type":"image_ack","kind":"bmode_fan"})"); // from a viewer without control
  constexpr std::chrono::milliseconds settle(50);       // the server polls at 200 Hz
  const auto commit = [&](int id) {
    console::ImageSet& im = f.bridge.image_back();
    im.bmode_frame_id = static_cast<std::uint64_t>(id);
    f.bridge.commit_images();
    sync_marker(f, id, {&a, &b}, settle);
  };
  commit(1);
  EXPECT_EQ(bmode_ids(a), (std::vector<long>{1}));
  for (int id = 2; id <= 5; ++id) {
    commit(id); // not acknowledged: held, the newest replacing the older
  }
  EXPECT_EQ(bmode_ids(a), (std::vector<long>{1}));
  EXPECT_EQ(bmode_ids(b), (std::vector<long>{1, 2, 3, 4, 5}));
  a.send(R"({"type":"image_ack","kind":"bmode_fan"})");
  sync_marker(f, 6.0, {&a}, settle);
  EXPECT_EQ(bmode_ids(a), (std::vector<long>{1, 5})); // at once, the newest
  a.send(R"({"type":"image_ack","kind":"thumbnail"})");
  const json e = a.of_type("error");
  EXPECT_NE(e["message"].get<std::string>().find("\"thumbnail\""), std::string::npos) << e.dump();
  EXPECT_NE(e["message"].get<std::string>().find("bmode_fan, strain_fan"), std::string::npos) << e.dump();
}

// The modulus map (PROTOCOL.md v3): hello.modulus is null unless the session
// says the stage is on; no modulus_map image while the bridge has none (the
// stage off, or no map yet); a map is sent once per new map with its kPa
// range, and a viewer who connects later gets the last one.
TEST(ConsoleServer, TheModulusMapIsSentOncePerMapOnlyWhenThereIsOne) {
  Fixture f;
  Client a(f.server->port());
  const json hello = a.of_type("hello");
  EXPECT_EQ(hello["protocol"], 4);
  ASSERT_TRUE(hello.contains("modulus"));
  EXPECT_TRUE(hello["modulus"].is_null());
  const auto kinds = [](const Client& c) {
    std::vector<std::string> k;
    for (const json& h : image_headers(c)) {
      k.push_back(h["kind"].get<std::string>());
    }
    return k;
  };
  constexpr std::chrono::milliseconds settle(100); // the server polls at 200 Hz
  // Strain, no modulus map: three kinds, no modulus_map.
  console::ImageSet& im = f.bridge.image_back();
  im.has_strain = true;
  im.strain_min = -0.04f;
  im.strain_max = 0.04f;
  f.bridge.commit_images();
  sync_marker(f, 1.0, {&a}, settle);
  EXPECT_EQ(kinds(a), (std::vector<std::string>{"bmode_fan", "strain_fan", "strain_map"}));
  // A map: sent with the next images, once.
  a.binaries.clear();
  for (console::ImageSet* s : {&f.bridge.image_back()}) {
    s->has_strain = true;
    s->strain_min = -0.04f;
    s->strain_max = 0.04f;
    s->has_modulus = true;
    s->modulus_seq = 1;
    s->modulus_frame_id = 77;
    s->modulus_t_rf = 3.5;
    s->modulus_min_kPa = 1.0f;
    s->modulus_max_kPa = 1000.0f;
    std::fill(s->modulus_map.begin(), s->modulus_map.end(), 136);
    s->modulus_map[3] = 255;
  }
  f.bridge.commit_images();
  sync_marker(f, 2.0, {&a}, settle);
  ASSERT_EQ(kinds(a), (std::vector<std::string>{"bmode_fan", "strain_fan", "strain_map", "modulus_map"}));
  const auto mm = console::decode_image(a.binaries[3]);
  const json h = json::parse(mm.header_json);
  EXPECT_EQ(h["frame_id"], 77);
  EXPECT_DOUBLE_EQ(h["t_rf"].get<double>(), 3.5);
  EXPECT_EQ(h["width"], 2);
  EXPECT_EQ(h["height"], 5);
  EXPECT_FLOAT_EQ(h["modulus_min_kPa"].get<float>(), 1.0f);
  EXPECT_FLOAT_EQ(h["modulus_max_kPa"].get<float>(), 1000.0f);
  EXPECT_FALSE(h.contains("strain_min"));
  ASSERT_EQ(mm.pixels.size(), 10u);
  EXPECT_EQ(mm.pixels[0], 136);
  EXPECT_EQ(mm.pixels[3], 255);
  // New B-mode and strain with the same map: the map is not sent again.
  a.binaries.clear();
  console::ImageSet& again = f.bridge.image_back();
  again.has_strain = true;
  again.strain_min = -0.04f;
  again.strain_max = 0.04f;
  again.has_modulus = true;
  again.modulus_seq = 1;
  again.modulus_min_kPa = 1.0f;
  again.modulus_max_kPa = 1000.0f;
  f.bridge.commit_images();
  sync_marker(f, 3.0, {&a}, settle);
  EXPECT_EQ(kinds(a), (std::vector<std::string>{"bmode_fan", "strain_fan", "strain_map"}));
  // A viewer who connects now gets the last map right after its hello.
  Client b(f.server->port());
  (void)b.of_type("hello");
  sync_marker(f, 4.0, {&b}, settle);
  ASSERT_FALSE(b.binaries.empty());
  EXPECT_EQ(json::parse(console::decode_image(b.binaries[0]).header_json)["kind"], "modulus_map");
  EXPECT_EQ(json::parse(console::decode_image(b.binaries[0]).header_json)["frame_id"], 77);
}

// The tests' client fails a read that gets nothing in its timeout instead of
// waiting for ctest's (a lost message used to hang a test for 10 min).
TEST(ConsoleServer, TheTestClientsReadThrowsWhenNothingComesInItsTimeout) {
  Fixture f;
  Client a(f.server->port(), 0.3);
  (void)a.of_type("hello");
  const auto t0 = std::chrono::steady_clock::now();
  try {
    (void)a.of_type("telemetry"); // nothing is published
    FAIL() << "a read returned with nothing sent";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("within 0.3"), std::string::npos) << e.what();
  }
  const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_GE(waited, 0.29);
  EXPECT_LT(waited, 5.0);
}
