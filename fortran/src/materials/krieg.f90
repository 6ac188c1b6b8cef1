!> The Krieg soil/concrete model as the thesis uses it for iron ore pellets (Papers A and C;
!> Krieg 1972; the LS-DYNA soil-and-foam form), as a pure point update:
!> - pressure from a piecewise-linear loading curve p(eps_v) of the compressive volumetric strain
!>   eps_v = -ln(V/V0) = ln(rho/rho0). The largest eps_v reached is history: at or beyond it the
!>   state follows the curve (extrapolated with its last slope); below it the material unloads
!>   and reloads elastically with the unloading bulk modulus K;
!> - yield J2 = a0 + a1 p + a2 p^2 (p positive in compression), the deviator scaled radially back
!>   onto it, and no strength where the polynomial is not positive;
!> - tension cut-off: below p_cut, p = p_cut and the deviator is zeroed.
!> The deviator itself follows the Jaumann rate with the shear modulus G (stress_tensor).
module krieg
  use kinds, only: dp
  use errors, only: error_t, fatal_error, status_case_error
  use strings, only: to_text
  use stress_tensor, only: second_invariant, von_mises_stress
  use group_reader, only: group_reader_t, check_parameters_for, check_table, given, entry_line, where
  use material_traits, only: material_traits_t
  implicit none
  private
  public :: krieg_pressure, krieg_return, krieg_settings_t, read_krieg, krieg_update, krieg_traits, krieg_parameters

  !> J2 yield a0 + a1 p + a2 p^2, or a tabulated von Mises yield stress against p; the loading
  !> curve p(eps_v); the tension cut-off
  type :: krieg_settings_t
    real(dp) :: yield_a0 = 0.0_dp, yield_a1 = 0.0_dp, yield_a2 = 0.0_dp
    real(dp), allocatable :: yield_pressure(:), yield_curve(:)
    real(dp), allocatable :: loading_strain(:), loading_pressure(:)
    real(dp) :: pressure_cutoff = 0.0_dp
  end type krieg_settings_t

  type(material_traits_t), parameter :: krieg_traits = material_traits_t(name='krieg', strength=.true., &
    volumetric=.true., granular=.true., loading_curve=.true., n_history=1, plastic=.true.)

  !> The parameters of the model besides the elastic constants and the granular separation.
  character(len=24), parameter :: krieg_parameters(8) = [character(len=24) :: 'yield_a0', 'yield_a1', &
    'yield_a2', 'yield_pressure', 'yield_curve', 'loading_strain', 'loading_pressure', 'pressure_cutoff']

