#include "palpa/console/server.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <deque>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <string_view>
#include <thread>

#include <pthread.h>
#include <utility> // before Boost 1.74's asio, whose awaitable.hpp uses std::exchange without it

#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

namespace palpa::console {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;
using error_code = boost::system::error_code;

void apply_params(const std::array<std::optional<double>, kParamCount>& p, control::ControllerParams& c) {
  const auto set = [&](Param k, double& v) {
    if (const auto& x = p[static_cast<std::size_t>(k)]) {
      v = *x;
    }
  };
  set(Param::f0_N, c.palpation.f0_N);
  set(Param::delta_f_N, c.palpation.delta_f_N);
  set(Param::period_s, c.palpation.period_s);
  set(Param::lambda_f_per_s, c.palpation.lambda_f_per_s);
  set(Param::lambda_te_per_s, c.teleoperation.lambda_te_per_s);
}

namespace {

std::string content_type(const std::filesystem::path& p) {
  static constexpr std::array<std::pair<const char*, const char*>, 12> kTypes = {
      {{".html", "text/html; charset=utf-8"},
       {".js", "text/javascript; charset=utf-8"},
       {".mjs", "text/javascript; charset=utf-8"},
       {".css", "text/css; charset=utf-8"},
       {".json", "application/json"},
       {".map", "application/json"},
       {".svg", "image/svg+xml"},
       {".png", "image/png"},
       {".ico", "image/x-icon"},
       {".urdf", "application/xml"},
       {".xml", "application/xml"},
       {".wasm", "application/wasm"}}};
  const std::string e = p.extension().string();
  for (const auto& [ext, type] : kTypes) {
    if (e == ext) {
      return type;
    }
  }
  return "application/octet-stream";
}

std::string encode_telemetry(const TelemetrySnapshot& s, std::optional<int> controller, int viewers,
                             const HandlerGaps& gaps) {
  using nlohmann::json;
  json j{{"type", "telemetry"},
         {"t", s.t_s},
         {"mode", s.mode},
         {"contact", s.contact},
         {"f_des", s.f_des_N},
         {"f_meas", std::isfinite(s.f_meas_N) ? json(s.f_meas_N) : json(nullptr)},
         {"f_true", s.f_true_N},
         {"haptic_fz", s.haptic_fz_N},
         {"fault", s.fault},
         {"degraded", s.degraded},
         {"overruns", s.overruns},
         {"frame_id", s.frame_id},
         {"frame_rate_hz", s.frame_rate_hz},
         {"rf_latency_s", s.rf_latency_s},
         {"tick_us", {{"median", s.tick_us_median}, {"p99", s.tick_us_p99}, {"max", s.tick_us_max}}},
         {"viewers", viewers},
         {"recording", s.recording},
         {"deadman", s.deadman}};
  j["controller_id"] = controller ? json(*controller) : json(nullptr);
  if (s.roi_valid) {
    j["roi"] = {{"u", s.roi_u},
                {"v", s.roi_v},
                {"w_lines", s.roi_w_lines},
                {"h_samples", s.roi_h_samples},
                {"strain", std::isfinite(s.roi_strain) ? json(s.roi_strain) : json(nullptr)},
                {"k", s.roi_k}};
  } else {
    j["roi"] = nullptr;
  }
  j["q"] = std::vector<double>(s.q.begin(), s.q.begin() + std::clamp(s.n_joints, 0, 8));
  j["br_M_cp"] = s.br_M_cp;
  json p;
  for (std::size_t i = 0; i < kParamCount; ++i) {
    p[to_string(static_cast<Param>(i))] = s.params[i];
  }
  j["params"] = p;
  j["handler"] = {
      {"gaps", gaps.count()},
      {"gap_ms",
       {{"p50", 1e3 * gaps.quantile(0.5)}, {"p99", 1e3 * gaps.quantile(0.99)}, {"max", 1e3 * gaps.max()}}}};
  return j.dump();
}

/// `range`: strain_min/strain_max, or for the modulus map modulus_min_kPa/
/// modulus_max_kPa.
std::string image_header(const char* kind, std::uint64_t frame_id, double t_rf, int w, int h,
                         std::optional<std::pair<float, float>> range) {
  nlohmann::json j{{"kind", kind}, {"frame_id", frame_id}, {"t_rf", t_rf}, {"width", w}, {"height", h}};
  if (range) {
    const bool modulus = std::string_view(kind) == "modulus_map";
    j[modulus ? "modulus_min_kPa" : "strain_min"] = range->first;
    j[modulus ? "modulus_max_kPa" : "strain_max"] = range->second;
  }
  return j.dump();
}

class WsSession;

} // namespace

struct Server::Impl {
  Impl(ServerOptions o, Bridge& b) : opt(std::move(o)), bridge(b), acceptor(ioc), timer(ioc) {}

