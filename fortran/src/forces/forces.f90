!> Momentum and energy equations in the symmetric SPH form (thesis Eq. 12; Liu & Liu 2003
!> Eqs. 4.42-4.43 with Monaghan's artificial viscosity, Monaghan 1992 Eq. 4.1), and XSPH
!> (Monaghan 1989).
!>   dv_i/dt = - sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2 + Pi_ij) grad_i W_ij
!>   de_i/dt = 1/2 sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2 + Pi_ij) v_ij . grad_i W_ij
!>   Pi_ij = (-alpha c_ij mu_ij + beta mu_ij^2) / rho_ij  when v_ij . x_ij < 0, else 0,
!>   mu_ij = h_ij v_ij . x_ij / (r_ij^2 + eta^2 h_ij^2).
module forces
  use kinds, only: dp
  use pair_list, only: pair_list_t
  use particles, only: particles_t
  use case_type, only: sph_settings_t
  implicit none
  private
  public :: momentum_and_energy, xsph_velocity

contains

  subroutine momentum_and_energy(pairs, sph, p)
    type(pair_list_t), intent(in) :: pairs
    type(sph_settings_t), intent(in) :: sph
    type(particles_t), intent(inout) :: p
    integer :: i, j, k, dim
    real(dp) :: acc(3), de, x_ij(3), v_ij(3), vr, h_ij, mu, pi_ij, f, p_over_rho2_i, alpha, beta, eta2

    dim = p%dim
    alpha = sph%alpha
    beta = sph%beta
    eta2 = sph%eta**2
    x_ij = 0.0_dp
    v_ij = 0.0_dp
    !$omp parallel do default(none) shared(pairs, p, dim, alpha, beta, eta2) &
    !$omp private(i, j, k, acc, de, x_ij, v_ij, vr, h_ij, mu, pi_ij, f, p_over_rho2_i) schedule(static)
    do i = 1, p%n
      acc = 0.0_dp
      de = 0.0_dp
      p_over_rho2_i = p%p(i) / p%rho(i)**2
      do k = pairs%start(i), pairs%start(i + 1) - 1
        j = pairs%neighbour(k)
        x_ij(1:dim) = p%x(1:dim, i) - p%x(1:dim, j)
        v_ij(1:dim) = p%v(1:dim, i) - p%v(1:dim, j)
        vr = dot_product(v_ij(1:dim), x_ij(1:dim))
        pi_ij = 0.0_dp
        if (vr < 0.0_dp) then
          h_ij = 0.5_dp * (p%h(i) + p%h(j))
          mu = h_ij * vr / (dot_product(x_ij(1:dim), x_ij(1:dim)) + eta2 * h_ij * h_ij)
          pi_ij = (-alpha * 0.5_dp * (p%c(i) + p%c(j)) * mu + beta * mu * mu) / (0.5_dp * (p%rho(i) + p%rho(j)))
        end if
        f = p%mass(j) * (p_over_rho2_i + p%p(j) / p%rho(j)**2 + pi_ij)
        acc(1:dim) = acc(1:dim) - f * pairs%dwdx(1:dim, k)
        de = de + 0.5_dp * f * dot_product(v_ij(1:dim), pairs%dwdx(1:dim, k))
      end do
      p%a(1:dim, i) = acc(1:dim)
      p%de(i) = de
    end do
    !$omp end parallel do
  end subroutine momentum_and_energy

  !> dx_i/dt = v_i + epsilon sum_j m_j / rho_ij (v_j - v_i) W_ij  (Monaghan 1989).
  subroutine xsph_velocity(pairs, epsilon, p)
    type(pair_list_t), intent(in) :: pairs
    real(dp), intent(in) :: epsilon
    type(particles_t), intent(inout) :: p
    integer :: i, j, k, dim
    real(dp) :: correction(3)

    dim = p%dim
    !$omp parallel do default(none) shared(pairs, epsilon, p, dim) private(i, j, k, correction) &
    !$omp schedule(static)
    do i = 1, p%n
      correction = 0.0_dp
      do k = pairs%start(i), pairs%start(i + 1) - 1
        j = pairs%neighbour(k)
        correction(1:dim) = correction(1:dim) + p%mass(j) / (0.5_dp * (p%rho(i) + p%rho(j))) * &
          (p%v_half(1:dim, j) - p%v_half(1:dim, i)) * pairs%w(k)
      end do
      p%x_dot(1:dim, i) = p%v_half(1:dim, i) + epsilon * correction(1:dim)
    end do
    !$omp end parallel do
  end subroutine xsph_velocity

end module forces
