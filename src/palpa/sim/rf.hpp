#pragma once
/// @file
/// RF synthesis for the convex probe (issue 3, "Ultrasound RF synthesis")
/// and a linear array (issue 13 item 2): a convolution model of pulse-echo
/// imaging over fixed point scatterers.
///
/// Model. Scatterers i (seeded, fixed in the phantom frame, density
/// `scatterers_per_cell` per resolution cell, cell = axial x lateral x
/// elevation FWHM) with amplitudes a_i = ±1 (random sign, unit magnitude:
/// at 10 per cell Gaussian amplitudes measured an envelope SNR of 1.80, unit
/// ones 1.88, against 1.91 for fully developed speckle) scaled by their
/// region's amplitude ratio (density ratio by thinning). Each frame moves
/// them by the FEM displacement u(d) of the current ContactSolution
/// (bilinear, in-plane; plane strain: no elevation displacement) and
/// expresses them in the probe frame `cp` at the acquisition pose (in-plane
/// and out-of-plane probe motion). Convex geometry: the arc's centre is at
/// (0, -R, 0) in cp; line k has angle θ_k = (k - (L-1)/2) pitch; a scatterer
/// at radius r, angle θ, elevation z echoes on line k at time τ = 2 (r - R) / c
/// with weight w_lat(r (θ - θ_k)) w_el(z), w(s) = exp(-s² / (2σ²)),
/// σ = FWHM / (2 sqrt(2 ln 2)), constant with depth (no fixed-focus model).
/// Linear geometry (ProbeParams::convex false): parallel lines along y_cp,
/// line k at x_k = (k - (L-1)/2) pitch_m; a scatterer at (x, y, z) echoes on
/// line k at τ = 2 y / c with weight w_lat(x - x_k) w_el(z). Everything
/// else below (pulse, baseband, lateral grid, attenuation, noise) is the
/// same, with the grid's rows h = pitch_m / Q_l metres apart at every range;
/// the geometry is in echo_geometry_body / field_place (rf.cpp), the convex kernel a
/// separate instantiation (the convex frames bit for bit as before).
///   RF_k(t) = Σ_i a_i w_lat w_el env(t - τ_i) cos(2π f0 (t - τ_i)),
///   env(t) = exp(-t² / (2σ_t²)), σ_t = 1 / (2π σ_f), σ_f = B f0 / (2 sqrt(2 ln
///   2)),
/// B the -6 dB fractional bandwidth of the pulse-echo spectrum.
///
/// The scatterer field (issue 13 item 4). The tissue is cut into elevation
/// cells, kElevationCell_m thick along z of the initial section frame pl0
/// (the scenario's initial imaging plane), each spanning the initial image
/// sector plus `lateral_margin_m` in-plane. Cell c's scatterers come from a
/// generator seeded by a hash of (rf.seed, c) alone, so a cell is the same
/// tissue whenever it is realised. A frame takes the cells its elevation beam
/// can reach (the corners of the box |z_cp| <= 2.5 σ_e around the image, in
/// pl0, plus the largest in-plane displacement where the deformed section is
/// not parallel to pl0); cells are realised lazily into a bounded pool of
/// cell_slots() slots (least recently used evicted; twice the cells an
/// untilted beam reaches, at least 24), allocated at construction, so the
/// probe can move any distance in elevation and come back to the same
/// speckle. Realising a cell (~60 k scatterers for the paper's phantom)
/// costs a few ms in the frame that first needs it. Within a cell the
/// scatterers are sorted by range band, then elevation sub-slab (kSubSlabs
/// of the cell's thickness), then scan line, then range: a frame takes, band
/// by band across its cells, only the sub-slabs
/// that overlap its reach, so the cells at the beam's elevation edges cost
/// only the part the beam can weigh (the paper frame: 15 % fewer scatterers,
/// about 13 % less time, bench_sim BM_RfFramePaper).
///
/// Limits: in-plane the field covers the initial sector plus
/// lateral_margin_m (a probe moved further sideways images empty tissue);
/// a beam tilted so far out of elevation that it needs more cells than the
/// pool keeps the central ones (cells_dropped()). The beam is the same for
/// every depth (no focus, no apodisation model).
///
/// Method (issue 16 item 3): synthesis at baseband. The pulse envelope is
/// split into two Gaussians, env = g1 * g2 up to a constant, σ1 = σ2 = σ/√2
/// (σ = σ_t fs in samples). Stage 1: each echo adds, on every line it
/// reaches, a e^{iω0(t_j - s)} g1(t_j - s) into baseband bins t_j = D j - P
/// (D samples apart; 10 MHz for the default 40 MHz RF), 8 (or 16) taps read
/// from a table of Q = 32 sub-bin positions; the residual δ of the quantised
/// position goes into the echo's phase exactly (envelope shift <= D/2Q =
/// 1/16 sample). Stage 2: RF[n] = Σ_j Re{β_j N g2(n - t_j) e^{iω0(n - t_j)}},
/// a short complex FIR per output phase n mod D. The cascade reproduces
/// env(n - s) e^{iω0(n - s)} to the sampling ripple 2 exp(-2π² σ_p² / D²),
/// σ_p = σ/2, and D is the largest decimation that keeps it under
/// kBasebandRipple (baseband_plan; D = 4 for the defaults). Test: against
/// the direct full-rate sum over scatterers (test_rf.cpp).
///
/// The lateral beam is separated from the echo (issue 16 item 3): stage 1
/// splats each echo once, not once per line, into a grid of Q_l =
/// kLateralSubLines sub-lines per line pitch (angle step h = pitch / Q_l,
/// line k on row k Q_l + T), with the linear weights (1 - f, f) of its
/// fractional row; each line then takes, bin by bin, the lateral Gaussian
///   β_k[j] = Σ_{|t| <= T} w_lat(r_j t h) γ[k Q_l + T + t][j],
/// r_j the range of bin j (its sample D j - P below the arc; the echo's own
/// range within the pulse's support), w_lat cut at 2.5 σ_l as before, so T
/// = ceil(2.5 σ_l / (R h)) rows at the arc and fewer with depth (a table
/// of w per tap and bin). The linear split widens the profile by at most
/// h² / (8 σ_θ²) of the peak, σ_θ = σ_l / r in rad: 4 % for the deepest
/// bin of the paper's probe (σ_θ = 0.43 pitch at 139 mm), about the 2.5 σ
/// cut's own 4.4 %, well under it nearer the probe (test:
/// Rf.LateralProfileAcrossLinesIsTheBeamsGaussian). Work: the splat of
/// two rows per echo instead of the ~3.5 lines (7 near the probe) an echo
/// reaches, for a lateral sum per line and a grid of 5.6 MB per part (the
/// per-line bins were 1.3 MB) to clear. Measured (bench_sim, one core, load
/// 9 from other builds, medians of 5, both in one run): BM_RfFramePaper
/// 22.9 ms CPU against 27.1 ms with the per-line splat, BM_RfFrameFixedCost
/// 3.8 against 1.9 ms; the splat's time is its loads of the grid (perf),
/// not the number of its stores (unaligned 64-byte windows, 4 stores an
/// echo instead of 6, measured the same).
///
/// Parts (issue 16 item 3). A frame is always computed in kRfParts fixed
/// parts: part p takes the p-th half of the frame's scatterers in run
/// order (stage 1 into its own fine-angle grid); the runs go range band by
/// range band, so part 0 holds the nearer echoes and part 1 the deeper ones.
/// Each part records the bins its echoes reached (the rest of its grid is
/// zero), and a line's lateral sum reads, bin range by bin range, only the
/// grids that hold echoes there; the rows are cleared in those bins only.
/// The paper frame reads and clears about one grid's worth instead of two
/// (bins [0, 820) and [736, 1300) of 1304 with the probe at the initial pose,
/// [0, 1004) and [596, 1300) moved 15 mm and turned 0.15 rad); a frame
/// without echoes reads and clears nothing. Part p finishes the lines
/// part_lines(p). The partition does
/// not depend on the threads, so `palpa sim` may run the parts on the RF
/// thread and a helper (rf.threads: 2, runtime::RfPartSplit) or one after
/// the other (rf.threads: 1) and get the same frame bit for bit.

