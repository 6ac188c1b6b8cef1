!> Ideal gas: p = (gamma - 1) rho e, c = sqrt(gamma p / rho)  (Liu & Liu 2003, Sect. 4.4).
module ideal_gas
  use kinds, only: dp
  use errors, only: error_t
  use group_reader, only: group_reader_t
  use material_traits, only: material_traits_t
  implicit none
  private
  public :: ideal_gas_state, ideal_gas_settings_t, read_ideal_gas, ideal_gas_traits, ideal_gas_parameters

  type :: ideal_gas_settings_t
    real(dp) :: gamma = 0.0_dp
  end type ideal_gas_settings_t

  type(material_traits_t), parameter :: ideal_gas_traits = material_traits_t(name='ideal_gas')

  !> A gas takes no elastic constants: these are all its parameters.
  character(len=24), parameter :: ideal_gas_parameters(1) = [character(len=24) :: 'gamma']

contains

  subroutine read_ideal_gas(reader, settings, error)
    type(group_reader_t), intent(inout) :: reader
    type(ideal_gas_settings_t), intent(out) :: settings
    type(error_t), allocatable, intent(out) :: error

    call reader%get('gamma', settings%gamma, error)
  end subroutine read_ideal_gas

  elemental subroutine ideal_gas_state(gamma, rho, e, p, c)
    real(dp), intent(in) :: gamma, rho, e
    real(dp), intent(out) :: p, c

    p = (gamma - 1.0_dp) * rho * e
    c = sqrt(gamma * (gamma - 1.0_dp) * max(e, 0.0_dp))
  end subroutine ideal_gas_state

end module ideal_gas
