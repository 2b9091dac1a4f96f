#pragma once
/// @file
/// The live Young's modulus stage (issue 15 item 3): the reconstruction of
/// mechanics/modulus.hpp on its own thread (a StageWorker) at a lower rate
/// than the imaging, fed by the published elastograms and the measured
/// contact force at the time stamps of each pair's two frames, its map
/// published to the haptic loop through a lock-free latest-value buffer
/// (util::TripleBuffer).
///
/// Feeding. The stage is an ImagingObserver: on the imaging thread it sees
/// every RF frame (it keeps their stamps by push order, to find the pair's
/// pre frame) and every published elastogram. The forces come from the
/// control loop's ForceHistory (force_history.hpp: written at 1 kHz by the
/// control thread, read here lock-free) at the pre and post frames' stamps:
/// F_pre = F(t_pre), ΔF = F(t_post) − F(t_pre), each from the samples
/// within ± force_window_s of the stamp (ForceHistory::mean: the line
/// through them, at the stamp). Which stamp: FrameClock::frame, the RF
/// frame's own (palpa sim: the world's frames and force samples share its
/// clock); FrameClock::taken (palpa run: a scanner stamps its frames on its
/// own clock, the sensor's samples are stamped on arrival), the frame's own
/// stamp mapped onto the force sensor's clock by the least delay seen from a
/// frame's stamp to the time the product took it (ImagingFrame::taken_s),
/// that least delay creeping up by 1 ms per second of frames so that it
/// follows a drift of the clocks; the window then ends at the mapped time
/// ([t − 2 force_window_s, t]: the later samples may not exist yet). The
/// delay of each frame (transport, and the wait for the control loop's next
/// frame boundary: 0 to a frame period) varies from frame to frame, and
/// taking the force at each frame's own taking put that variation into ΔF:
/// on the paper's ±3 N palpation over 2 s, up to 9.4 N/s, 10 ms of it is
/// 0.09 N against a pair's ΔF of 0.1-0.5 N, and in ThreeStations.nominal the
/// kPa spring then swung 70-970 N/m from map to map. The least delay is the same for both
/// frames of a pair, so ΔF spans exactly the frames' own interval; what is
/// left is that constant delay (the fastest frame's transport), which shifts
/// both forces alike. Maps start warm from the previous one
/// but every cold_start_every-th (modulus_setup.hpp). A published elastogram is
/// taken when at least 1/rate_hz of frame time has passed since the last one
/// taken and |ΔF| ≥ min_force_increment_N; the strain map is copied into the
/// stage's input and the reconstruction starts.
///
/// Timing. Paced runs (`realtime`): a map is published at the first frame
/// after its reconstruction finished; an elastogram due while the stage is
/// still busy is dropped (counted), so the stage never holds up the imaging,
/// and the control and haptic loops only ever read the latest-value buffer.
/// Lock-step runs: a reconstruction is collected (waited for, on the imaging
/// thread) at the first frame whose stamp is 1/rate_hz after its post frame,
/// so the map reaches the haptic loop at a time that does not depend on the
/// machine's speed (deterministic output); the rate is then rate_hz.
///
/// Threads: the imaging thread owns the stage (on_frame()); the control
/// thread calls only latest() (the buffer's reader side). Statistics are
/// read by the control thread while the imaging stage is idle (ordered by
/// its hand-over). Not real-time on the imaging thread (copies a map per
/// taken elastogram); the reconstruction allocates per forward solve
/// (modulus.hpp).
///
/// Persistence. The map published is the pixel-wise mean of the
/// reconstructions whose post frames lie within ModulusSetup::average_s of
/// the newest one's (finite values only; NaN where none is), computed on the
/// stage's thread; a reconstruction starts warm from the last
/// reconstruction, not from that mean.

#include <cstdint>
#include <functional>
#include <limits>
#include <vector>

#include "palpa/io/image.hpp"
#include "palpa/mechanics/modulus.hpp"
#include "palpa/runtime/force_history.hpp"
#include "palpa/runtime/imaging.hpp"
#include "palpa/runtime/modulus_setup.hpp"
#include "palpa/runtime/stage_worker.hpp"
#include "palpa/util/triple_buffer.hpp"

namespace palpa::runtime {

/// One published modulus map (a slot of the latest-value buffer).
struct PublishedModulus {
  io::FloatMap modulus;     ///< E, Pa, on the strain grid (NaN where the strain was)
  double timestamp_s = 0.0; ///< the pair's post frame
  double taken_s = 0.0;     ///< when the product took it, on its clock (ImagingFrame::taken_s)
  double pre_timestamp_s = 0.0;
  double force_pre_N = 0.0;
  double force_increment_N = 0.0;
  std::uint64_t frame_id = 0;  ///< post frame
  std::uint64_t post_push = 0; ///< push order of the post frame (imaging)
  std::uint64_t pre_push = 0;  ///< push order of the pre frame
  int maps_averaged = 0;       ///< reconstructions in `modulus` (ModulusSetup::average_s)
  bool warm = false;           ///< started warm from the map before (ModulusStart::warm)
  bool valid = false;          ///< false: never filled
};

class ModulusStage final : public ImagingObserver {
public:
  /// Allocates the reconstruction workspace and the buffer slots for maps on
  /// the grid of `strain_template` from frames like `frame_template` (its
  /// probe arc and aperture are the indenter's). Throws std::invalid_argument
  /// on bad parameters.
  enum class FrameClock : std::uint8_t { frame, taken };
  ModulusStage(const ModulusSetup& setup, const io::RfFrame& frame_template,
               const io::FloatMap& strain_template, const ForceHistory& forces, bool realtime,
               FrameClock clock = FrameClock::frame);
  ModulusStage(const ModulusStage&) = delete;
  ModulusStage& operator=(const ModulusStage&) = delete;
  ModulusStage(ModulusStage&&) = delete;
  ModulusStage& operator=(ModulusStage&&) = delete;
  ~ModulusStage() override = default;

