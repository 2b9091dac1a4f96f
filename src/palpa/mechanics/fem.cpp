#include "palpa/mechanics/fem.hpp"

#include <Eigen/LU>
#include <Eigen/SparseCholesky>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace palpa::mechanics {
namespace {

// 2x2 Gauss-Legendre points on [-1, 1] (weights 1).
constexpr double gauss_2 = 0.57735026918962576451; // 1/sqrt(3)
// Natural coordinates of the four Q4 nodes in element order.
constexpr double node_xi[4] = {-1.0, 1.0, 1.0, -1.0};
constexpr double node_eta[4] = {-1.0, -1.0, 1.0, 1.0};

/// Strain-displacement matrix B (3 x 8) of an hx x hy rectangle at (xi, eta).
Eigen::Matrix<double, 3, 8> b_matrix(double hx, double hy, double xi, double eta) {
  Eigen::Matrix<double, 3, 8> b = Eigen::Matrix<double, 3, 8>::Zero();
  for (Eigen::Index a = 0; a < 4; ++a) {
    // dN_a/dx = dN_a/dxi * dxi/dx with dxi/dx = 2/hx (rectangle).
    const double dndx = 0.25 * node_xi[a] * (1.0 + node_eta[a] * eta) * 2.0 / hx;
    const double dndy = 0.25 * node_eta[a] * (1.0 + node_xi[a] * xi) * 2.0 / hy;
    b(0, 2 * a) = dndx;     // εxx = ∂ux/∂x
    b(1, 2 * a + 1) = dndy; // εyy = ∂uy/∂y
    b(2, 2 * a) = dndy;     // γxy = ∂ux/∂y + ∂uy/∂x
    b(2, 2 * a + 1) = dndx;
  }
  return b;
}

/// Element (ex, ey) containing (x, y), clamped, and its natural coordinates.
void locate(const Mesh& m, double x, double y, int& ex, int& ey, double& xi, double& eta) {
  const double fx = (x - m.x0_m) / m.hx();
  const double fy = y / m.hy();
  ex = std::clamp(static_cast<int>(std::floor(fx)), 0, m.nx - 1);
  ey = std::clamp(static_cast<int>(std::floor(fy)), 0, m.ny - 1);
  xi = std::clamp(2.0 * (fx - ex) - 1.0, -1.0, 1.0);
  eta = std::clamp(2.0 * (fy - ey) - 1.0, -1.0, 1.0);
}

} // namespace

Mesh make_mesh(double x0_m, double width_m, double depth_m, double element_size_m) {
  if (!(width_m > 0.0) || !(depth_m > 0.0) || !(element_size_m > 0.0)) {
    throw std::invalid_argument(fmt::format("make_mesh: width {} m, depth {} m and element size {} m "
                                            "must be positive",
                                            width_m, depth_m, element_size_m));
  }
  Mesh m;
  m.x0_m = x0_m;
  m.width_m = width_m;
  m.depth_m = depth_m;
  m.nx = std::max(1, static_cast<int>(std::lround(width_m / element_size_m)));
  m.ny = std::max(1, static_cast<int>(std::lround(depth_m / element_size_m)));
  return m;
}

Matrix8 q4_unit_stiffness(double hx, double hy, double nu, bool selective) {
  const double lambda = nu / ((1.0 + nu) * (1.0 - 2.0 * nu)); // λ for E = 1
  const double mu = 1.0 / (2.0 * (1.0 + nu));                 // μ for E = 1
  Eigen::Matrix3d d_mu = Eigen::Matrix3d::Zero();             // μ diag(2, 2, 1)
  d_mu(0, 0) = 2.0 * mu;
  d_mu(1, 1) = 2.0 * mu;
  d_mu(2, 2) = mu;
  Eigen::Matrix3d d_lambda = Eigen::Matrix3d::Zero(); // λ m mᵀ
  d_lambda.topLeftCorner<2, 2>().setConstant(lambda);
  const double det_j = 0.25 * hx * hy; // |J| of the rectangle map

  Matrix8 k = Matrix8::Zero();
  for (const double xi : {-gauss_2, gauss_2}) {
    for (const double eta : {-gauss_2, gauss_2}) {
      const auto b = b_matrix(hx, hy, xi, eta);
      // Deviatoric/shear term, full 2x2 quadrature.
      k.noalias() += b.transpose() * d_mu * b * det_j;
      if (!selective) { // volumetric term with full quadrature (locks)
        k.noalias() += b.transpose() * d_lambda * b * det_j;
      }
    }
  }
  if (selective) { // volumetric term, one-point rule (weight 4) at the centre
    const auto b0 = b_matrix(hx, hy, 0.0, 0.0);
    k.noalias() += b0.transpose() * d_lambda * b0 * (4.0 * det_j);
  }
  return k;
}