/// Attenuation and TGC. The round-trip attenuation at f0,
/// A(depth) = 10^(-α f0 2 depth / 20) with α = 0.5 dB/cm/MHz, is compensated
/// exactly by the time-gain compensation 1/A(depth), so the echo amplitude
/// after TGC does not depend on depth (the frequency downshift of the
/// attenuated spectrum is not modelled). Electronic noise enters before the
/// TGC: white Gaussian noise whose RMS after TGC is
///   σ_n(depth) = S 10^(-snr_db/20) A(snr_reference_depth_m) / A(depth),
/// S the expected speckle RMS (signal_rms_counts), so the SNR is snr_db at
/// the reference depth and falls with depth as on a real scanner. Noise
/// values come from a seeded table of two frames of N(0,1) samples read
/// from a random offset per frame. Output: int16 counts, rounded and saturated. Each frame
/// is synthesised for one pose (the ~25 ms of line-by-line acquisition is
/// not spread over the lines).
///
/// Expected speckle RMS (used for the int16 scale): for a scatterer density
/// ρ (1/m³) and E[a²] = 1, E[RF²] = ρ ∫ w_lat² ∫ w_el² ∫ env² cos² = ρ (σ_l
/// √π)(σ_e √π)(σ_ax √π / 2), σ_ax = σ_t c / 2.