  /// Imaging thread: called with each map right after it is published (may
  /// allocate, throw): e.g. the run folder's modulus snapshots.
  void on_published(std::function<void(const PublishedModulus&)> f) { on_published_ = std::move(f); }

  /// Imaging thread (ImagingObserver).
  void on_frame(const ImagingFrame& f) override;
  /// Imaging side, at the end of the run: waits for the reconstruction in
  /// flight and publishes it; rethrows what it threw.
  void finish();

  /// Control thread: the latest published map (null before the first).
  /// The map stays valid until the next call. Real-time safe.
  [[nodiscard]] const PublishedModulus* latest() noexcept;

  /// The reconstruction's parameters (the indenter of the imaging probe).
  [[nodiscard]] const mechanics::ModulusParams& params() const noexcept { return params_; }

  // Statistics (while the imaging stage is idle).
  [[nodiscard]] int taken() const noexcept { return taken_; }
  [[nodiscard]] int published() const noexcept { return published_; }
  [[nodiscard]] int dropped_busy() const noexcept { return dropped_busy_; }
  [[nodiscard]] int skipped_force() const noexcept { return skipped_force_; }
  [[nodiscard]] int failed() const noexcept { return failed_; }
  /// Published maps that started warm from the one before.
  [[nodiscard]] int warm_maps() const noexcept { return warm_maps_; }
  [[nodiscard]] double average_s() const noexcept { return setup_.average_s; }
  /// Reconstructions per published map (mean; ModulusSetup::average_s).
  [[nodiscard]] double mean_maps_averaged() const noexcept {
    return published_ > 0 ? static_cast<double>(averaged_sum_) / published_ : 0.0;
  }
  [[nodiscard]] double mean_ms_per_map() const noexcept;
  /// CPU time of the stage's thread per reconstruction (mean, ms): with the
  /// wall time above, the share of a core the scheduler gave the thread
  /// while it reconstructed (cpu / wall).
  [[nodiscard]] double mean_cpu_ms_per_map() const noexcept;
  [[nodiscard]] double first_published_s() const noexcept { return first_published_s_; }
  [[nodiscard]] double last_published_s() const noexcept { return last_published_s_; }

private:
  void run();
  void collect();
  /// Stage thread: adds the reconstruction to the persistence ring and
  /// writes the mean into `out`; the number of maps in it.
  int average_into(std::vector<float>& out);

  ModulusSetup setup_;
  mechanics::ModulusParams params_;
  const ForceHistory& forces_;
  bool realtime_;
  FrameClock clock_;
  mechanics::ModulusWorkspace ws_;
  std::vector<double> frame_stamps_; ///< by push order, ring: the frames' own stamps
  /// FrameClock::taken: the scanner's clock to the force history's (the
  /// least delay, creeping up; file comment), s, and the stamp it was set at.
  static constexpr double kOffsetCreep = 1e-3;
  double offset_s_ = std::numeric_limits<double>::quiet_NaN();
  double offset_at_s_ = 0.0;
  double epoch_s_ = 0.0; ///< the first frame's stamp: the offset is from it
  // Stage input (the stage's between submit and collect).
  io::FloatMap strain_in_;
  PublishedModulus job_{};
  mechanics::ModulusStart job_start_ = mechanics::ModulusStart::cold;
  mechanics::ModulusStatus status_ = mechanics::ModulusStatus::ok;
  double job_ms_ = 0.0;
  double job_cpu_ms_ = 0.0;
  bool in_flight_ = false;
  double last_taken_s_ = -1e300;
  // Persistence (ModulusSetup::average_s), the stage thread's: the last
  // reconstructions (a ring) and their post frames' stamps (NaN: empty).
  std::vector<std::vector<float>> history_;
  std::vector<double> history_t_;
  std::size_t history_next_ = 0;
  std::vector<int> counts_; ///< per pixel: maps with a finite value (the mean's)
  int job_averaged_ = 0;
  util::TripleBuffer<PublishedModulus> buffer_;
  std::function<void(const PublishedModulus&)> on_published_;
  int taken_ = 0, published_ = 0, dropped_busy_ = 0, skipped_force_ = 0, failed_ = 0, warm_maps_ = 0;
  long averaged_sum_ = 0;
  double ms_sum_ = 0.0, cpu_ms_sum_ = 0.0;
  double first_published_s_ = 0.0, last_published_s_ = 0.0;
  const PublishedModulus* view_ = nullptr;
  StageWorker stage_; ///< last: its thread starts once the rest is built
};

} // namespace palpa::runtime