  void handle(WsSession& s, const std::string& text);
  void add(const std::shared_ptr<WsSession>& s);
  void remove(int id);
  void broadcast_control();
  void poll();
  void accept();
  void schedule();

  ServerOptions opt;
  Bridge& bridge;
  net::io_context ioc{1};
  tcp::acceptor acceptor;
  net::steady_timer timer;
  std::thread thread;
  std::map<int, std::weak_ptr<WsSession>> sessions;
  int next_id = 1;
  std::optional<int> controller;
  std::atomic<int> n_viewers{0};
  std::atomic<std::uint64_t> n_images{0}, n_telemetry{0};
  std::uint64_t tel_seq = 0, img_seq = 0;
  std::uint64_t modulus_seq = 0;                   ///< of the last modulus map encoded
  std::shared_ptr<const std::string> last_modulus; ///< that map, for viewers who connect later
  ImageSet img;
  HandlerGaps gaps; ///< a copy of the bridge's, for telemetry
  std::chrono::steady_clock::time_point last_images{};
};

namespace {

class WsSession : public std::enable_shared_from_this<WsSession> {
public:
  static constexpr std::size_t kMaxReplies = 1024;

  WsSession(tcp::socket&& socket, Server::Impl& srv, int id) : ws_(std::move(socket)), srv_(srv), id_(id) {}

  [[nodiscard]] int id() const noexcept { return id_; }

  void run(http::request<http::string_body> req) {
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.read_message_max(std::size_t{64} * 1024);
    upgrade_ = std::move(req); // kept alive for the asynchronous handshake
    ws_.async_accept(upgrade_, [self = shared_from_this()](error_code ec) {
      if (!ec) {
        self->srv_.add(self);
        self->do_read();
      }
    });
  }

  void send_reply(std::string s) {
    if (replies_.size() >= kMaxReplies) {
      // A client that floods without reading: close it rather than grow.
      close();
      return;
    }
    replies_.push_back(std::move(s));
    pump();
  }
  void set_telemetry(std::shared_ptr<const std::string> t) {
    telemetry_ = std::move(t);
    pump();
  }
  void set_images(const std::array<std::shared_ptr<const std::string>, kImageKinds>& imgs) {
    for (std::size_t i = 0; i < imgs.size(); ++i) {
      if (imgs[i]) {
        images_[i] = imgs[i]; // a newer image of a kind replaces the one not sent yet
      }
    }
    pump();
  }
  /// The viewer drew the last image of `kind` it got (PROTOCOL.md
  /// `image_ack`): from its first acknowledgement on, it gets the next image
  /// of a kind only after acknowledging the last one, so the images sent
  /// are those it draws (a browser that keeps only the newest had received
  /// every set and dropped most: about 13 ms of the worker's CPU per set
  /// in Chromium here, README "web console").
  void ack_image(ImageKind kind) {
    acking_ = true;
    unacked_[static_cast<std::size_t>(kind)] = false;
    pump();
  }
  void close() {
    if (closed_) {
      return;
    }
    closed_ = true;
    srv_.remove(id_);
    error_code ec;
    beast::get_lowest_layer(ws_).socket().close(ec);
  }

private:
  void do_read() {
    ws_.async_read(buffer_, [self = shared_from_this()](error_code ec, std::size_t /*n*/) {
      if (ec) {
        self->close();
        return;
      }
      if (self->ws_.got_text()) {
        self->srv_.handle(*self, beast::buffers_to_string(self->buffer_.data()));
      } else {
        self->send_reply(
            encode_error(std::nullopt, "binary messages are not accepted: send JSON text messages"));
      }
      self->buffer_.consume(self->buffer_.size());
      self->do_read();
    });
  }

  void pump() {
    if (writing_ || closed_) {
      return;
    }
    bool binary = false;
    if (!replies_.empty()) {
      current_ = std::make_shared<const std::string>(std::move(replies_.front()));
      replies_.pop_front();
    } else if (telemetry_) {
      current_ = std::exchange(telemetry_, nullptr);
      srv_.n_telemetry.fetch_add(1, std::memory_order_relaxed);
    } else {
      current_ = nullptr;
      for (std::size_t k = 0; k < kImageKinds; ++k) {
        if (images_[k] && !(acking_ && unacked_[k])) {
          current_ = std::exchange(images_[k], nullptr);
          unacked_[k] = true;
          binary = true;
          srv_.n_images.fetch_add(1, std::memory_order_relaxed);
          break;
        }
      }
      if (!current_) {
        return;
      }
    }
    writing_ = true;
    ws_.binary(binary);
    ws_.async_write(net::buffer(*current_), [self = shared_from_this()](error_code ec, std::size_t /*n*/) {
      self->writing_ = false;
      if (ec) {
        self->close();
        return;
      }
      self->pump();
    });
  }