#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "palpa/io/image.hpp"
#include "palpa/sim/contact.hpp"
#include "palpa/sim/scenario.hpp"

namespace palpa::sim {

/// Point scatterers, structure of arrays, phantom frame (m) and amplitude.
struct Scatterers {
  std::vector<float> x_m;
  std::vector<float> y_m;
  std::vector<float> z_m;
  std::vector<float> amplitude;
  [[nodiscard]] std::size_t size() const noexcept { return x_m.size(); }
  void push_back(const Eigen::Vector3d& p, double a) {
    x_m.push_back(static_cast<float>(p.x()));
    y_m.push_back(static_cast<float>(p.y()));
    z_m.push_back(static_cast<float>(p.z()));
    amplitude.push_back(static_cast<float>(a));
  }
};

/// Derived pulse quantities of RfParams (see the file comment).
struct PulseShape {
  double sigma_f_hz;   ///< spectral σ of the Gaussian pulse-echo spectrum
  double sigma_t_s;    ///< envelope σ
  double axial_fwhm_m; ///< -6 dB envelope width in depth, c/2 · 2 σ_t sqrt(2 ln 2)
};
[[nodiscard]] PulseShape pulse_shape(const RfParams& rf, double sound_speed_m_per_s) noexcept;

/// Largest relative ripple of the baseband cascade's sampling sum
/// (see BasebandPlan) the synthesis accepts.
inline constexpr double kBasebandRipple = 5e-4;
/// Sub-bin positions of the stage-1 kernel table (Q).
inline constexpr int kBasebandRows = 32;
/// Sub-lines per line pitch of the stage-1 grid (Q_l, see the file comment).
inline constexpr int kLateralSubLines = 4;

/// Derived grid of the baseband synthesis (see the file comment), in RF
/// samples unless named otherwise.
struct BasebandPlan {
  int decimation = 1;               ///< D: baseband bin spacing, samples
  int taps1 = 8;                    ///< stage-1 (splat) taps per echo and line: 8 or 16
  int rows = kBasebandRows;         ///< Q: sub-bin rows of the stage-1 table
  double sigma_samples = 0.0;       ///< σ = σ_t fs, the envelope
  double sigma1_samples = 0.0;      ///< σ1 = σ2 = σ / sqrt 2
  double r1_samples = 0.0;          ///< stage support R1 = pulse_support_sigmas σ1
  int reach_samples = 0;            ///< echoes within this of the image contribute
  int origin_samples = 0;           ///< P: bin j sits at sample D j - P
  int bins = 0;                     ///< J: baseband bins per line
  int q_min = 0;                    ///< first stage-2 tap offset, bins
  int taps2 = 0;                    ///< stage-2 taps per output phase
  int sub_lines = kLateralSubLines; ///< Q_l: grid rows per line pitch
  int lateral_half = 0;             ///< T: rows each side of a line the lateral sum takes (at the arc)
  int grid_rows = 0;                ///< (lines - 1) Q_l + 1 + 2 T: rows of the stage-1 grid
};
/// The plan for `rf` and `probe`. Throws ScenarioError if no decimation
/// meets kBasebandRipple with at most 16 stage-1 taps (a pulse shorter than
/// ~1.3 samples or longer than ~3 samples per tap).
[[nodiscard]] BasebandPlan baseband_plan(const RfParams& rf, const PulseShape& pulse,
                                         const ProbeParams& probe);

/// Parts a frame's synthesis is always split into (RfSimulator::synthesize_part):
/// a fixed partition, so a frame is the same on one thread or several.
inline constexpr int kRfParts = 2;

namespace detail {
/// Constants of one frame's scatterer kernels (rf.cpp): two 3x4 rigid
/// transforms and the FEM grid of the displacement.
struct ToProbeParams {
  float pl_M_ph[3][4];
  float cp_M_pl[3][4];
  float mx0, inv_hx, inv_hy;
  int nx, ny;
};
/// Beam, echo and baseband-grid constants of the echo kernel (rf.cpp).
struct EchoParams {
  float inv_2se2, r0, samples_per_m, cut_e, s_lo, s_hi, phase_per_sample, scale;
  float splat_origin, inv_decimation, decimation, rows; ///< stage-1 bins (see the file comment)
  float rows_per_rad,
      row_mid;  ///< stage-1 grid row of an angle: θ Q_l / pitch + mid (linear: of x, rows per m)
  int row_last; ///< last first row of an echo (grid_rows - 2)
  int window;   ///< bins of an echo's aligned stage-1 window (taps1 + 4)
};
} // namespace detail

/// io::ProbeGeometry of the scenario's probe (the RF frame header).
[[nodiscard]] io::ProbeGeometry probe_geometry(const ProbeParams& probe, const RfParams& rf);

class RfSimulator {
public:
  /// Allocates every buffer (the scatterers too); not real-time safe.
  explicit RfSimulator(const Scenario& sc);
  /// Replaces the scatterer field by a fixed list (tests; not real-time safe).
  void set_scatterers(Scatterers s);
  /// The scatterers of elevation cell `cell` of the field (realised if it
  /// is not resident; tests and diagnostics, allocates).
  [[nodiscard]] Scatterers cell_scatterers(int cell);

