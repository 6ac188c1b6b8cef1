!> Dispatches each particle to its material's model. A new model is one file and one case line.
module material_models
  use kinds, only: dp
  use case_type, only: material_settings_t, model_ideal_gas
  use particles, only: particles_t
  use ideal_gas, only: ideal_gas_state
  implicit none
  private
  public :: update_material_state

contains

  !> Pressure and sound speed from the current density and energy (and, for solids, stress).
  subroutine update_material_state(materials, p)
    type(material_settings_t), intent(in) :: materials(:)
    type(particles_t), intent(inout) :: p
    integer :: i, m

    !$omp parallel do default(none) shared(materials, p) private(i, m) schedule(static)
    do i = 1, p%n
      m = p%material(i)
      select case (materials(m)%model)
      case (model_ideal_gas)
        call ideal_gas_state(materials(m)%gamma, p%rho(i), p%e(i), p%p(i), p%c(i))
      end select
    end do
    !$omp end parallel do
  end subroutine update_material_state

end module material_models
