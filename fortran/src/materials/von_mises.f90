!> Elastic-perfectly-plastic von Mises solid: elastic as elastic_solid, with the deviatoric
!> stress returned radially onto the yield surface (thesis Eq. 14; Wilkins 1964):
!>   s <- s sigma_y / sqrt(3 J2)   when sqrt(3 J2) > sigma_y,
!> and the equivalent plastic strain growing by (sqrt(3 J2) - sigma_y) / (3 G).
module von_mises
  use kinds, only: dp
  use errors, only: error_t
  use stress_tensor, only: von_mises_stress
  use group_reader, only: group_reader_t
  use material_traits, only: material_traits_t
  implicit none
  private
  public :: von_mises_return, von_mises_settings_t, read_von_mises, von_mises_traits, von_mises_parameters

  type :: von_mises_settings_t
    real(dp) :: yield_stress = 0.0_dp
  end type von_mises_settings_t

  type(material_traits_t), parameter :: von_mises_traits = material_traits_t(name='von_mises', strength=.true., &
    plastic=.true.)

  !> The parameters of the model besides the elastic constants (material_models).
  character(len=24), parameter :: von_mises_parameters(1) = [character(len=24) :: 'yield_stress']

contains

  subroutine read_von_mises(reader, settings, error)
    type(group_reader_t), intent(inout) :: reader
    type(von_mises_settings_t), intent(out) :: settings
    type(error_t), allocatable, intent(out) :: error

    call reader%get('yield_stress', settings%yield_stress, error)
  end subroutine read_von_mises

  pure subroutine von_mises_return(shear_modulus, yield_stress, s, plastic_strain)
    real(dp), intent(in) :: shear_modulus, yield_stress
    real(dp), intent(inout) :: s(6), plastic_strain
    real(dp) :: trial

    trial = von_mises_stress(s)
    if (trial > yield_stress) then
      s = s * (yield_stress / trial)
      plastic_strain = plastic_strain + (trial - yield_stress) / (3.0_dp * shear_modulus)
    end if
  end subroutine von_mises_return

end module von_mises