  /// An RF frame of the right size and geometry.
  [[nodiscard]] io::RfFrame make_frame() const;
  /// Scatterers the last frame went through (those of the cells its beam reaches).
  [[nodiscard]] std::size_t last_frame_scatterers() const noexcept;
  /// Field cells realised so far (a cell realised again after its eviction counts again).
  [[nodiscard]] long cells_realised() const noexcept { return cells_realised_; }
  /// Cells a beam needed beyond the pool (0 unless the plane is tilted very far out of elevation).
  [[nodiscard]] long cells_dropped() const noexcept { return cells_dropped_; }
  /// Pool slots (elevation cells resident at once).
  [[nodiscard]] int cell_slots() const noexcept { return slots_; }
  /// Speckle RMS in counts the int16 scale aims at
  /// (RfParams::signal_rms_counts).
  [[nodiscard]] double amplitude_scale() const noexcept { return amp_scale_; }
  /// The baseband grid this simulator synthesises on.
  [[nodiscard]] const BasebandPlan& baseband() const noexcept { return bb_; }

  /// Synthesises one frame with the probe at `ph_M_cp`, the tissue deformed
  /// by `solution` at the pose's indentation (no deformation if it is
  /// empty). Real-time safe: no allocation; `out` must come from
  /// make_frame(). Returns false (frame untouched) on a size mismatch or if
  /// the solution's mesh exceeds the workspace.
  [[nodiscard]] bool synthesize(const ContactSolution& solution, const Eigen::Isometry3d& ph_M_cp, double t_s,
                                std::uint64_t frame_id, io::RfFrame& out) noexcept;