  websocket::stream<beast::tcp_stream> ws_;
  beast::flat_buffer buffer_;
  http::request<http::string_body> upgrade_;
  Server::Impl& srv_;
  int id_;
  std::deque<std::string> replies_;
  std::shared_ptr<const std::string> telemetry_;
  std::array<std::shared_ptr<const std::string>, kImageKinds> images_{};
  bool acking_ = false;                     ///< the viewer acknowledges images (ack_image)
  std::array<bool, kImageKinds> unacked_{}; ///< an image of the kind was sent and not yet acknowledged
  std::shared_ptr<const std::string> current_;
  bool writing_ = false;
  bool closed_ = false;
};

class HttpSession : public std::enable_shared_from_this<HttpSession> {
public:
  HttpSession(tcp::socket&& socket, Server::Impl& srv) : stream_(std::move(socket)), srv_(srv) {}

  void run() {
    stream_.expires_after(std::chrono::seconds(30));
    http::async_read(stream_, buffer_, req_, [self = shared_from_this()](error_code ec, std::size_t /*n*/) {
      if (!ec) {
        self->on_request();
      }
    });
  }

private:
  void on_request() {
    if (websocket::is_upgrade(req_)) {
      if (req_.target() != "/ws") {
        respond(http::status::not_found, "text/plain", "WebSocket endpoint is /ws\n");
        return;
      }
      stream_.expires_never();
      const int id = srv_.next_id++;
      std::make_shared<WsSession>(stream_.release_socket(), srv_, id)->run(std::move(req_));
      return;
    }
    if (req_.method() != http::verb::get && req_.method() != http::verb::head) {
      respond(http::status::method_not_allowed, "text/plain", "only GET is served\n");
      return;
    }
    std::string target(req_.target());
    if (const auto q = target.find_first_of("?#"); q != std::string::npos) {
      target.resize(q);
    }
    std::filesystem::path file;
    if (target == "/robot.urdf") {
      file = srv_.opt.urdf;
    } else {
      if (target.empty() || target.front() != '/' || target.find("..") != std::string::npos ||
          target.find('\\') != std::string::npos) {
        respond(http::status::bad_request, "text/plain", "bad path\n");
        return;
      }
      file = srv_.opt.web_root / (target == "/" ? std::string("index.html") : target.substr(1));
    }
    std::ifstream in(file, std::ios::binary);
    if (!std::filesystem::is_regular_file(file) || !in) {
      respond(http::status::not_found, "text/plain",
              fmt::format("not found: {} (the console is built into {} by scripts/setup.sh)\n", target,
                          srv_.opt.web_root.string()));
      return;
    }
    std::ostringstream ss;
    ss << in.rdbuf();
    respond(http::status::ok, content_type(file), ss.str());
  }

