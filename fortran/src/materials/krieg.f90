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
  use stress_tensor, only: second_invariant
  implicit none
  private
  public :: krieg_pressure, krieg_return

contains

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