  /// The same frame in its kRfParts parts, for several threads (issue 16
  /// item 3): prepare_frame() (the arguments of synthesize(); realises the
  /// cells the beam needs, on the calling thread), then splat_part(p) for
  /// every p < kRfParts, in any order or concurrently (part p takes the p-th
  /// half of the frame's scatterers, band by band, into its own baseband bins), then, once all
  /// are done, finish_part(p, out) for every p, in any order or
  /// concurrently (stage 2 of the lines part_lines(p): the sum of the
  /// parts' bins, interpolated, noise, int16). A part's arithmetic does not
  /// depend on the thread that runs it, so the frame is the same bit for
  /// bit on one thread or several. synthesize() runs them all in turn.
  /// Real-time safe; returns false as synthesize() does (then call neither).
  [[nodiscard]] bool prepare_frame(const ContactSolution& solution, const Eigen::Isometry3d& ph_M_cp,
                                   double t_s, std::uint64_t frame_id, io::RfFrame& out) noexcept;
  void splat_part(int part) noexcept;
  void finish_part(int part, io::RfFrame& out) noexcept;
  /// Lines [first, last) that finish_part(part) writes.
  struct LineRange {
    int first = 0;
    int last = 0;
  };
  [[nodiscard]] LineRange part_lines(int part) const noexcept;

private:
  Scenario sc_;
  PulseShape pulse_{};
  /// In-plane generation region of the field (initial section frame pl0).
  struct FieldRegion {
    Eigen::Isometry3d ph_M_pl0 = Eigen::Isometry3d::Identity();
    double x_lo = 0, x_hi = 0, y_hi = 0, r0 = 0, depth = 0, margin = 0, half_angle = 0;
    double rho = 0, max_ratio = 1, mean_per_cell = 0; ///< density (1/m³, at max_ratio), candidates per cell
    int cell_lo = 0, cell_hi = 0;                     ///< cells of the phantom, [lo, hi)
  };
  void plan_field();
  struct FieldPlace {
    double range_m;
    double line;
    bool inside;
    double key_fraction;
  };
  [[nodiscard]] static FieldPlace field_place(const ProbeParams& pr, const FieldRegion& f, double x,
                                              double y) noexcept;
  /// Fills pool slot `slot` with cell `cell` (no allocation).
  void realise_cell(int cell, int slot) noexcept;
  /// The slot holding `cell`, realising it in the least recently used slot if needed.
  [[nodiscard]] int slot_for(int cell) noexcept;