Eigen::Matrix<int, 8, 1> element_dofs(const Mesh& m, int ex, int ey) noexcept {
  const int n[4] = {m.node(ex, ey), m.node(ex + 1, ey), m.node(ex + 1, ey + 1), m.node(ex, ey + 1)};
  Eigen::Matrix<int, 8, 1> d;
  for (Eigen::Index a = 0; a < 4; ++a) {
    d[2 * a] = 2 * n[a];
    d[2 * a + 1] = 2 * n[a] + 1;
  }
  return d;
}

SparseMatrix assemble_stiffness(const Mesh& m, std::span<const double> modulus_pa, double nu,
                                bool selective) {
  if (modulus_pa.size() != static_cast<std::size_t>(m.elements())) {
    throw std::invalid_argument(
        fmt::format("assemble_stiffness: {} moduli for {} elements", modulus_pa.size(), m.elements()));
  }
  const Matrix8 ku = q4_unit_stiffness(m.hx(), m.hy(), nu, selective);
  std::vector<Eigen::Triplet<double>> t;
  t.reserve(static_cast<std::size_t>(m.elements()) * 64);
  for (int ey = 0; ey < m.ny; ++ey) {
    for (int ex = 0; ex < m.nx; ++ex) {
      const double e = modulus_pa[static_cast<std::size_t>(ey) * static_cast<std::size_t>(m.nx) +
                                  static_cast<std::size_t>(ex)];
      const auto d = element_dofs(m, ex, ey);
      for (int a = 0; a < 8; ++a) {
        for (int b = 0; b < 8; ++b) {
          t.emplace_back(d[a], d[b], e * ku(a, b)); // K_e = E_e K_unit
        }
      }
    }
  }
  SparseMatrix k(m.dofs(), m.dofs());
  k.setFromTriplets(t.begin(), t.end());
  return k;
}

DirichletSolution solve_dirichlet(const SparseMatrix& k, const Eigen::VectorXd& f,
                                  std::span<const int> fixed_dofs, std::span<const double> fixed_values_m) {
  const int n = static_cast<int>(k.rows());
  if (fixed_dofs.size() != fixed_values_m.size() || f.size() != n) {
    throw std::invalid_argument("solve_dirichlet: sizes of K, f, fixed dofs and values differ");
  }
  // Map every dof to its index among the free dofs (-1 if prescribed).
  std::vector<int> free_index(static_cast<std::size_t>(n), 0);
  Eigen::VectorXd u = Eigen::VectorXd::Zero(n);
  for (std::size_t k_i = 0; k_i < fixed_dofs.size(); ++k_i) {
    free_index[static_cast<std::size_t>(fixed_dofs[k_i])] = -1;
    u[fixed_dofs[k_i]] = fixed_values_m[k_i];
  }
  int nf = 0;
  for (auto& fi : free_index) {
    fi = fi < 0 ? -1 : nf++;
  }
  // K_ff u_f = f_f - K_fp u_p.
  std::vector<Eigen::Triplet<double>> t;
  Eigen::VectorXd rhs(nf);
  for (int i = 0; i < n; ++i) {
    if (free_index[static_cast<std::size_t>(i)] >= 0) {
      rhs[free_index[static_cast<std::size_t>(i)]] = f[i];
    }
  }
  for (int col = 0; col < n; ++col) {
    const int fc = free_index[static_cast<std::size_t>(col)];
    for (SparseMatrix::InnerIterator it(k, col); it; ++it) {
      const int fr = free_index[static_cast<std::size_t>(it.row())];
      if (fr < 0) {
        continue;
      }
      if (fc >= 0) {
        t.emplace_back(fr, fc, it.value());
      } else {
        rhs[fr] -= it.value() * u[col];
      }
    }
  }
  SparseMatrix kff(nf, nf);
  kff.setFromTriplets(t.begin(), t.end());
  Eigen::SimplicialLDLT<SparseMatrix> ldlt(kff);
  if (ldlt.info() != Eigen::Success) {
    throw std::runtime_error("solve_dirichlet: K_ff is singular (rigid-body mode not fixed?)");
  }
  const Eigen::VectorXd uf = ldlt.solve(rhs);
  for (int i = 0; i < n; ++i) {
    if (free_index[static_cast<std::size_t>(i)] >= 0) {
      u[i] = uf[free_index[static_cast<std::size_t>(i)]];
    }
  }
  DirichletSolution s;
  s.reaction = k * u - f;
  s.u = std::move(u);
  return s;
}

