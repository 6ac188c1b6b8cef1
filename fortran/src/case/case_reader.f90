!> Reads a case file into a validated case_t. Every value is checked against the parameter table
!> before any particle exists; a message names the file, line, group, parameter, the bad value and
!> what is allowed.
module case_reader
  use kinds, only: dp
  use errors, only: error_t, fatal_error, status_case_error
  use strings, only: to_text
  use parameters, only: param_def_t, parameter_table, find_parameter, known_groups
  use run_group, only: read_run
  use sph_group, only: read_sph
  use wall_group, only: read_wall
  use reference_group, only: read_reference
  use particles_group, only: read_generator
  use material_models, only: read_material, model_ideal_gas, model_elastic
  use namelist_parser, only: nml_group_t, parse_namelist_file
  use group_reader, only: group_reader_t, open_group, entry_line, given, where, is_choice
  use case_type, only: case_t, formulation_total_lagrangian, density_continuity, wall_settings_t
  implicit none
  private
  public :: read_case

contains

  subroutine read_case(path, case, error)
    character(len=*), intent(in) :: path
    type(case_t), intent(out) :: case
    type(error_t), allocatable, intent(out) :: error

    type(nml_group_t), allocatable :: groups(:)
    type(param_def_t), allocatable :: table(:)
    type(group_reader_t) :: context
    integer :: k, n_run, n_sph, n_material, n_particles, m

    case%path = path
    call parse_namelist_file(path, groups, case%text, error)
    if (allocated(error)) return
    table = parameter_table()
    allocate (case%resolved(0))

    ! Group names, counts and parameter names first, so a typo is reported before anything else.
    do k = 1, size(groups)
      if (.not. is_choice(trim(groups(k)%name), known_groups)) then
        call fatal_error(error, status_case_error, where(path, groups(k)%line) // "unknown group '&" // &
          trim(groups(k)%name) // "'; the groups are &run, &sph, &material, &particles, &wall, &reference")
        return
      end if
      call check_names(path, groups(k), table, error)
      if (allocated(error)) return
    end do
    n_run = count_groups(groups, 'run')
    n_sph = count_groups(groups, 'sph')
    n_material = count_groups(groups, 'material')
    n_particles = count_groups(groups, 'particles')
    if (n_run /= 1) then
      call fatal_error(error, status_case_error, path // ": the case needs exactly one '&run' group, found " // &
        to_text(n_run))
      return
    end if
    if (count_groups(groups, 'reference') > 1) then
      call fatal_error(error, status_case_error, path // ": at most one '&reference' group is allowed, found " // &
        to_text(count_groups(groups, 'reference')))
      return
    end if
    if (n_sph > 1) then
      call fatal_error(error, status_case_error, path // ": at most one '&sph' group is allowed, found " // &
        to_text(n_sph))
      return
    end if
    if (n_material < 1 .or. n_particles < 1) then
      call fatal_error(error, status_case_error, path // &
        ": the case needs at least one '&material' and one '&particles' group")
      return
    end if

    call open_group(path, groups, 'run', 1, context, table)
    call read_run(context, case, error)
    case%resolved = [case%resolved, context%resolved]
    if (allocated(error)) return
    call open_group(path, groups, 'sph', 1, context, table)
    call read_sph(context, case, error)
    case%resolved = [case%resolved, context%resolved]
    if (allocated(error)) return
    if (case%run%axisymmetric .and. case%sph%density /= density_continuity) then
      call fatal_error(error, status_case_error, where(path, context%group%line) // &
        "&sph: geometry = 'axisymmetric' needs density = 'continuity' (a kernel sum near the axis " // &
        "would count the mirrored rings as mass)")
      return
    end if

    allocate (case%materials(n_material))
    do m = 1, n_material
      call open_group(path, groups, 'material', m, context, table)
      context%prefix = 'material(' // to_text(m) // ')'
      call read_material(context, case%materials(m), error)
      case%resolved = [case%resolved, context%resolved]
      if (allocated(error)) return
      do k = 1, m - 1
        if (case%materials(k)%id == case%materials(m)%id) then
          call fatal_error(error, status_case_error, where(path, context%group%line) // &
            "&material: id " // to_text(case%materials(m)%id) // " is defined twice")
          return
        end if
      end do
    end do

    allocate (case%walls(count_groups(groups, 'wall')))
    do m = 1, size(case%walls)
      call open_group(path, groups, 'wall', m, context, table)
      context%prefix = 'wall(' // to_text(m) // ')'
      call read_wall(context, case, case%walls(m), error)
      case%resolved = [case%resolved, context%resolved]
      if (allocated(error)) return
    end do
    if (case%run%axisymmetric .and. case%run%axis_mirror) then
      ! The axis r = 0 is a symmetry plane: every particle near it sees the mirrored rings
      ! (ghost reflection across the axis; v_r and sigma_rz change sign, the rest is even).
      block
        type(wall_settings_t) :: axis
        axis%normal = [1.0_dp, 0.0_dp, 0.0_dp]
        axis%symmetry = .true.
        case%walls = [case%walls, axis]
      end block
    end if

    if (count_groups(groups, 'reference') == 1) then
      call open_group(path, groups, 'reference', 1, context, table)
      call read_reference(context, case, error)
      case%resolved = [case%resolved, context%resolved]
      if (allocated(error)) return
    end if

    allocate (case%generators(n_particles))
    do m = 1, n_particles
      call open_group(path, groups, 'particles', m, context, table)
      context%prefix = 'particles(' // to_text(m) // ')'
      call read_generator(context, case, case%generators(m), error)
      case%resolved = [case%resolved, context%resolved]
      if (allocated(error)) return
    end do
    call check_viscosity_reconstruction(path, groups, case, error)
    if (allocated(error)) return
    call check_total_lagrangian(path, groups, case, error)
  end subroutine read_case

  !> formulation = 'total_lagrangian' (total_lagrangian.f90) covers elastic Cartesian solids whose
  !> neighbours stay those of the start: everything else is refused here, naming what to change.
  !> viscosity_reconstruction reconstructs along the solids' velocity gradients: a case of gases
  !> alone has none, so it is refused rather than ignored.
  subroutine check_viscosity_reconstruction(path, groups, case, error)
    character(len=*), intent(in) :: path
    type(nml_group_t), intent(in) :: groups(:)
    type(case_t), intent(in) :: case
    type(error_t), allocatable, intent(out) :: error
    type(group_reader_t) :: context

    if (.not. case%sph%viscosity_reconstruction) return
    if (any(case%materials%model /= model_ideal_gas)) return
    call open_group(path, groups, 'sph', 1, context, parameter_table())
    call fatal_error(error, status_case_error, where(path, entry_line(context, 'viscosity_reconstruction')) // &
      "&sph: viscosity_reconstruction needs a solid (it reconstructs along the solids' velocity gradients); " // &
      "every material here is model = 'ideal_gas'")
  end subroutine check_viscosity_reconstruction

  subroutine check_total_lagrangian(path, groups, case, error)
    character(len=*), intent(in) :: path
    type(nml_group_t), intent(in) :: groups(:)
    type(case_t), intent(in) :: case
    type(error_t), allocatable, intent(out) :: error
    type(group_reader_t) :: context
    character(len=:), allocatable :: reason
    integer :: m

    if (case%sph%formulation /= formulation_total_lagrangian) return
    reason = ''
    if (case%run%axisymmetric) reason = "geometry = 'axisymmetric' (rings need the updated form)"
    if (case%sph%artificial_stress > 0.0_dp) reason = 'artificial_stress > 0 (there is no tensile instability to cure)'
    if (case%sph%xsph_epsilon > 0.0_dp) reason = 'xsph_epsilon > 0 (positions follow the velocities)'
    if (case%sph%viscosity_reconstruction) reason = 'viscosity_reconstruction (its rates are the initial configuration''s)'
    if (size(case%walls) > 0) reason = '&wall mirror planes (hold particles with fixed = .true. instead)'
    if (case%run%has_domain) reason = 'a domain that removes particles'
    do m = 1, size(case%materials)
      if (case%materials(m)%model /= model_elastic) reason = 'material id ' // to_text(case%materials(m)%id) // &
        " is not model = 'elastic'"
    end do
    do m = 1, size(case%generators)
      if (case%generators(m)%wall) reason = '&particles group ' // to_text(m) // ' is a wall of virtual particles'
    end do
    if (len(reason) == 0) return
    call open_group(path, groups, 'sph', 1, context, parameter_table())
    call fatal_error(error, status_case_error, where(path, entry_line(context, 'formulation')) // &
      "&sph: formulation = 'total_lagrangian' does not work with " // reason)
  end subroutine check_total_lagrangian

  ! ---------------------------------------------------------------------------------------------
  ! Getters: find the entry (or the default), convert, check the range, record the result.

  ! ---------------------------------------------------------------------------------------------

  !> Every parameter of a group must be in the table, once.
  subroutine check_names(path, group, table, error)
    character(len=*), intent(in) :: path
    type(nml_group_t), intent(in) :: group
    type(param_def_t), intent(in) :: table(:)
    type(error_t), allocatable, intent(out) :: error
    character(len=:), allocatable :: names
    integer :: k, j

    do k = 1, size(group%entries)
      if (find_parameter(table, group%name, group%entries(k)%key) == 0) then
        names = ''
        do j = 1, size(table)
          if (table(j)%group == group%name) then
            if (len(names) > 0) names = names // ', '
            names = names // table(j)%name
          end if
        end do
        call fatal_error(error, status_case_error, where(path, group%entries(k)%line) // "&" // group%name // &
          ": unknown parameter '" // group%entries(k)%key // "'; known: " // names)
        return
      end if
      do j = 1, k - 1
        if (group%entries(j)%key == group%entries(k)%key) then
          call fatal_error(error, status_case_error, where(path, group%entries(k)%line) // "&" // &
            group%name // ": parameter '" // group%entries(k)%key // "' is given twice (first on line " // &
            to_text(group%entries(j)%line) // ")")
          return
        end if
      end do
    end do
  end subroutine check_names

  integer function count_groups(groups, name) result(n)
    type(nml_group_t), intent(in) :: groups(:)
    character(len=*), intent(in) :: name
    integer :: k

    n = 0
    do k = 1, size(groups)
      if (trim(groups(k)%name) == name) n = n + 1
    end do
  end function count_groups


end module case_reader