  FieldRegion field_{};
  bool explicit_ = false; ///< set_scatterers() was called: scat_ replaces the field
  int slots_ = 0;
  int slot_capacity_ = 0;
  std::vector<float> pool_x_, pool_y_, pool_z_, pool_a_; ///< slots x capacity, phantom frame
  std::vector<int> slot_cell_;
  std::vector<int> slot_count_;
  std::vector<std::uint64_t> slot_stamp_; ///< frame that last used the slot
  /// Elevation sub-slabs of a cell: a slot's scatterers are sorted by sub-slab first.
  static constexpr int kSubSlabs = 4;
  /// Sort key of a cell's scatterers (realise_cell): range band, sub-slab, scan-line bucket, range.
  static constexpr double kRangeBand_m = 0.004; ///< range band about pl0's arc centre
  static constexpr double kRangeBands = 64.0;   ///< bands in the key (deeper ones share the last)
  static constexpr double kBucketKeys = 512.0;  ///< scan-line buckets floor(θ / pitch) + 256 in the key
  /// (Range band, sub-slab) groups of the key, band-major.
  static constexpr int kKeyGroups = static_cast<int>(kRangeBands) * kSubSlabs;
  std::vector<int> slot_sub_; ///< slots x (kKeyGroups + 1): start of each (band, sub-slab) group in a slot
  /// A cell of the frame: its slot and the sub-slabs [sub_lo, sub_hi) its beam reaches.
  struct FrameCell {
    int slot = 0;
    int sub_lo = 0;
    int sub_hi = 0;
  };
  std::vector<FrameCell> frame_cells_; ///< cell_slots() entries
  std::vector<double> sort_key_;
  std::vector<std::uint32_t> sort_index_;
  std::vector<float> sort_tmp_;
  std::uint64_t frame_counter_ = 0;
  long cells_realised_ = 0;
  long cells_dropped_ = 0;
  Scatterers scat_; ///< the fixed list of set_scatterers, sorted by elevation cell, then (line, range)
  /// Elevation cells of the initial section frame (kElevationCell_m thick):
  /// cell c holds scatterers [cell_start_[c - cell_first_], cell_start_[c - cell_first_ + 1]).
  static constexpr double kElevationCell_m = 0.001;
  Eigen::Isometry3d pl0_M_ph_ = Eigen::Isometry3d::Identity();
  int cell_first_ = 0;
  std::vector<std::size_t> cell_start_{0};
  double amp_scale_ = 1.0;
  BasebandPlan bb_{};
  std::vector<float>
      splat_a_; ///< stage-1 rows 4 (Q+1) x 2 (taps1 + 4): (Re g, Im g) interleaved, aligned windows
  std::vector<float> lat_w_;     ///< (T + 1) x 2 bins: w_lat(r_j t h) of tap t, twice per bin (re, im)
  std::vector<int> lat_bins_;    ///< T + 1: bins j < lat_bins_[t] where tap t weighs (r_j t h <= 2.5 σ_l)
  std::vector<float> interp_re_; ///< stage-2 taps, D phases x taps2
  std::vector<float> interp_im_;
  static constexpr std::size_t block_ = 512; ///< scatterers per processing block
  /// The workspace of one part of a frame (splat_part, finish_part).
  struct Part {
    std::vector<float> b_x, b_y, b_z; ///< block: scatterer in cp
    std::vector<float> b_are, b_aim;  ///< block: complex amplitude
    std::vector<float> b_w0, b_w1;    ///< block: weights of grid rows m0, m0 + 1
    std::vector<int> b_col, b_row;    ///< block: first baseband bin, table row
    std::vector<int> b_grow;          ///< block: grid row m0 (-1: outside the image)
    std::vector<int> b_elem;          ///< block: first float of the scatterer's FEM element in u_elem_f_
    std::vector<float> b_ax, b_ay;    ///< block: its local coordinates in the element, [0, 1]
    std::vector<float> lateral;       ///< one line's lateral sum, complex interleaved
    std::vector<float> beta_re;       ///< one line's β, deinterleaved
    std::vector<float> beta_im;
    std::vector<float> phase_out; ///< one output phase of a line
    std::vector<float> line_out;
    std::size_t processed = 0; ///< scatterers this part went through in the last frame
    /// Bins [touched_lo, touched_hi) of the part's grid that may hold echoes
    /// (the rest is zero): those of its echoes since its rows were last cleared.
    int touched_lo = 0;
    int touched_hi = 0;
  };
  std::vector<Part> parts_; ///< kRfParts
  void process(Part& w, float* grid, const float* sx, const float* sy, const float* sz, const float* sa,
               std::size_t count) noexcept;
  [[nodiscard]] float* part_grid(int part) noexcept;
  /// Grid rows [first, last) that line k's lateral sum reads.
  [[nodiscard]] LineRange grid_rows_of(LineRange lines) const noexcept;
  /// kRfParts x grid_rows x 2 bins: each part's stage-1 grid, complex interleaved
  std::vector<float> grid_;
  std::size_t grid_off_ = 0; ///< floats before the first 32-byte aligned row
  // The frame prepare_frame() set up, read by the parts.
  struct Run {
    std::size_t first = 0; ///< index in the pool (or the explicit list)
    std::size_t count = 0;
    std::size_t before = 0; ///< scatterers of the frame's earlier runs
  };
  std::vector<Run> frame_runs_; ///< cell_slots() x kRangeBands + 1 entries, frame_run_count_ used
  int frame_run_count_ = 0;
  std::size_t frame_scatterers_ = 0; ///< the runs' scatterers: part p takes the p-th share, in run order
  /// Clears the rows [first, last) of each part's grid where it may hold echoes.
  void clear_rows(LineRange rows) noexcept;
  std::size_t noise_start_ = 0;
  detail::ToProbeParams to_probe_{};
  detail::EchoParams echo_{};
  std::vector<float> noise_table_;
  std::vector<float> noise_sigma_; ///< per sample, counts
  Eigen::VectorXd u_nodes_;        ///< FEM nodal displacement workspace (max mesh)
  std::vector<float> u_nodes_f_;   ///< the same in float
  std::vector<float> u_elem_f_;    ///< the same element-major, 8 floats per element (rf.cpp to_probe_frame)
  std::uint64_t rng_state_ = 0;
};

} // namespace palpa::sim
