#include "palpa/runtime/telemetry.hpp"
#include "palpa/runtime/faults.hpp"

#include <fmt/format.h>
#include <iterator>
#include <span>

namespace palpa::runtime {

std::string_view to_string(Mode m) noexcept {
  switch (m) {
  case Mode::idle: return "idle";
  case Mode::palpation: return "palpation";
  case Mode::teleoperation: return "teleoperation";
  case Mode::haptic_feedback: return "haptic_feedback";
  case Mode::safe_stop: return "safe_stop";
  }
  return "unknown";
}

namespace {
std::array<double, 7> pose_row(const geometry::Matrix4& M) noexcept {
  const Eigen::Vector4d q = geometry::quaternion_wxyz(geometry::rotation(M));
  return {M(0, 3), M(1, 3), M(2, 3), q[0], q[1], q[2], q[3]};
}
std::array<double, 6> twist_row(const geometry::Vector6& v) noexcept {
  return {v(0), v(1), v(2), v(3), v(4), v(5)};
}
} // namespace

ControlTelemetry ControlTelemetry::from(double t_s, Mode mode, double f_meas_N,
                                        const geometry::Matrix4& br_M_cp,
                                        const control::ControllerOutput& out) noexcept {
  ControlTelemetry r;
  r.t_s = t_s;
  r.mode = mode;
  r.f_des_N = out.desired.f_N;
  r.f_meas_N = f_meas_N;
  r.v_f_y = out.v_f(1);
  r.vte = twist_row(out.v_te_tilde);
  r.vp = twist_row(out.v_p);
  r.ete = twist_row(out.e_te);
  r.probe_pose = pose_row(br_M_cp);
  r.h0_M_h = pose_row(out.h0_M_h);
  return r;
}

const std::array<std::string_view, kControlColumnCount>& control_columns() noexcept {
  static const std::array<std::string_view, kControlColumnCount> cols = {
      "t",     "mode",  "f_des", "f_meas", "v_f_y", "vte_0", "vte_1", "vte_2", "vte_3", "vte_4",
      "vte_5", "vp_0",  "vp_1",  "vp_2",   "vp_3",  "vp_4",  "vp_5",  "ete_0", "ete_1", "ete_2",
      "ete_3", "ete_4", "ete_5", "px",     "py",    "pz",    "qw",    "qx",    "qy",    "qz",
      "hx",    "hy",    "hz",    "hqw",    "hqx",   "hqy",   "hqz"};
  return cols;
}

void write_control_header(std::ostream& os) {
  const auto& cols = control_columns();
  for (std::size_t i = 0; i < cols.size(); ++i) {
    os << (i == 0 ? "" : ",") << cols[i];
  }
}

void write_control_row(std::ostream& os, const ControlTelemetry& r) {
  fmt::memory_buffer b;
  fmt::format_to(std::back_inserter(b), "{:.9g},{},{:.9g},{:.9g},{:.9g}", r.t_s, to_string(r.mode), r.f_des_N,
                 r.f_meas_N, r.v_f_y);
  for (const std::span<const double> group :
       {std::span<const double>(r.vte), std::span<const double>(r.vp), std::span<const double>(r.ete),
        std::span<const double>(r.probe_pose), std::span<const double>(r.h0_M_h)}) {
    for (double v : group) {
      fmt::format_to(std::back_inserter(b), ",{:.9g}", v);
    }
  }
  os.write(b.data(), static_cast<std::streamsize>(b.size()));
}

const std::array<std::string_view, kSessionColumnCount>& session_columns() noexcept {
  static const std::array<std::string_view, kSessionColumnCount> cols = [] {
    std::array<std::string_view, kSessionColumnCount> c{};
    std::size_t i = 0;
    for (const auto name : control_columns()) {
      c[i++] = name;
    }
    for (const std::string_view name :
         {"roi_u", "roi_v", "strain_roi", "k_rendered", "haptic_fz", "frame_id", "path_index", "repetition",
          "f_true", "k_est", "fault", "degraded", "injected", "overruns", "indentation"}) {
      c[i++] = name;
    }
    return c;
  }();
  return cols;
}

void write_session_header(std::ostream& os) {
  const auto& cols = session_columns();
  for (std::size_t i = 0; i < cols.size(); ++i) {
    os << (i == 0 ? "" : ",") << cols[i];
  }
}

void write_session_row(std::ostream& os, const SessionTelemetry& r) {
  write_control_row(os, r.control);
  fmt::memory_buffer b;
  if (r.haptic_on) {
    fmt::format_to(std::back_inserter(b), ",{:.9g},{:.9g},{:.9g},{:.9g}", r.roi_u, r.roi_v, r.strain_roi,
                   r.k_rendered);
  } else {
    fmt::format_to(std::back_inserter(b), ",,,,");
  }
  fmt::format_to(std::back_inserter(b), ",{:.9g},{}", r.haptic_fz, r.frame_id);
  if (r.path_index >= 0 && r.repetition >= 0) {
    fmt::format_to(std::back_inserter(b), ",{},{}", r.path_index, r.repetition);
  } else {
    fmt::format_to(std::back_inserter(b), ",,");
  }
  fmt::format_to(std::back_inserter(b), ",{:.9g},{:.9g},{},{},{},{},{:.9g}", r.f_true, r.k_est, r.fault,
                 r.degraded, to_string(static_cast<FaultMask>(r.injected)), r.overruns, r.indentation_m);
  os.write(b.data(), static_cast<std::streamsize>(b.size()));
}

} // namespace palpa::runtime
