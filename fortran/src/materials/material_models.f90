!> Dispatches each particle to its material's model. A new model is one file and one case line.
module material_models
  use kinds, only: dp
  use parallel_config, only: parallel_light, parallel_pairs
  use case_type, only: material_settings_t, model_ideal_gas, model_elastic, model_von_mises
  use particles, only: particles_t
  use ideal_gas, only: ideal_gas_state
  use elastic_solid, only: elastic_pressure, elastic_sound_speed
  use von_mises, only: von_mises_return
  use stress_tensor, only: jaumann_rate
  implicit none
  private
  public :: update_material_state, stress_rates, return_mapping, has_strength

contains

  !> True if the model carries a deviatoric stress.
  elemental logical function has_strength(model)
    integer, intent(in) :: model
    has_strength = model == model_elastic .or. model == model_von_mises
  end function has_strength

  !> Pressure and sound speed from the current density and energy.
  subroutine update_material_state(materials, p)
    type(material_settings_t), intent(in) :: materials(:)
    type(particles_t), intent(inout) :: p
    integer :: i, m

    !$omp parallel do default(none) shared(materials, p) private(i, m) schedule(static) if(p%n >= parallel_light)
    do i = 1, p%n
      m = p%material(i)
      select case (materials(m)%model)
      case (model_ideal_gas)
        call ideal_gas_state(materials(m)%gamma, p%rho(i), p%e(i), p%p(i), p%c(i))
      case (model_elastic, model_von_mises)
        p%p(i) = elastic_pressure(materials(m)%bulk_modulus, materials(m)%reference_density, p%rho(i))
        p%c(i) = elastic_sound_speed(materials(m)%bulk_modulus, materials(m)%shear_modulus, p%rho(i))
      end select
    end do
    !$omp end parallel do
  end subroutine update_material_state

  !> Deviatoric stress rates (Jaumann) of every particle with strength, from p%grad_v.
  subroutine stress_rates(materials, p)
    type(material_settings_t), intent(in) :: materials(:)
    type(particles_t), intent(inout) :: p
    integer :: i, m

    !$omp parallel do default(none) shared(materials, p) private(i, m) schedule(static) if(p%n >= parallel_light)
    do i = 1, p%n
      m = p%material(i)
      if (has_strength(materials(m)%model)) then
        p%stress_rate(:, i) = jaumann_rate(materials(m)%shear_modulus, p%stress(:, i), p%grad_v(:, :, i))
      else
        p%stress_rate(:, i) = 0.0_dp
      end if
    end do
    !$omp end parallel do
  end subroutine stress_rates

  !> Bring `stress` back onto the yield surface where a model has one. Plastic strain is
  !> accumulated only for the stress that is carried forward (`accumulate`), not for the
  !> predicted stress of the half step.
  subroutine return_mapping(materials, p, stress, accumulate)
    type(material_settings_t), intent(in) :: materials(:)
    type(particles_t), intent(inout) :: p
    real(dp), intent(inout) :: stress(:, :)
    logical, intent(in) :: accumulate
    integer :: i, m
    real(dp) :: strain

    !$omp parallel do default(none) shared(materials, p, stress, accumulate) private(i, m, strain) &
    !$omp schedule(static) if(p%n >= parallel_light)
    do i = 1, p%n
      m = p%material(i)
      if (materials(m)%model == model_von_mises) then
        strain = p%plastic_strain(i)
        call von_mises_return(materials(m)%shear_modulus, materials(m)%yield_stress, stress(:, i), strain)
        if (accumulate) p%plastic_strain(i) = strain
      end if
    end do
    !$omp end parallel do
  end subroutine return_mapping

end module material_models
