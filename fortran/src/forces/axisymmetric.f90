!> Axisymmetric rings (r, z): rho holds eta = 2 pi r rho, A_j = m_j / eta_j is a ring's cell
!> area and V_i = 2 pi r_i A_i its volume. The momentum equation is
!>   dv_i/dt = 2 pi sum_j m_j (r_j sigma_i + r_i sigma_j) / (eta_i eta_j) grad_i W_ij
!>             - 2 pi k_i sigma_thth,i / eta_i e_r
!> (images j' at their signed radius r_j'; k_i = p%hoop_factor, the radial first moment
!> sum_j A_j (r_j - r_i) dW_ij/dr_i of the planar sums, 1 with a gradient correction), the
!> continuum (1 / (rho r)) [div_rz(r sigma) - sigma_thth e_r] = div sigma / rho. The particle
!> pair force is antisymmetric and the energy rate books its work (half to each) and the hoop
!> work 2 pi k sigma_thth u_r / eta, so kinetic plus booked internal energy are conserved by
!> the particle sums. Across the axis the signed radius (exact for uniform states) is not
!> antisymmetric: the pairs (i, j') and (j, i') push alike instead of oppositely, so
!> momentum_and_energy books the whole work of such a pair's stress force into i's energy
!> rate. A uniform isotropic stress gives sum_j A_j (r_i + r_j) grad W - k e_r
!> = 2 r_i sum_j A_j grad W: no force wherever the planar lattice sum vanishes, also next to
!> the axis.
!> The strain rate (velocity_gradient) is the planar SPH gradient with the cell areas,
!> D_i = sum_j A_j (v_j - v_i) (x) grad_i W_ij, plus the hoop rate k_i u_r,i / r_i. The exact
!> adjoint of the pair bracket above would be the weights A_j r_j / r_i, but those are
!> negative for the axis images (-1 for a ring's own image, -3 for the next one's): with them
!> the axis column of a static column in a cylinder (tests/test_axisymmetric.py) rang
!> radially at ~1 m/s, its rings at +-30 kPa against 2 kPa of weight. With A_j the stress
!> power sum_i V_i sigma_i : D_i differs from the pair work by
!> 2 pi A_i A_j (r_j - r_i) (sigma_i - sigma_j) : (v_i - v_j) (x) grad_i W_ij per pair, a
!> product of three neighbour differences (nil for uniform stress or rigid motion).
!> Why r_j sigma_i + r_i sigma_j and not r_i sigma_i + r_j sigma_j (the adjoint of the
!> weights A_j): the radial force of the latter is
!> [sum_j A_j r_j sigma_j dW/dr - k sigma_i] / (rho r_i) + ..., a ring's own hoop stress against
!> its neighbours' stresses, so a stress difference between neighbours pushes with 1 / r. In the
!> lab silo (Krieg, tension cut-off) a ring at the axis whose pressure is cut to zero during
!> the settling rebound was pushed at k p / (rho r) ~ 200 m/s2 and the axis column went unstable
!> (rings at p = 0, 14 kPa elsewhere, the discharge stalled). Here the 1 / r part is the ring's
!> own k (sigma_rr - sigma_thth) / (rho r), the deviatoric hoop term of the earlier form
!> 2 pi r_i (planar sum of (sigma_i + sigma_j)) + (s_rr - s_thth) / r, whose pair force was
!> not antisymmetric (its power residual pi m_i m_j (r_i - r_j) (v_i + v_j) . B_ij grad W,
!> linear in the velocity itself, fed the energy growth of the axisymmetric Taylor bar).
!> The artificial viscosity (viscosity: pair_viscosity) is planar, weighted by the pair's mean radius. Its
!> radial part from (r_j - r_i) / 2, 2 pi q_i = 2 pi sum_j m_j Pi_ij (r_j - r_i) / (r_i + r_j)
!> dW_ij/dr_i, pulls rings toward the axis under a uniform Pi (about Pi k / (2 rho r)); the
!> viscous hoop stress viscous_q takes it back, but only as far as ring i's own hoop
!> compression accounts for each pair's radial approach (hoop_share) and only while it
!> resists the radial motion (q_i u_r,i < 0), its work -2 pi q_i u_r,i > 0 booked in de: it
!> can only dissipate, and a uniform compression gets no viscous force.
!> Stress storage (xx, yy, zz, ...) is (rr, zz, thth, ...).
module axisymmetric
  use kinds, only: dp
  use particles, only: particles_t
  implicit none
  private
  public :: add_hoop_terms, hoop_share

contains

  !> Ring i's hoop terms, once its pair sums are done: the factor 2 pi of the ring sums, the
  !> hoop stress force -2 pi k_i sigma_thth,i / eta_i e_r and its work, and the viscous hoop
  !> stress where it resists the radial motion.
  pure subroutine add_hoop_terms(i, p, acc, de, contact, viscous_q)
    integer, intent(in) :: i
    type(particles_t), intent(in) :: p
    real(dp), intent(inout) :: acc(3), de, contact(9)
    real(dp), intent(in) :: viscous_q
    real(dp), parameter :: two_pi = 2.0_dp * acos(-1.0_dp)
    real(dp) :: sigma_thth

    acc(1:2) = two_pi * acc(1:2)
    de = two_pi * de
    contact(1) = two_pi * contact(1)
    sigma_thth = -p%p(i)
    if (p%strength) sigma_thth = sigma_thth + p%stress(3, i)
    acc(1) = acc(1) - two_pi * p%hoop_factor(i) * sigma_thth / p%rho(i)
    de = de + two_pi * p%hoop_factor(i) * sigma_thth * p%v(1, i) / p%rho(i)
    ! the artificial viscosity's hoop stress (forces: add_pair), only while it resists the radial
    ! motion, so that its work (in de) is dissipated
    if (viscous_q * p%v(1, i) < 0.0_dp) then
      acc(1) = acc(1) + two_pi * viscous_q
      de = de - two_pi * viscous_q * p%v(1, i)
    end if
  end subroutine add_hoop_terms

  !> The share of a pair's radial approach rate that ring i's own hoop compression accounts for:
  !> min(1, (u_r,i / r_i) / (du_r / dr)) when both are negative, else 0. A pair's part of the
  !> viscous hoop stress is scaled by it: unscaled, it turned the shear-driven approach of pairs
  !> into a hoop stress resisting every convergence on the axis, and the lab silo's discharge
  !> stalled (0.057 kg out by 1 s against 0.28 kg without it).
  pure real(dp) function hoop_share(hoop_rate, du_r, dr) result(share)
    real(dp), intent(in) :: hoop_rate, du_r, dr

    share = 0.0_dp
    if (hoop_rate >= 0.0_dp .or. dr == 0.0_dp) return
    if (du_r / dr >= 0.0_dp) return
    share = min(1.0_dp, hoop_rate / (du_r / dr))
  end function hoop_share

end module axisymmetric
