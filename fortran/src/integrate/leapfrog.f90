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

  subroutine predict(p, dt_previous, integrate_density)
    type(particles_t), intent(inout) :: p
    real(dp), intent(in) :: dt_previous
    logical, intent(in) :: integrate_density
    integer :: i
    real(dp) :: half
    logical :: volumetric, granular

    half = 0.5_dp * dt_previous
    volumetric = size(p%volume_strain) > 0
    granular = volumetric
    !$omp parallel do default(none) shared(p, half, integrate_density, volumetric, granular) private(i) schedule(static) &
    !$omp if(p%n >= parallel_light)
    do i = 1, p%n
      if (p%ptype(i) /= type_fixed) p%v(:, i) = p%v_half(:, i) + half * p%a(:, i)
      p%e(i) = p%e_half(i) + half * p%de(i)
      if (integrate_density) p%rho(i) = advanced_density(p%rho_half(i), p%rho(i), half * p%drho(i), granular)
      if (p%strength) p%stress(:, i) = p%stress_half(:, i) + half * p%stress_rate(:, i)
      if (volumetric) p%volume_strain(i) = p%volume_strain_half(i) + half * p%volume_strain_rate(i)
    end do
    !$omp end parallel do
  end subroutine predict

  subroutine kick(p, dt_previous, dt, integrate_density)
    type(particles_t), intent(inout) :: p
    real(dp), intent(in) :: dt_previous, dt
    logical, intent(in) :: integrate_density
    integer :: i
    real(dp) :: span
    logical :: volumetric, granular   ! granular: the case has Drucker-Prager or Krieg material

    span = 0.5_dp * (dt_previous + dt)
    volumetric = size(p%volume_strain) > 0
    granular = volumetric
    !$omp parallel do default(none) shared(p, span, integrate_density, volumetric, granular) private(i) schedule(static) &
    !$omp if(p%n >= parallel_light)
    do i = 1, p%n
      if (p%ptype(i) /= type_fixed) p%v_half(:, i) = p%v_half(:, i) + span * p%a(:, i)
      p%e_half(i) = p%e_half(i) + span * p%de(i)
      if (integrate_density) p%rho_half(i) = advanced_density(p%rho_half(i), p%rho(i), span * p%drho(i), granular)
      if (p%strength) p%stress_half(:, i) = p%stress_half(:, i) + span * p%stress_rate(:, i)
      if (volumetric) p%volume_strain_half(i) = p%volume_strain_half(i) + span * p%volume_strain_rate(i)
    end do
    !$omp end parallel do
  end subroutine kick

  !> rho_start + change; for granular materials, if that loses more than half of rho_rate (the
  !> density the rate was evaluated with), rho_start exp(change / rho_rate) instead, the same to
  !> first order but never negative: a grain torn away from its neighbours (a loosening stream at
  !> an outlet's edge) may expand that fast. For other materials a density that goes negative is
  !> what betrays a time step past the stable limit, so it is left to be detected.
  elemental real(dp) function advanced_density(rho_start, rho_rate, change, granular) result(rho)
    real(dp), intent(in) :: rho_start, rho_rate, change
    logical, intent(in) :: granular

    if (.not. granular .or. change >= -0.5_dp * rho_rate) then
      rho = rho_start + change
    else
      rho = rho_start * exp(change / rho_rate)
    end if
  end function advanced_density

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
