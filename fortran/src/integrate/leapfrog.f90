!> The leapfrog of the Liu & Liu (2003) code, written for a variable time step.
!> Each step evaluates the rates at t_n with velocities predicted from the half step,
!>   v_n = v_{n-1/2} + dt_{n-1}/2 a_{n-1}        (predict)
!> then kicks and drifts
!>   v_{n+1/2} = v_{n-1/2} + (dt_{n-1} + dt_n)/2 a_n,   x_{n+1} = x_n + dt_n v_{n+1/2}.
!> With a fixed step this is exactly the Liu & Liu scheme (first step: v_{1/2} = v_0 + dt/2 a_0).
!> Energy, the deviatoric stress, and density when it is integrated (continuity), follow the same
!> pattern. Fixed (clamped) particles keep zero velocity. The caller returns the predicted and
!> the kicked stress to the yield surface after each of these stages.
module leapfrog
  use kinds, only: dp
  use parallel_config, only: parallel_light, parallel_pairs
  use particles, only: particles_t, type_fixed
  implicit none
  private
  public :: start_leapfrog, predict, kick, drift

contains

  !> Half-step state = initial state; no rates yet.
  subroutine start_leapfrog(p)
    type(particles_t), intent(inout) :: p

    p%v_half = p%v
    p%e_half = p%e
    p%rho_half = p%rho
    p%a = 0.0_dp
    p%de = 0.0_dp
    p%drho = 0.0_dp
    if (p%strength) then
      p%stress_half = p%stress
      p%stress_rate = 0.0_dp
    end if
    p%volume_strain_half = p%volume_strain
    p%volume_strain_rate = 0.0_dp
  end subroutine start_leapfrog

  !> self_weight: W(0, h = 1) of the case's kernel in the planar or spatial dimension of the
  !> density sums (density_floor).
  subroutine predict(p, dt_previous, integrate_density, self_weight)
    type(particles_t), intent(inout) :: p
    real(dp), intent(in) :: dt_previous, self_weight
    logical, intent(in) :: integrate_density
    integer :: i
    real(dp) :: half
    logical :: volumetric, granular

    half = 0.5_dp * dt_previous
    volumetric = p%volumetric
    granular = volumetric
    !$omp parallel do default(none) shared(p, half, integrate_density, volumetric, granular, self_weight) private(i) &
    !$omp schedule(static) if(p%n >= parallel_light)
    do i = 1, p%n
      if (p%ptype(i) /= type_fixed) p%v(:, i) = p%v_half(:, i) + half * p%a(:, i)
      p%e(i) = p%e_half(i) + half * p%de(i)
      if (integrate_density) p%rho(i) = advanced_density(p%rho_half(i), p%rho(i), half * p%drho(i), granular, &
        density_floor(p, i, self_weight))
      if (p%strength) p%stress(:, i) = p%stress_half(:, i) + half * p%stress_rate(:, i)
      if (volumetric) p%volume_strain(i) = p%volume_strain_half(i) + half * p%volume_strain_rate(i)
    end do
    !$omp end parallel do
  end subroutine predict

  subroutine kick(p, dt_previous, dt, integrate_density, self_weight)
    type(particles_t), intent(inout) :: p
    real(dp), intent(in) :: dt_previous, dt, self_weight
    logical, intent(in) :: integrate_density
    integer :: i
    real(dp) :: span
    logical :: volumetric, granular   ! granular: the case has Drucker-Prager or Krieg material

    span = 0.5_dp * (dt_previous + dt)
    volumetric = p%volumetric
    granular = volumetric
    !$omp parallel do default(none) shared(p, span, integrate_density, volumetric, granular, self_weight) private(i) &
    !$omp schedule(static) if(p%n >= parallel_light)
    do i = 1, p%n
      if (p%ptype(i) /= type_fixed) p%v_half(:, i) = p%v_half(:, i) + span * p%a(:, i)
      p%e_half(i) = p%e_half(i) + span * p%de(i)
      if (integrate_density) p%rho_half(i) = advanced_density(p%rho_half(i), p%rho(i), span * p%drho(i), granular, &
        density_floor(p, i, self_weight))
      if (p%strength) p%stress_half(:, i) = p%stress_half(:, i) + span * p%stress_rate(:, i)
      if (volumetric) p%volume_strain_half(i) = p%volume_strain_half(i) + span * p%volume_strain_rate(i)
    end do
    !$omp end parallel do
  end subroutine kick

  !> rho_start + change; for granular materials, if that loses more than half of rho_rate (the
  !> density the rate was evaluated with), rho_start exp(change / rho_rate) instead, the same to
  !> first order but never negative: a grain torn away from its neighbours (a loosening stream at
  !> an outlet's edge) may expand that fast. Granular densities are also kept at or above floor
  !> (density_floor). For other materials a density that goes negative is what betrays a time
  !> step past the stable limit, so it is left to be detected.
  elemental real(dp) function advanced_density(rho_start, rho_rate, change, granular, floor) result(rho)
    real(dp), intent(in) :: rho_start, rho_rate, change, floor
    logical, intent(in) :: granular

    if (.not. granular .or. change >= -0.5_dp * rho_rate) then
      rho = rho_start + change
    else
      rho = rho_start * exp(change / rho_rate)
    end if
    if (granular) rho = max(rho, floor)
  end function advanced_density

  !> The least density a granular particle keeps: its own share of the summation density,
  !> m_i W(0, h_i), what the sum gives a particle with no neighbour left (0.32 rho_0 for the
  !> cubic spline in 2D at h = 1.2 dx; rings: eta, from the planar kernel). A grain in a loosening
  !> stream whose neighbours also loosen has its continuity rate weighted by their cell areas
  !> m_j / eta_j, which grow as their densities fall: in the silo's outlet stream a ring next to
  !> the axis went from 27 to 2e-4 kg/m3 in 18 steps and its acceleration then was NaN.
  !> Its stress is nil by then (the tension cut-off), so the floor only bounds its weight in the
  !> neighbours' sums.
  pure real(dp) function density_floor(p, i, self_weight) result(floor)
    type(particles_t), intent(in) :: p
    integer, intent(in) :: i
    real(dp), intent(in) :: self_weight

    floor = 0.0_dp
    if (self_weight > 0.0_dp) floor = self_weight * p%mass(i) / p%h(i)**p%dim
  end function density_floor

  !> x_{n+1} = x_n + dt * x_dot, with x_dot = v_{n+1/2} or its XSPH-smoothed form.
  subroutine drift(p, dt, use_x_dot)
    type(particles_t), intent(inout) :: p
    real(dp), intent(in) :: dt
    logical, intent(in) :: use_x_dot
    integer :: i

    !$omp parallel do default(none) shared(p, dt, use_x_dot) private(i) schedule(static) if(p%n >= parallel_light)
    do i = 1, p%n
      if (use_x_dot) then
        p%x(:, i) = p%x(:, i) + dt * p%x_dot(:, i)
      else
        p%x(:, i) = p%x(:, i) + dt * p%v_half(:, i)
      end if
    end do
    !$omp end parallel do
  end subroutine drift

end module leapfrog
