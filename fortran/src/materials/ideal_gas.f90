!> Ideal gas: p = (gamma - 1) rho e, c = sqrt(gamma p / rho)  (Liu & Liu 2003, Sect. 4.4).
module ideal_gas
  use kinds, only: dp
  implicit none
  private
  public :: ideal_gas_state

contains

  elemental subroutine ideal_gas_state(gamma, rho, e, p, c)
    real(dp), intent(in) :: gamma, rho, e
    real(dp), intent(out) :: p, c

    p = (gamma - 1.0_dp) * rho * e
    c = sqrt(gamma * (gamma - 1.0_dp) * max(e, 0.0_dp))
  end subroutine ideal_gas_state

end module ideal_gas
