!> The material models behind one dispatch. Each model is a unit of its own (its module owns its
!> settings, their reading and checks, its point update and its traits); this module holds the
!> only `select case` over models: reading a &material group, the traits, the equation of state
!> and the return mapping of every particle. The rest of the solver asks this module, never the
!> model number. Adding a model: its module, its rows in the parameter table, one code and its
!> lines in the dispatches here, and its tests.
!>
!> Models with a pressure of their own state (Drucker-Prager, Krieg: from the integrated
!> volumetric strain and history) set the pressure in the return mapping of the predicted state;
!> the others get it from the density (update_material_state).
module material_models
  use kinds, only: dp
  use errors, only: error_t, fatal_error, status_case_error
  use strings, only: to_text
  use parallel_config, only: parallel_light
  use particles, only: particles_t, true_density
  use group_reader, only: group_reader_t, check_parameters_for, only_parameters, given, entry_line, where
  use material_traits, only: material_traits_t
  use ideal_gas, only: ideal_gas_state, ideal_gas_settings_t, read_ideal_gas, ideal_gas_traits, &
    ideal_gas_parameters
  use elastic_solid, only: elastic_pressure, elastic_sound_speed, elastic_traits
  use von_mises, only: von_mises_return, von_mises_settings_t, read_von_mises, von_mises_traits, &
    von_mises_parameters
  use drucker_prager, only: drucker_prager_settings_t, read_drucker_prager, drucker_prager_update, &
    drucker_prager_traits, drucker_prager_parameters
  use krieg, only: krieg_settings_t, read_krieg, krieg_update, krieg_traits, krieg_parameters
  use stress_tensor, only: jaumann_rate
  implicit none
  private
  public :: material_settings_t, read_material, material_traits, model_traits, model_count
  public :: update_material_state, stress_rates, return_mapping, material_point_update, initial_history
  public :: traits_of, n_history_of
  public :: model_ideal_gas, model_elastic, model_von_mises, model_drucker_prager, model_krieg

  integer, parameter :: model_ideal_gas = 1, model_elastic = 2, model_von_mises = 3
  integer, parameter :: model_drucker_prager = 4, model_krieg = 5
  integer, parameter :: model_count = 5
  !> Each model's traits (its unit's constant), indexed by the model code above.
  type(material_traits_t), parameter :: traits_of(model_count) = [ideal_gas_traits, elastic_traits, &
    von_mises_traits, drucker_prager_traits, krieg_traits]

  !> One &material group: what every model has, and the settings of its own model.
  type :: material_settings_t
    integer :: id = 0
    integer :: model = 0      !< none until the reader (or the API) sets it
    real(dp) :: reference_density = 0.0_dp
    real(dp) :: bulk_modulus = 0.0_dp
    real(dp) :: shear_modulus = 0.0_dp
    real(dp) :: separation_density = 0.0_dp   !< granular: below it no stress (lost contact)
    type(ideal_gas_settings_t) :: ideal_gas
    type(von_mises_settings_t) :: von_mises
    type(drucker_prager_settings_t) :: drucker_prager
    type(krieg_settings_t) :: krieg
  end type material_settings_t

  !> Parameters every solid takes: its density and elastic constants.
  character(len=24), parameter :: elastic_parameters(5) = [character(len=24) :: 'reference_density', &
    'bulk_modulus', 'shear_modulus', 'youngs_modulus', 'poisson_ratio']

