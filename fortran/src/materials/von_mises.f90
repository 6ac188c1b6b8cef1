!> Elastic-perfectly-plastic von Mises solid: elastic as elastic_solid, with the deviatoric
!> stress returned radially onto the yield surface (thesis Eq. 14; Wilkins 1964):
!>   s <- s sigma_y / sqrt(3 J2)   when sqrt(3 J2) > sigma_y,
!> and the equivalent plastic strain growing by (sqrt(3 J2) - sigma_y) / (3 G).
module von_mises
  use kinds, only: dp
  use stress_tensor, only: von_mises_stress
  implicit none
  private
  public :: von_mises_return

contains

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