namespace {
// The element holding (x, y), the point's local coordinates in it, and the
// element's 8 nodal displacements (x then y of each node).
struct ElementAt {
  double xi = 0.0;
  double eta = 0.0;
  Eigen::Matrix<double, 8, 1> ue;
};
ElementAt element_at(const Mesh& m, const Eigen::VectorXd& u, double x, double y) noexcept {
  ElementAt e;
  int ex = 0;
  int ey = 0;
  locate(m, x, y, ex, ey, e.xi, e.eta);
  const auto d = element_dofs(m, ex, ey);
  for (int a = 0; a < 8; ++a) {
    e.ue[a] = u[d[a]];
  }
  return e;
}
} // namespace

Eigen::Vector3d strain_at(const Mesh& m, const Eigen::VectorXd& u, double x, double y) noexcept {
  const ElementAt e = element_at(m, u, x, y);
  return b_matrix(m.hx(), m.hy(), e.xi, e.eta) * e.ue;
}

Eigen::Matrix2d displacement_gradient_at(const Mesh& m, const Eigen::VectorXd& u, double x,
                                         double y) noexcept {
  const ElementAt e = element_at(m, u, x, y);
  Eigen::Matrix2d g = Eigen::Matrix2d::Zero();
  for (Eigen::Index a = 0; a < 4; ++a) {
    // ∂N_a/∂x, ∂N_a/∂y of the rectangle (as in b_matrix).
    const double dndx = 0.25 * node_xi[a] * (1.0 + node_eta[a] * e.eta) * 2.0 / m.hx();
    const double dndy = 0.25 * node_eta[a] * (1.0 + node_xi[a] * e.xi) * 2.0 / m.hy();
    g(0, 0) += dndx * e.ue[2 * a];
    g(0, 1) += dndy * e.ue[2 * a];
    g(1, 0) += dndx * e.ue[2 * a + 1];
    g(1, 1) += dndy * e.ue[2 * a + 1];
  }
  return g;
}

MaterialPoint material_point(const Mesh& m, const Eigen::VectorXd& u, double x, double y,
                             int iterations) noexcept {
  return material_point(m, u, x, y, Eigen::Vector2d(x, y), iterations);
}

MaterialPoint material_point(const Mesh& m, const Eigen::VectorXd& u, double x, double y,
                             const Eigen::Vector2d& start, int iterations) noexcept {
  MaterialPoint mp;
  const Eigen::Vector2d spatial(x, y);
  mp.x_ref = start;
  for (int k = 0; k < iterations; ++k) {
    mp.x_ref = spatial - displacement_at(m, u, mp.x_ref.x(), mp.x_ref.y()); // X = x - u(X)
  }
  const Eigen::Matrix2d f =
      Eigen::Matrix2d::Identity() + displacement_gradient_at(m, u, mp.x_ref.x(), mp.x_ref.y());
  mp.f_inv = f.inverse();
  return mp;
}

Eigen::Vector2d displacement_at(const Mesh& m, const Eigen::VectorXd& u, double x, double y) noexcept {
  const ElementAt e = element_at(m, u, x, y);
  Eigen::Vector2d r = Eigen::Vector2d::Zero();
  for (Eigen::Index a = 0; a < 4; ++a) {
    const double na = 0.25 * (1.0 + node_xi[a] * e.xi) * (1.0 + node_eta[a] * e.eta); // N_a
    r.x() += na * e.ue[2 * a];
    r.y() += na * e.ue[2 * a + 1];
  }
  return r;
}

} // namespace palpa::mechanics