  void respond(http::status status, const std::string& type, std::string body) {
    auto res = std::make_shared<http::response<http::string_body>>(status, req_.version());
    res->set(http::field::server, "palpa");
    res->set(http::field::content_type, type);
    res->set(http::field::cache_control, "no-store");
    res->keep_alive(false);
    res->body() = std::move(body);
    res->prepare_payload();
    http::async_write(stream_, *res, [self = shared_from_this(), res](error_code, std::size_t) {
      error_code ec;
      self->stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
    });
  }

  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  http::request<http::string_body> req_;
  Server::Impl& srv_;
};

} // namespace

void Server::Impl::add(const std::shared_ptr<WsSession>& s) {
  sessions[s->id()] = s;
  n_viewers.store(static_cast<int>(sessions.size()));
  nlohmann::json hello = nlohmann::json::parse(opt.hello_json);
  hello["type"] = "hello";
  hello["protocol"] = kProtocolVersion;
  hello["client_id"] = s->id();
  hello["handler_limits"] = {{"translation_m", opt.limits.handler_translation_m},
                             {"rotation_rad", opt.limits.handler_rotation_rad},
                             {"timeout_s", opt.limits.handler_timeout_s}};
  hello["controller_id"] = controller ? nlohmann::json(*controller) : nlohmann::json(nullptr);
  if (!hello.contains("modulus")) {
    hello["modulus"] = nullptr; // no modulus stage: no modulus_map images
  }
  s->send_reply(hello.dump());
  if (last_modulus) {
    s->set_images({nullptr, nullptr, nullptr, last_modulus}); // maps come at ~2 Hz: the last one now
  }
  broadcast_control();
}

void Server::Impl::remove(int id) {
  sessions.erase(id);
  n_viewers.store(static_cast<int>(sessions.size()));
  if (controller == id) {
    controller.reset();
    bridge.reset_handler_gaps();
  }
  broadcast_control();
}

void Server::Impl::broadcast_control() {
  const std::string msg = encode_control(controller, static_cast<int>(sessions.size()));
  for (auto& [id, w] : sessions) {
    if (auto s = w.lock()) {
      s->send_reply(msg);
    }
  }
}

void Server::Impl::handle(WsSession& s, const std::string& text) {
  ClientMessage m;
  try {
    m = parse_client_message(text, opt.limits);
  } catch (const ProtocolError& e) {
    s.send_reply(encode_error(e.id(), e.what()));
    return;
  }
  using T = ClientMessage::Type;
  if (m.type == T::take_control) {
    if (controller != s.id()) {
      bridge.reset_handler_gaps(); // the new controller's stream starts afresh
    }
    controller = s.id();
    if (m.id) {
      s.send_reply(encode_ack(*m.id));
    }
    broadcast_control();
    return;
  }
  if (m.type == T::image_ack) { // any viewer's own flow control
    s.ack_image(m.image);
    return;
  }
  const bool is_stop = m.type == T::command && m.command == CommandName::stop;
  if (!is_stop && controller != s.id()) {
    s.send_reply(encode_error(
        m.id,
        fmt::format("client {} does not hold control ({}): send take_control first", s.id(),
                    controller ? fmt::format("client {} does", *controller) : std::string("nobody does"))));
    return;
  }
  if (m.type == T::release_control) {
    controller.reset();
    bridge.reset_handler_gaps();
    if (m.id) {
      s.send_reply(encode_ack(*m.id));
    }
    broadcast_control();
    return;
  }
  if (m.type == T::handler) {
    bridge.set_handler(m.handler);
    return;
  }
  if (m.type == T::set_params) {
    control::ControllerParams p = opt.controller;
    apply_params(m.params, p);
    try {
      p.validate();
    } catch (const std::invalid_argument& e) {
      s.send_reply(encode_error(m.id, e.what()));
      return;
    }
  }
  if (!bridge.post({s.id(), m})) {
    s.send_reply(encode_error(m.id, "the session is busy (its command queue is full): try again"));
  }
}

void Server::Impl::poll() {
  TelemetrySnapshot t;
  std::uint64_t seq = 0;
  if (bridge.telemetry(t, seq) && seq != tel_seq) {
    tel_seq = seq;
    bridge.handler_gaps(gaps);
    const auto msg = std::make_shared<const std::string>(
        encode_telemetry(t, controller, static_cast<int>(sessions.size()), gaps));
    for (auto& [id, w] : sessions) {
      if (auto s = w.lock()) {
        s->set_telemetry(msg);
      }
    }
  }
  const auto now = std::chrono::steady_clock::now();
  if (now - last_images >= std::chrono::duration<double>(0.75 / opt.image_rate_hz) &&
      bridge.images(img, img_seq)) {
    last_images = now;
    img_seq = img.seq;
    std::array<std::shared_ptr<const std::string>, kImageKinds> m;
    m[0] = std::make_shared<const std::string>(
        encode_image(image_header("bmode_fan", img.bmode_frame_id, img.bmode_t_rf, img.fan_width,
                                  img.fan_height, std::nullopt),
                     img.bmode_fan.data(), img.bmode_fan.size()));
    if (img.has_strain) {
      const std::pair<float, float> r{img.strain_min, img.strain_max};
      m[1] = std::make_shared<const std::string>(encode_image(
          image_header("strain_fan", img.strain_frame_id, img.strain_t_rf, img.fan_width, img.fan_height, r),
          img.strain_fan.data(), img.strain_fan.size()));
      m[2] = std::make_shared<const std::string>(encode_image(
          image_header("strain_map", img.strain_frame_id, img.strain_t_rf, img.map_width, img.map_height, r),
          img.strain_map.data(), img.strain_map.size()));
    }
    if (img.has_modulus && img.modulus_seq != modulus_seq) { // each map once (PROTOCOL.md)
      modulus_seq = img.modulus_seq;
      m[3] = std::make_shared<const std::string>(
          encode_image(image_header("modulus_map", img.modulus_frame_id, img.modulus_t_rf, img.map_width,
                                    img.map_height, std::pair{img.modulus_min_kPa, img.modulus_max_kPa}),
                       img.modulus_map.data(), img.modulus_map.size()));
      last_modulus = m[3];
    }
    for (auto& [id, w] : sessions) {
      if (auto s = w.lock()) {
        s->set_images(m);
      }
    }
  }
  CommandResult r;
  while (bridge.next_result(r)) {
    const auto it = sessions.find(r.client_id);
    if (it == sessions.end()) {
      continue;
    }
    if (auto s = it->second.lock()) {
      if (r.ok) {
        if (r.id) {
          s->send_reply(encode_ack(*r.id));
        }
      } else {
        s->send_reply(encode_refused(r.id, r.message.data())); // the session's refusals (PROTOCOL.md)
      }
    }
  }
}

void Server::Impl::schedule() {
  // Twice the larger rate (ServerOptions::image_rate_hz). Polled at the
  // telemetry rate (30 Hz), images could go out only at every other poll
  // once the image period was shorter than two polls: 14 B-mode frames/s
  // reached the page of a 40 Hz session.
  timer.expires_after(std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(0.5 / std::max(opt.telemetry_rate_hz, opt.image_rate_hz))));
  timer.async_wait([this](error_code ec) {
    if (ec) {
      return;
    }
    poll();
    schedule();
  });
}