contains

  !> Loading curve and yield surface of the Krieg model, checked for physical sense.
  subroutine read_krieg(context, settings, error)
    type(group_reader_t), intent(inout) :: context
    type(krieg_settings_t), intent(out) :: settings
    type(error_t), allocatable, intent(out) :: error
    real(dp) :: p_top, j2

    call check_parameters_for(context, "model 'krieg'", [character(len=16) :: 'loading_strain', &
      'loading_pressure'], [character(len=16) ::], error)
    if (allocated(error)) return
    call context%get('loading_strain', settings%loading_strain, error)
    call context%get('loading_pressure', settings%loading_pressure, error)
    if (allocated(error)) return
    call check_table(context, 'loading_strain', settings%loading_strain, 'loading_pressure', &
      settings%loading_pressure, .true., error)
    if (allocated(error)) return
    if (settings%loading_strain(1) < 0.0_dp .or. settings%loading_pressure(1) < 0.0_dp) then
      call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'loading_strain')) // &
        '&material: the loading curve must start at a strain and pressure >= 0 (compression positive)')
      return
    end if
    call context%get('pressure_cutoff', settings%pressure_cutoff, error)
    if (allocated(error)) return
    if (given(context, 'yield_pressure') .or. given(context, 'yield_curve')) then
      call check_parameters_for(context, 'a tabulated yield stress', [character(len=16) :: 'yield_pressure', &
        'yield_curve'], [character(len=16) :: 'yield_a0', 'yield_a1', 'yield_a2'], error)
      if (allocated(error)) return
      call context%get('yield_pressure', settings%yield_pressure, error)
      call context%get('yield_curve', settings%yield_curve, error)
      if (allocated(error)) return
      call check_table(context, 'yield_pressure', settings%yield_pressure, 'yield_curve', settings%yield_curve, &
        .false., error)
      if (allocated(error)) return
      if (any(settings%yield_curve < 0.0_dp)) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'yield_curve')) // &
          '&material: yield_curve must not be negative')
        return
      end if
    else
      call check_parameters_for(context, "model 'krieg'", [character(len=16) :: 'yield_a0'], &
        [character(len=16) ::], error)
      if (allocated(error)) return
      call context%get('yield_a0', settings%yield_a0, error)
      call context%get('yield_a1', settings%yield_a1, error)
      call context%get('yield_a2', settings%yield_a2, error)
      if (allocated(error)) return
      ! the yield J2 must not go negative between zero pressure and the top of the loading curve
      p_top = maxval(settings%loading_pressure)
      j2 = min(settings%yield_a0, settings%yield_a0 + settings%yield_a1 * p_top + settings%yield_a2 * p_top**2)
      if (settings%yield_a0 < 0.0_dp .or. j2 < 0.0_dp) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'yield_a0')) // &
          '&material: the yield surface J2 = a0 + a1 p + a2 p^2 goes negative between p = 0 and ' // &
          to_text(p_top) // ' Pa (J2 = ' // to_text(j2) // ')')
        return
      end if
    end if
  end subroutine read_krieg

  !> The point update of the solver's return mapping: the pressure from the loading curve and
  !> the largest eps_v reached (history), the return to the yield surface, and the equivalent
  !> plastic strain grown by the von Mises stress the return took off, over 3 G.
  pure subroutine krieg_update(settings, bulk_modulus, shear_modulus, eps_v, history, s, strain, pressure)
    type(krieg_settings_t), intent(in) :: settings
    real(dp), intent(in) :: bulk_modulus, shear_modulus, eps_v
    real(dp), intent(inout) :: history, s(6), strain
    real(dp), intent(out) :: pressure
    real(dp) :: trial

    call krieg_pressure(bulk_modulus, settings%loading_strain, settings%loading_pressure, eps_v, history, pressure)
    trial = von_mises_stress(s)
    if (allocated(settings%yield_pressure)) then
      call krieg_return(settings%yield_a0, settings%yield_a1, settings%yield_a2, settings%pressure_cutoff, pressure, &
        s, settings%yield_pressure, settings%yield_curve)
    else
      call krieg_return(settings%yield_a0, settings%yield_a1, settings%yield_a2, settings%pressure_cutoff, pressure, s)
    end if
    strain = strain + max(trial - von_mises_stress(s), 0.0_dp) / (3.0_dp * shear_modulus)
  end subroutine krieg_update

  !> Pressure at volumetric strain eps_v; eps_max (history) is raised when the curve is followed.
  pure subroutine krieg_pressure(bulk_modulus, curve_strain, curve_pressure, eps_v, eps_max, p)
    real(dp), intent(in) :: bulk_modulus, curve_strain(:), curve_pressure(:), eps_v
    real(dp), intent(inout) :: eps_max
    real(dp), intent(out) :: p

    if (eps_v >= eps_max) then
      eps_max = eps_v
      p = on_curve(curve_strain, curve_pressure, eps_v)
    else
      p = on_curve(curve_strain, curve_pressure, eps_max) - bulk_modulus * (eps_max - eps_v)
    end if
  end subroutine krieg_pressure

  !> Piecewise-linear interpolation, extrapolated with the first and last segments' slopes.
  pure real(dp) function on_curve(strain, pressure, eps) result(p)
    real(dp), intent(in) :: strain(:), pressure(:), eps
    integer :: k, n

    n = size(strain)
    k = 1
    do while (k < n - 1)
      if (eps < strain(k + 1)) exit
      k = k + 1
    end do
    p = pressure(k) + (pressure(k + 1) - pressure(k)) * (eps - strain(k)) / (strain(k + 1) - strain(k))
  end function on_curve

  !> Tension cut-off and radial return of the deviator onto the yield surface: J2 = a0 + a1 p +
  !> a2 p^2, or, given the table (yield_pressure, yield_curve), J2 = sigma_y(p)^2 / 3 with the von
  !> Mises yield stress sigma_y interpolated linearly in p (held constant beyond the table; Paper C
  !> fits its pellets this way).
  pure subroutine krieg_return(a0, a1, a2, pressure_cutoff, p, s, yield_pressure, yield_curve)
    real(dp), intent(in) :: a0, a1, a2, pressure_cutoff
    real(dp), intent(inout) :: p, s(6)
    real(dp), intent(in), optional :: yield_pressure(:), yield_curve(:)
    real(dp) :: j2, j2_yield

    if (p <= pressure_cutoff) then
      p = pressure_cutoff
      s = 0.0_dp
      return
    end if
    if (present(yield_pressure) .and. present(yield_curve)) then
      j2_yield = tabulated(yield_pressure, yield_curve, p)**2 / 3.0_dp
    else
      j2_yield = max(a0 + a1 * p + a2 * p * p, 0.0_dp)
    end if
    j2 = second_invariant(s)
    if (j2 > j2_yield) then
      if (j2_yield > 0.0_dp) then
        s = s * sqrt(j2_yield / j2)
      else
        s = 0.0_dp
      end if
    end if
  end subroutine krieg_return

  !> Piecewise-linear table lookup, constant beyond its ends.
  pure real(dp) function tabulated(x, y, at) result(value)
    real(dp), intent(in) :: x(:), y(:), at
    integer :: k

    if (at <= x(1)) then
      value = y(1)
      return
    end if
    do k = 2, size(x)
      if (at <= x(k)) then
        value = y(k - 1) + (y(k) - y(k - 1)) * (at - x(k - 1)) / (x(k) - x(k - 1))
        return
      end if
    end do
    value = y(size(y))
  end function tabulated

end module krieg