contains

  !> The traits of model code `model` (0 or unknown: none).
  pure function model_traits(model) result(traits)
    integer, intent(in) :: model
    type(material_traits_t) :: traits

    traits = material_traits_t()
    if (model >= 1 .and. model <= model_count) traits = traits_of(model)
  end function model_traits

  pure function material_traits(material) result(traits)
    type(material_settings_t), intent(in) :: material
    type(material_traits_t) :: traits
    traits = model_traits(material%model)
  end function material_traits

  !> History variables per particle: the most any material of the case needs (Drucker-Prager
  !> its plastic volumetric strain, Krieg the largest volumetric strain reached).
  integer function n_history_of(materials) result(n)
    type(material_settings_t), intent(in) :: materials(:)
    integer :: m
    type(material_traits_t) :: traits

    n = 0
    do m = 1, size(materials)
      traits = material_traits(materials(m))
      n = max(n, traits%n_history)
    end do
  end function n_history_of

  !> The history a particle starts with at volumetric strain eps_v (Krieg: the largest strain
  !> reached is at least the initial compaction).
  pure real(dp) function initial_history(material, eps_v) result(history)
    type(material_settings_t), intent(in) :: material
    real(dp), intent(in) :: eps_v

    select case (material%model)
    case (model_krieg)
      history = max(eps_v, 0.0_dp)
    case default
      history = 0.0_dp
    end select
  end function initial_history

  !> One &material group: the model, then what every solid takes, then the model's own
  !> settings (its module reads and checks them), then the granular separation density.
  subroutine read_material(context, material, error)
    type(group_reader_t), intent(inout) :: context
    type(material_settings_t), intent(out) :: material
    type(error_t), allocatable, intent(out) :: error
    character(len=:), allocatable :: model, what
    type(material_traits_t) :: traits

    call context%get('id', material%id, error)
    call context%get_choice('model', [model_ideal_gas, model_elastic, model_von_mises, model_drucker_prager, &
      model_krieg], material%model, error, text=model)
    if (allocated(error)) return
    what = "model '" // model // "'"
    traits = material_traits(material)
    select case (material%model)
    case (model_ideal_gas)
      call only_parameters(context, what, ideal_gas_parameters, error)
      if (.not. allocated(error)) call read_ideal_gas(context, material%ideal_gas, error)
      return
    case (model_elastic)
      call only_parameters(context, what, elastic_parameters, error)
    case (model_von_mises)
      call only_parameters(context, what, [elastic_parameters, von_mises_parameters], error)
      if (.not. allocated(error)) call check_parameters_for(context, what, von_mises_parameters, &
        [character(len=24) ::], error)
    case (model_drucker_prager)
      call only_parameters(context, what, [elastic_parameters, drucker_prager_parameters, &
        [character(len=24) :: 'separation_density']], error)
    case (model_krieg)
      call only_parameters(context, what, [elastic_parameters, krieg_parameters, &
        [character(len=24) :: 'separation_density']], error)
    end select
    if (allocated(error)) return
    call check_parameters_for(context, what, [character(len=24) :: 'reference_density'], [character(len=24) ::], &
      error)
    if (allocated(error)) return
    call context%get('reference_density', material%reference_density, error)
    if (allocated(error)) return
    call read_elastic_constants(context, material, error)
    if (allocated(error)) return
    select case (material%model)
    case (model_von_mises)
      call read_von_mises(context, material%von_mises, error)
    case (model_drucker_prager)
      call read_drucker_prager(context, material%drucker_prager, error)
    case (model_krieg)
      call read_krieg(context, material%krieg, error)
    end select
    if (allocated(error)) return
    if (traits%granular) call read_separation(context, material, error)
  end subroutine read_material

  !> Below the separation density a granular material has lost contact and carries no stress.
  subroutine read_separation(context, material, error)
    type(group_reader_t), intent(inout) :: context
    type(material_settings_t), intent(inout) :: material
    type(error_t), allocatable, intent(out) :: error

    call context%get('separation_density', material%separation_density, error)
    if (allocated(error)) return
    if (material%separation_density >= material%reference_density) then
      call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'separation_density')) &
        // '&material: separation_density = ' // to_text(material%separation_density) // &
        ' must lie below reference_density = ' // to_text(material%reference_density) // &
        ' (the material would carry no stress at rest)')
    end if
  end subroutine read_separation

  !> K and G directly, or from E and nu: K = E / (3 (1 - 2 nu)), G = E / (2 (1 + nu)).
  subroutine read_elastic_constants(context, material, error)
    type(group_reader_t), intent(inout) :: context
    type(material_settings_t), intent(inout) :: material
    type(error_t), allocatable, intent(out) :: error
    real(dp) :: youngs, poisson

    if (given(context, 'bulk_modulus') .or. given(context, 'shear_modulus')) then
      call check_parameters_for(context, 'bulk_modulus with shear_modulus', &
        [character(len=24) :: 'bulk_modulus', 'shear_modulus'], [character(len=24) :: 'youngs_modulus', &
        'poisson_ratio'], error)
      if (allocated(error)) return
      call context%get('bulk_modulus', material%bulk_modulus, error)
      call context%get('shear_modulus', material%shear_modulus, error)
    else
      call check_parameters_for(context, 'an elastic solid', &
        [character(len=24) :: 'youngs_modulus', 'poisson_ratio'], [character(len=24) ::], error)
      if (allocated(error)) return
      call context%get('youngs_modulus', youngs, error)
      call context%get('poisson_ratio', poisson, error)
      if (allocated(error)) return
      material%bulk_modulus = youngs / (3.0_dp * (1.0_dp - 2.0_dp * poisson))
      material%shear_modulus = youngs / (2.0_dp * (1.0_dp + poisson))
      if (material%shear_modulus <= 0.0_dp) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'poisson_ratio')) // &
          '&material: poisson_ratio gives a non-positive shear modulus')
      end if
    end if
  end subroutine read_elastic_constants

  !> Pressure (density-based models) and sound speed from the current density and energy.
  subroutine update_material_state(materials, p)
    type(material_settings_t), intent(in) :: materials(:)
    type(particles_t), intent(inout) :: p
    integer :: i, m
    real(dp) :: rho

    !$omp parallel do default(none) shared(materials, p) private(i, m, rho) schedule(static) if(p%n >= parallel_light)
    do i = 1, p%n
      m = p%material(i)
      rho = true_density(p, i)
      select case (materials(m)%model)
      case (model_ideal_gas)
        call ideal_gas_state(materials(m)%ideal_gas%gamma, rho, p%e(i), p%p(i), p%c(i))
      case (model_elastic, model_von_mises)
        p%p(i) = elastic_pressure(materials(m)%bulk_modulus, materials(m)%reference_density, rho)
        p%c(i) = elastic_sound_speed(materials(m)%bulk_modulus, materials(m)%shear_modulus, rho)
      case (model_drucker_prager, model_krieg)
        ! A granular material that loosens (a free-falling stream, particles separating) keeps
        ! the wave speed of its packed state: the density estimate of separating particles
        ! falls without bound and would collapse the CFL step, while their stiffness does not grow.
        p%c(i) = elastic_sound_speed(materials(m)%bulk_modulus, materials(m)%shear_modulus, &
          max(rho, materials(m)%reference_density))
      end select
    end do
    !$omp end parallel do
  end subroutine update_material_state

  !> Deviatoric stress rates (Jaumann) of every particle with strength, from p%grad_v, and the
  !> volumetric strain rate -tr(grad v) where a model integrates it.
  subroutine stress_rates(materials, p)
    type(material_settings_t), intent(in) :: materials(:)
    type(particles_t), intent(inout) :: p
    integer :: i, m
    logical :: strength(size(materials)), volumetric(size(materials))

    ! the traits once a material, not once a particle
    strength = traits_of(materials%model)%strength
    volumetric = traits_of(materials%model)%volumetric
    !$omp parallel do default(none) shared(materials, p, strength, volumetric) private(i, m) schedule(static) &
    !$omp if(p%n >= parallel_light)
    do i = 1, p%n
      m = p%material(i)
      if (strength(m)) then
        p%stress_rate(:, i) = jaumann_rate(materials(m)%shear_modulus, p%stress(:, i), p%grad_v(:, :, i))
      else
        p%stress_rate(:, i) = 0.0_dp
      end if
      if (volumetric(m)) then
        p%volume_strain_rate(i) = -(p%grad_v(1, 1, i) + p%grad_v(2, 2, i) + p%grad_v(3, 3, i))
      end if
    end do
    !$omp end parallel do
  end subroutine stress_rates

  !> One material point's return to its yield surface: the deviator s, and for the volumetric
  !> models the pressure from eps_v and the history; the equivalent plastic strain grows. The
  !> solver's return mapping and the API's point drivers both call this.
  pure subroutine material_point_update(material, eps_v, s, history, strain, pressure)
    type(material_settings_t), intent(in) :: material
    real(dp), intent(in) :: eps_v
    real(dp), intent(inout) :: s(6), history, strain, pressure

    select case (material%model)
    case (model_von_mises)
      call von_mises_return(material%shear_modulus, material%von_mises%yield_stress, s, strain)
    case (model_drucker_prager)
      call drucker_prager_update(material%drucker_prager, material%bulk_modulus, material%shear_modulus, eps_v, &
        history, s, strain, pressure)
    case (model_krieg)
      call krieg_update(material%krieg, material%bulk_modulus, material%shear_modulus, eps_v, history, s, strain, &
        pressure)
    end select
  end subroutine material_point_update

  !> Bring the stress back onto the yield surface where a model has one: the predicted state at
  !> t_n (`kicked` false: stress and volume_strain; sets the pressure of the volumetric models,
  !> history untouched) or the kicked half-step state (`kicked` true: stress_half and
  !> volume_strain_half; history and plastic strain are carried forward).
  subroutine return_mapping(materials, p, kicked)
    type(material_settings_t), intent(in) :: materials(:)
    type(particles_t), intent(inout) :: p
    logical, intent(in) :: kicked
    integer :: i, m
    real(dp) :: strain, s(6), pressure, eps_v, history
    logical :: volumetric, strength_of(size(materials)), volumetric_of(size(materials))

    strength_of = traits_of(materials%model)%strength
    volumetric_of = traits_of(materials%model)%volumetric
    !$omp parallel do default(none) shared(materials, p, kicked, strength_of, volumetric_of) private(i, m, strain, &
    !$omp s, pressure, eps_v, history, volumetric) schedule(static) if(p%n >= parallel_light)
    do i = 1, p%n
      m = p%material(i)
      if (.not. strength_of(m)) cycle
      volumetric = volumetric_of(m)
      if (kicked) then
        s = p%stress_half(:, i)
      else
        s = p%stress(:, i)
      end if
      eps_v = 0.0_dp
      history = 0.0_dp
      if (volumetric) then
        eps_v = merge(p%volume_strain_half(i), p%volume_strain(i), kicked)
        history = p%history(1, i)
      end if
      strain = p%plastic_strain(i)
      pressure = p%p(i)
      call material_point_update(materials(m), eps_v, s, history, strain, pressure)
      ! a particle that has loosened past contact (a stream in free fall) carries no stress,
      ! and (Drucker-Prager) stores none: a compression it undergoes while separated moves
      ! eps_v^p with it (eps_v^p >= eps_v), so that it comes back into contact stress free.
      ! Stored, it was released at once on contact: a lone grain settling onto a floor
      ! (its summation density below the separation density while its eps_v, from the wall
      ! pairs, rose by 0.1) was fired off at 0.34 m/s with K 0.1 = 5.8 kPa.
      if (materials(m)%separation_density > 0.0_dp) then
        if (true_density(p, i, merge(p%rho_half(i), p%rho(i), kicked)) < materials(m)%separation_density) then
          s = 0.0_dp
          pressure = 0.0_dp
          if (materials(m)%model == model_drucker_prager) history = max(history, eps_v)
        end if
      end if
      if (kicked) then
        p%stress_half(:, i) = s
        if (volumetric) p%history(1, i) = history
        if (materials(m)%model /= model_elastic) p%plastic_strain(i) = strain
      else
        p%stress(:, i) = s
        if (volumetric) p%p(i) = pressure
      end if
    end do
    !$omp end parallel do
  end subroutine return_mapping

end module material_models
