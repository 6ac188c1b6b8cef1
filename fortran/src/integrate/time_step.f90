!> Time step control and the checks that stop a failing run with a clear message.
module time_step
  use, intrinsic :: ieee_arithmetic, only: ieee_is_finite
  use kinds, only: dp
  use parallel_config, only: parallel_light, parallel_pairs
  use particles, only: particles_t, type_virtual, type_fixed
  use strings, only: to_text
  implicit none
  private
  public :: cfl_time_step, find_non_finite, find_runaway

contains

  !> dt = C_cfl min_i min( h_i / (c_i + |v_i|), sqrt(h_i / |a_i|) )  (Monaghan 1992; thesis,
  !> time step of the explicit scheme). Returns huge() when nothing limits the step.
  real(dp) function cfl_time_step(p, cfl) result(dt)
    type(particles_t), intent(in) :: p
    real(dp), intent(in) :: cfl
    integer :: i
    real(dp) :: speed, accel, limit

    limit = huge(1.0_dp)
    !$omp parallel do default(none) shared(p) private(i, speed, accel) reduction(min:limit) schedule(static) if(p%n >= parallel_light)
    do i = 1, p%n
      speed = p%c(i) + sqrt(sum(p%v(:, i)**2))
      if (speed > 0.0_dp) limit = min(limit, p%h(i) / speed)
      accel = sqrt(sum(p%a(:, i)**2))
      if (accel > 0.0_dp) limit = min(limit, sqrt(p%h(i) / accel))
    end do
    !$omp end parallel do
    dt = limit
    if (limit < huge(1.0_dp)) dt = cfl * limit
  end function cfl_time_step

  !> First non-finite value, as 'particle <id> field <name> = <value>'; '' if all are finite.
  !> Checked in index order so the report does not depend on the thread count.
  function find_non_finite(p) result(report)
    type(particles_t), intent(in) :: p
    character(len=:), allocatable :: report
    integer :: i

    report = ''
    do i = 1, p%n
      if (.not. all(ieee_is_finite(p%x(:, i)))) then
        report = describe(p, i, 'x', p%x(:, i))
      else if (.not. all(ieee_is_finite(p%v(:, i)))) then
        report = describe(p, i, 'v', p%v(:, i))
      else if (.not. all(ieee_is_finite(p%a(:, i)))) then
        report = describe(p, i, 'acceleration', p%a(:, i))
      else if (.not. ieee_is_finite(p%rho(i)) .or. p%rho(i) <= 0.0_dp) then
        report = describe(p, i, 'rho', [p%rho(i)])
      else if (.not. ieee_is_finite(p%p(i))) then
        report = describe(p, i, 'p', [p%p(i)])
      else if (.not. ieee_is_finite(p%e(i))) then
        report = describe(p, i, 'e', [p%e(i)])
      else if (.not. ieee_is_finite(p%de(i))) then
        report = describe(p, i, 'de/dt', [p%de(i)])
      end if
      if (len(report) > 0) return
    end do
  end function find_non_finite

  !> Granular cases (Drucker-Prager, Krieg): the first material particle (index order) that a
  !> step of dt carries further than its smoothing length, as 'particle <id> moved <d> m in one
  !> step, ...' (by x_dot when use_x_dot, XSPH; else v_half); '' if none. Their densities are
  !> floored (leapfrog:density_floor), so a fixed step past the stable limit no longer ends in a
  !> negative or non-finite density: the particles fly apart at kilometres per second with
  !> finite values. The CFL step keeps every move below cfl h, far
  !> from this. Other materials are left to their densities (a gas run with summation density
  !> may take such steps and survive, tests/test_run_failures.py).
  function find_runaway(p, dt, use_x_dot) result(report)
    type(particles_t), intent(in) :: p
    real(dp), intent(in) :: dt
    logical, intent(in) :: use_x_dot
    character(len=:), allocatable :: report
    character(len=32) :: moved_text
    real(dp) :: moved
    integer :: i

    report = ''
    if (.not. p%volumetric) return
    do i = 1, p%n
      if (p%ptype(i) == type_virtual .or. p%ptype(i) == type_fixed) cycle   ! prescribed motion
      if (use_x_dot) then
        moved = dt * norm2(p%x_dot(1:p%dim, i))
      else
        moved = dt * norm2(p%v_half(1:p%dim, i))
      end if
      if (moved > p%h(i)) then
        write (moved_text, '(es10.3)') moved
        report = 'particle ' // to_text(p%id(i)) // ' moved ' // trim(adjustl(moved_text)) // &
          ' m in one step, more than its smoothing length ' // to_text(p%h(i)) // ' m: the time step is ' // &
          'past the stable limit'
        return
      end if
    end do
  end function find_runaway

  function describe(p, i, field, values) result(text)
    type(particles_t), intent(in) :: p
    integer, intent(in) :: i
    character(len=*), intent(in) :: field
    real(dp), intent(in) :: values(:)
    character(len=:), allocatable :: text
    character(len=64) :: buffer
    integer :: k

    text = 'particle ' // to_text(p%id(i)) // ' field ' // field // ' ='
    do k = 1, size(values)
      write (buffer, '(g0)') values(k)
      text = text // ' ' // trim(adjustl(buffer))
    end do
  end function describe

end module time_step