void Server::Impl::accept() {
  acceptor.async_accept([this](error_code ec, tcp::socket socket) {
    if (ec) {
      return; // closed
    }
    std::make_shared<HttpSession>(std::move(socket), *this)->run();
    accept();
  });
}

Server::Server(ServerOptions options, Bridge& bridge)
    : impl_(std::make_unique<Impl>(std::move(options), bridge)) {
  auto& o = impl_->opt;
  if (!(o.image_rate_hz > 0.0 && o.image_rate_hz <= 1000.0)) {
    throw std::invalid_argument(fmt::format("console image rate {} Hz: expected (0, 1000]", o.image_rate_hz));
  }
  if (!(o.telemetry_rate_hz > 0.0 && o.telemetry_rate_hz <= 1000.0)) {
    throw std::invalid_argument(
        fmt::format("console telemetry rate {} Hz: expected (0, 1000]", o.telemetry_rate_hz));
  }
  error_code ec;
  const auto address = net::ip::make_address(o.bind, ec);
  if (ec) {
    throw std::runtime_error(fmt::format("--bind {}: not an IP address ({})", o.bind, ec.message()));
  }
  const tcp::endpoint ep(address, o.port);
  auto& a = impl_->acceptor;
  a.open(ep.protocol(), ec);
  if (!ec) {
    a.set_option(net::socket_base::reuse_address(true), ec);
    a.bind(ep, ec);
  }
  if (!ec) {
    a.listen(net::socket_base::max_listen_connections, ec);
  }
  if (ec) {
    throw std::runtime_error(fmt::format("console: cannot listen on {}:{}: {} (choose another --port)",
                                         o.bind, o.port, ec.message()));
  }
}

Server::~Server() {
  net::post(impl_->ioc, [this] {
    error_code ec;
    impl_->acceptor.close(ec);
    impl_->timer.cancel();
    for (auto& [id, w] : std::map<int, std::weak_ptr<WsSession>>(impl_->sessions)) {
      if (auto s = w.lock()) {
        s->close();
      }
    }
  });
  if (impl_->thread.joinable()) {
    impl_->ioc.stop();
    impl_->thread.join();
  }
}

void Server::start() {
  impl_->accept();
  impl_->schedule();
  impl_->thread = std::thread([this] {
    pthread_setname_np(pthread_self(), "palpa-console"); // for top/perf and the e2e's CPU measurement
    impl_->ioc.run();
  });
}

unsigned short Server::port() const noexcept {
  error_code ec;
  const auto ep = impl_->acceptor.local_endpoint(ec);
  return ec ? 0 : ep.port();
}

std::string Server::url() const {
  return fmt::format("http://{}:{}", impl_->opt.bind, port());
}

int Server::viewers() const noexcept {
  return impl_->n_viewers.load();
}
std::uint64_t Server::images_sent() const noexcept {
  return impl_->n_images.load();
}
std::uint64_t Server::telemetry_sent() const noexcept {
  return impl_->n_telemetry.load();
}

} // namespace palpa::console
