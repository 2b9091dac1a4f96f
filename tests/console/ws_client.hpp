#pragma once
// A WebSocket client of the console's /ws (Boost.Beast, synchronous) for the
// tests: the console server's own (tests/console) and `palpa run --ui`'s
// (tests/apps).
#include <chrono>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace palpa::test {

namespace ws_detail {
namespace net = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;
using nlohmann::json;

class Client {
public:
  /// Connects to ws://127.0.0.1:port/ws; the handshake and every read wait
  /// at most `timeout_s`, then throw: the test fails instead of hanging.
  /// (Asynchronous operations run for a bounded time: a socket receive
  /// timeout does not bound Asio's synchronous read, which polls again.)
  explicit Client(unsigned short port, double timeout_s = 30.0)
      : timeout_(
            std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::duration<double>(timeout_s))),
        ws_(ioc_) {
    ws_.next_layer().connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port));
    bounded("the WebSocket handshake", [&](auto done) {
      ws_.async_handshake("127.0.0.1", "/ws", [done](beast::error_code e) { done(e); });
    });
  }
  void send(const std::string& text) {
    ws_.text(true);
    ws_.write(net::buffer(text));
  }
  /// Reads messages until one satisfies `pred` (text as JSON, binary as raw).
  json until(const std::function<bool(const json&)>& pred, int max_messages = 2000) {
    for (int i = 0; i < max_messages; ++i) {
      beast::flat_buffer b;
      bounded("a message",
              [&](auto done) { ws_.async_read(b, [done](beast::error_code e, std::size_t) { done(e); }); });
      if (!ws_.got_text()) {
        binaries.push_back(beast::buffers_to_string(b.data()));
        continue;
      }
      const json j = json::parse(beast::buffers_to_string(b.data()));
      if (pred(j)) {
        return j;
      }
    }
    ADD_FAILURE() << "no matching message";
    return {};
  }
  json of_type(const std::string& type) {
    return until([&](const json& j) { return j.value("type", "") == type; });
  }
  std::vector<std::string> binaries;

private:
  // Starts `start(done)`'s asynchronous operation and runs it for at most
  // timeout_; throws naming `what` on a timeout or an error.
  template <class Start>
  void bounded(const char* what, Start&& start) {
    beast::error_code ec = net::error::would_block;
    start([&ec](beast::error_code e) { ec = e; });
    ioc_.restart();
    ioc_.run_for(timeout_);
    if (ec == net::error::would_block) {
      beast::error_code ignored;
      ws_.next_layer().close(ignored); // aborts the operation; its handler runs below
      ioc_.restart();
      ioc_.run();
      throw std::runtime_error(std::string("the console sent no ") + what + " within " +
                               std::to_string(std::chrono::duration<double>(timeout_).count()) + " s");
    }
    if (ec) {
      throw beast::system_error(ec, what);
    }
  }
  std::chrono::nanoseconds timeout_;
  net::io_context ioc_;
  websocket::stream<tcp::socket> ws_;
};

} // namespace ws_detail

using ws_detail::Client;

} // namespace palpa::test
