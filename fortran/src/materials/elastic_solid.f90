!> Linear elastic solid. Pressure p = K (rho/rho0 - 1): the form Gray, Monaghan & Swift (2001)
!> use for the oscillating plate and the rubber rings (p = c0^2 (rho - rho0), c0^2 = K/rho0), so
!> the validation cases are computed as in their reference; it needs no strain history because
!> the density carries the volume change. The deviatoric stress follows the Jaumann rate.
!> Sound speed c = sqrt((K + 4G/3)/rho), the longitudinal wave speed, for the time step.
module elastic_solid
  use kinds, only: dp
  use material_traits, only: material_traits_t
  implicit none
  private
  public :: elastic_pressure, elastic_sound_speed, elastic_traits

  type(material_traits_t), parameter :: elastic_traits = material_traits_t(name='elastic', strength=.true.)

contains

  elemental real(dp) function elastic_pressure(bulk_modulus, reference_density, rho) result(p)
    real(dp), intent(in) :: bulk_modulus, reference_density, rho
    p = bulk_modulus * (rho / reference_density - 1.0_dp)
  end function elastic_pressure

  elemental real(dp) function elastic_sound_speed(bulk_modulus, shear_modulus, rho) result(c)
    real(dp), intent(in) :: bulk_modulus, shear_modulus, rho
    c = sqrt((bulk_modulus + 4.0_dp * shear_modulus / 3.0_dp) / rho)
  end function elastic_sound_speed

end module elastic_solid
