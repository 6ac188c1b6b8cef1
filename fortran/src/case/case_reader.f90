!> Reads a case file into a validated case_t. Every value is checked against the parameter table
!> before any particle exists; a message names the file, line, group, parameter, the bad value and
!> what is allowed.
module case_reader
  use kinds, only: dp
  use errors, only: error_t, fatal_error, status_case_error
  use strings, only: to_text
  use parameters, only: param_def_t, parameter_table, find_parameter, allowed_text, known_groups, &
    kind_real, kind_integer, kind_string, kind_logical, kind_real_vector
  use kernel, only: kernel_cubic_spline, kernel_quintic_spline, kernel_wendland_c2
  use neighbour_search, only: search_direct, search_cell_list, search_position_code
  use position_code, only: sort_auto, sort_insertion, sort_radix
  use material_models, only: read_material, model_ideal_gas, model_elastic
  use namelist_parser, only: nml_group_t, parse_namelist_file
  use group_reader, only: group_reader_t, open_group, check_parameters_for, only_parameters, check_table, has_entry, &
    entry_line, given, where, is_choice, unquote
  use case_type, only: case_t, generator_settings_t, &
    correction_none, correction_linear, correction_quadratic, formulation_updated, formulation_total_lagrangian, &
    density_summation, density_continuity, wall_settings_t, shape_line, shape_rectangle, shape_box, &
    shape_disc, shape_cylinder, shape_file, shape_segment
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

  subroutine read_run(context, case, error)
    type(group_reader_t), intent(inout) :: context
    type(case_t), intent(inout) :: case
    type(error_t), allocatable, intent(out) :: error

    call context%get('name', case%run%name, error)
    if (allocated(error)) return
    call context%get('dimension', case%run%dimension, error)
    if (allocated(error)) return
    call context%get('geometry', case%run%geometry, error)
    if (allocated(error)) return
    case%run%axisymmetric = case%run%geometry == 'axisymmetric'
    if (case%run%axisymmetric .and. case%run%dimension /= 2) then
      call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'geometry')) // &
        "&run: geometry = 'axisymmetric' needs dimension = 2 (coordinates r, z); dimension is " // &
        to_text(case%run%dimension))
      return
    end if
    if (case%run%axisymmetric) then
      call context%get('axis_mirror', case%run%axis_mirror, error)
      if (allocated(error)) return
    else if (given(context, 'axis_mirror')) then
      call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'axis_mirror')) // &
        "&run: axis_mirror is used only with geometry = 'axisymmetric'")
      return
    end if
    call context%get('t_end', case%run%t_end, error)
    if (allocated(error)) return
    call context%get('n_steps', case%run%n_steps, error)
    if (allocated(error)) return
    call context%get('dt', case%run%dt, error)
    if (allocated(error)) return
    call context%get('cfl', case%run%cfl, error)
    if (allocated(error)) return
    call context%get('dt_min', case%run%dt_min, error)
    if (allocated(error)) return
    call context%get('output_interval', case%run%output_interval, error)
    if (allocated(error)) return
    call context%get('progress_interval', case%run%progress_interval, error)
    if (allocated(error)) return
    call context%get_vector('gravity', case%run%dimension, case%run%gravity, error)
    if (allocated(error)) return
    call context%get('allow_unstable', case%run%allow_unstable, error)
    if (allocated(error)) return
    call context%get('damping', case%run%damping, error)
    if (allocated(error)) return
    call context%get('damping_time', case%run%damping_time, error)
    if (allocated(error)) return
    if (has_entry(context, 'domain_min') .or. has_entry(context, 'domain_max')) then
      call check_parameters_for(context, 'a domain', [character(len=12) :: 'domain_min', 'domain_max'], &
        [character(len=12) ::], error)
      if (allocated(error)) return
      call context%get_vector('domain_min', case%run%dimension, case%run%domain_min, error)
      if (allocated(error)) return
      call context%get_vector('domain_max', case%run%dimension, case%run%domain_max, error)
      if (allocated(error)) return
      if (any(case%run%domain_max(1:case%run%dimension) <= case%run%domain_min(1:case%run%dimension))) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'domain_max')) // &
          '&run: domain_max must exceed domain_min in every direction')
        return
      end if
      case%run%has_domain = .true.
    end if
    if (case%run%t_end <= 0.0_dp .and. case%run%n_steps <= 0) then
      call fatal_error(error, status_case_error, where(context%path, context%group%line) // &
        "&run: the run has no end: set t_end > 0 or n_steps > 0")
      return
    end if
  end subroutine read_run

  subroutine read_sph(context, case, error)
    type(group_reader_t), intent(inout) :: context
    type(case_t), intent(inout) :: case
    type(error_t), allocatable, intent(out) :: error
    character(len=:), allocatable :: text

    call context%get_choice('kernel', [kernel_cubic_spline, kernel_quintic_spline, kernel_wendland_c2], &
      case%sph%kernel, error, text=case%sph%kernel_name)
    if (allocated(error)) return
    case%sph%search%kernel = case%sph%kernel
    call context%get_choice('density', [density_summation, density_continuity], case%sph%density, error)
    if (allocated(error)) return
    call context%get_choice('search', [search_direct, search_cell_list, search_position_code], &
      case%sph%search%method, error)
    if (allocated(error)) return
    call context%get('search_box', case%sph%search%box_factor, error)
    if (allocated(error)) return
    call context%get('search_skin', case%sph%search%skin_factor, error)
    if (allocated(error)) return
    call context%get_choice('search_sort', [sort_auto, sort_insertion, sort_radix], case%sph%search%sort, error)
    if (allocated(error)) return
    call context%get('search_check', case%sph%search_check, error)
    if (allocated(error)) return
    call context%get('h_factor', case%sph%h_factor, error)
    if (allocated(error)) return
    call context%get('alpha', case%sph%alpha, error)
    if (allocated(error)) return
    call context%get('beta', case%sph%beta, error)
    if (allocated(error)) return
    call context%get('eta', case%sph%eta, error)
    if (allocated(error)) return
    call context%get('xsph_epsilon', case%sph%xsph_epsilon, error)
    if (allocated(error)) return
    call context%get('viscosity_reconstruction', case%sph%viscosity_reconstruction, error)
    if (allocated(error)) return
    call context%get('artificial_stress', case%sph%artificial_stress, error)
    if (allocated(error)) return
    call context%get('artificial_stress_exponent', case%sph%artificial_stress_exponent, error)
    if (allocated(error)) return
    call context%get('density_filter_interval', case%sph%density_filter_interval, error)
    if (allocated(error)) return
    if (case%sph%density_filter_interval > 0 .and. case%sph%density /= density_continuity) then
      call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'density_filter_interval')) &
        // '&sph: density_filter_interval re-initialises the continuity density; it has no meaning with ' // &
        "density = 'summation'")
      return
    end if
    call context%get_choice('gradient_correction', [correction_none, correction_linear, correction_quadratic], &
      case%sph%gradient_correction, error)
    if (allocated(error)) return
    call context%get_choice('formulation', [formulation_updated, formulation_total_lagrangian], &
      case%sph%formulation, error)
  end subroutine read_sph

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

  subroutine read_wall(context, case, wall, error)
    type(group_reader_t), intent(inout) :: context
    type(case_t), intent(inout) :: case
    type(wall_settings_t), intent(out) :: wall
    type(error_t), allocatable, intent(out) :: error
    real(dp) :: length

    call context%get_vector('point', case%run%dimension, wall%point, error)
    if (allocated(error)) return
    call context%get_vector('normal', case%run%dimension, wall%normal, error)
    if (allocated(error)) return
    length = sqrt(sum(wall%normal**2))
    if (length <= 0.0_dp) then
      call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'normal')) // &
        '&wall: normal must not be zero')
      return
    end if
    wall%normal = wall%normal / length
  end subroutine read_wall

  !> The case's reference (what the studies measure it against). Nothing in the solver depends on
  !> it; it is checked here so that a study never starts on a reference it cannot evaluate.
  subroutine read_reference(context, case, error)
    type(group_reader_t), intent(inout) :: context
    type(case_t), intent(inout) :: case
    type(error_t), allocatable, intent(out) :: error
    character(len=:), allocatable :: metric, source
    real(dp) :: value
    real(dp), allocatable :: window(:)

    call context%get('metric', metric, error)
    if (allocated(error)) return
    call context%get('source', source, error)
    if (allocated(error)) return
    if (metric == 'riemann_l1') then
      call only_parameters(context, "metric 'riemann_l1'", [character(len=8) :: 'metric', 'window', 'source'], &
        error)
      if (allocated(error)) return
      if (case%run%dimension /= 1) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'metric')) // &
          "&reference: metric 'riemann_l1' needs dimension = 1")
        return
      end if
      call context%get('window', window, error)
      if (allocated(error)) return
      if (size(window) /= 2) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'window')) // &
          "&reference: window needs two values x_min, x_max")
        return
      end if
      if (window(2) <= window(1)) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'window')) // &
          "&reference: window = " // to_text(window(1)) // ", " // to_text(window(2)) // &
          ": x_max must exceed x_min")
        return
      end if
    else
      call only_parameters(context, "metric '" // metric // "'", [character(len=8) :: 'metric', 'value', 'source'], &
        error)
      if (allocated(error)) return
      if (.not. given(context, 'value')) then
        call fatal_error(error, status_case_error, where(context%path, context%group%line) // &
          "&reference: metric '" // metric // "' needs its reference value (value = ..., > 0)")
        return
      end if
      call context%get('value', value, error)
      if (allocated(error)) return
    end if
  end subroutine read_reference

  subroutine read_generator(context, case, generator, error)
    type(group_reader_t), intent(inout) :: context
    type(case_t), intent(inout) :: case
    type(generator_settings_t), intent(out) :: generator
    type(error_t), allocatable, intent(out) :: error
    character(len=:), allocatable :: shape, layout
    integer :: d, k, dim, line
    logical :: fits
    !> the dimension each shape code fills (a file gives its own)
    integer, parameter :: shape_dimension(7) = [1, 2, 3, 2, 3, 0, 2]

    dim = case%run%dimension
    call context%get_choice('shape', [shape_line, shape_rectangle, shape_box, shape_disc, shape_cylinder, shape_file, &
      shape_segment], generator%shape, error, text=shape)
    if (allocated(error)) return
    fits = shape_dimension(generator%shape) == dim .or. generator%shape == shape_file
    if (.not. fits) then
      call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'shape')) // &
        "&particles: shape '" // shape // "' does not fit dimension " // to_text(dim) // &
        "; use 'line' in 1D, 'rectangle', 'disc' or 'segment' in 2D, 'box' or 'cylinder' in 3D, or 'file'")
      return
    end if
    call context%get('material', generator%material, error)
    if (allocated(error)) return
    generator%material_index = 0
    do k = 1, size(case%materials)
      if (case%materials(k)%id == generator%material) generator%material_index = k
    end do
    if (generator%material_index == 0) then
      call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'material')) // &
        "&particles: material = " // to_text(generator%material) // " is not defined by any &material group")
      return
    end if

    ! Each shape takes its own parameters; one that belongs to another shape is an error.
    select case (generator%shape)
    case (shape_segment)
      call check_parameters_for(context, "shape 'segment'", [character(len=12) :: 'x_min', 'x_max', 'wall', &
        'wall_normal'], [character(len=12) :: 'centre', 'radius', 'inner_radius', 'length', 'file', 'offset', &
        'layout'], error)
      if (allocated(error)) return
      call context%get_vector('x_min', dim, generator%x_min, error)
      if (allocated(error)) return
      call context%get_vector('x_max', dim, generator%x_max, error)
      if (allocated(error)) return
      call context%get('layers', generator%layers, error)
      if (allocated(error)) return
      if (sqrt(sum((generator%x_max - generator%x_min)**2)) <= 0.0_dp) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'x_max')) // &
          '&particles: a segment needs x_max different from x_min (its two ends)')
        return
      end if
    case (shape_line, shape_rectangle, shape_box)
      call check_parameters_for(context, "shape '" // shape // "'", [character(len=12) :: 'x_min', 'x_max'], &
        [character(len=12) :: 'centre', 'radius', 'inner_radius', 'length', 'file', 'layers', &
        'layout'], error)
      if (allocated(error)) return
      call context%get_vector('x_min', dim, generator%x_min, error)
      if (allocated(error)) return
      call context%get_vector('x_max', dim, generator%x_max, error)
      if (allocated(error)) return
      do d = 1, dim
        if (generator%x_max(d) <= generator%x_min(d)) then
          line = entry_line(context, 'x_max')
          call fatal_error(error, status_case_error, where(context%path, line) // &
            "&particles: x_max must exceed x_min in every direction; component " // to_text(d) // " is " // &
            to_text(generator%x_max(d)) // " <= " // to_text(generator%x_min(d)))
          return
        end if
      end do
    case (shape_disc, shape_cylinder)
      if (generator%shape == shape_disc) then
        call check_parameters_for(context, "shape '" // shape // "'", [character(len=12) :: 'radius'], &
          [character(len=12) :: 'x_min', 'x_max', 'length', 'file'], error)
      else
        call check_parameters_for(context, "shape '" // shape // "'", [character(len=12) :: 'radius', 'length'], &
          [character(len=12) :: 'x_min', 'x_max', 'file'], error)
      end if
      if (allocated(error)) return
      call context%get_vector('centre', dim, generator%centre, error)
      if (allocated(error)) return
      call context%get('radius', generator%radius, error)
      if (allocated(error)) return
      call context%get('inner_radius', generator%inner_radius, error)
      if (allocated(error)) return
      if (generator%inner_radius >= generator%radius) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'inner_radius')) // &
          "&particles: inner_radius = " // to_text(generator%inner_radius) // " must be below radius = " // &
          to_text(generator%radius))
        return
      end if
      if (generator%shape == shape_cylinder) then
        call context%get('length', generator%length, error)
        if (allocated(error)) return
      end if
      call context%get('layout', layout, error)
      if (allocated(error)) return
      generator%rings = layout == 'rings'
      if (generator%rings .and. case%run%axisymmetric) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'layout')) // &
          "&particles: layout = 'rings' makes rings around the disc's centre, which an axisymmetric case " // &
          "already is (use ring_mass there)")
        return
      end if
    case (shape_file)
      call check_parameters_for(context, "shape '" // shape // "'", [character(len=12) :: 'file'], &
        [character(len=12) :: 'x_min', 'x_max', 'centre', 'radius', 'inner_radius', 'length', 'offset', &
        'layout'], error)
      if (allocated(error)) return
      call context%get('file', generator%file, error)
      if (allocated(error)) return
      generator%file = relative_to(context%path, generator%file)
    end select
    call context%get('spacing', generator%spacing, error)
    if (allocated(error)) return
    call context%get('offset', generator%offset, error)
    if (allocated(error)) return
    call context%get('density', generator%density, error)
    if (allocated(error)) return
    call context%get('energy', generator%energy, error)
    if (allocated(error)) return
    call context%get_vector('velocity', dim, generator%velocity, error)
    if (allocated(error)) return
    call context%get('h', generator%h, error)
    if (allocated(error)) return
    call context%get('fixed', generator%fixed, error)
    if (allocated(error)) return
    call context%get('wall', generator%wall, error)
    if (allocated(error)) return
    if (case%run%axisymmetric) then
      call context%get('ring_mass', layout, error)
      if (allocated(error)) return
      generator%equal_mass = layout == 'equal'
      if (generator%shape == shape_rectangle .and. generator%x_min(1) < 0.0_dp) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'x_min')) // &
          '&particles: axisymmetric: x is the radius and must be >= 0; x_min(1) = ' // to_text(generator%x_min(1)))
        return
      end if
      if (generator%shape == shape_disc .and. generator%centre(1) - generator%radius < 0.0_dp) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'centre')) // &
          '&particles: axisymmetric: the disc crosses the axis (centre(1) - radius < 0)')
        return
      end if
      if (generator%shape /= shape_rectangle .and. generator%shape /= shape_disc .and. &
          generator%shape /= shape_file .and. generator%shape /= shape_segment) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'shape')) // &
          "&particles: axisymmetric cases take the shapes 'rectangle', 'disc' and 'file'")
        return
      end if
    else
      call check_parameters_for(context, 'a cartesian case', [character(len=12) ::], &
        [character(len=12) :: 'ring_mass'], error)
      if (allocated(error)) return
    end if
    if (generator%shape == shape_segment .and. .not. generator%wall) then
      call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'shape')) // &
        "&particles: shape 'segment' makes wall particles: set wall = .true. and wall_normal")
      return
    end if
    if (generator%wall) then
      if (generator%fixed) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'fixed')) // &
          '&particles: a group is either fixed (a clamp of real material) or wall (virtual particles), not both')
        return
      end if
      if (given(context, 'wall_facing')) then
        ! a round wall: each particle's normal is radial (set where the particles are made)
        if (generator%shape /= shape_disc .and. generator%shape /= shape_cylinder) then
          call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'wall_facing')) // &
            "&particles: wall_facing belongs to round walls (shape 'disc' or 'cylinder'); give wall_normal instead")
          return
        end if
        call check_parameters_for(context, 'a wall with wall_facing', [character(len=12) ::], &
          [character(len=13) :: 'wall_normal', 'corner_normal'], error)
        if (allocated(error)) return
        ! a lattice cut at a circle has steps, and radial normals on steps let particles squeeze
        ! through (measured: a frictionless 3D column leaked a layer through its cylinder wall)
        if (.not. generator%rings) then
          call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'wall_facing')) // &
            "&particles: a round wall needs layout = 'rings' (a lattice cut at the radius has steps that " // &
            "particles leak through)")
          return
        end if
        call context%get('wall_facing', layout, error)
        if (allocated(error)) return
        generator%wall_facing = merge(1, -1, layout == 'axis')
      else
        call check_parameters_for(context, 'wall particles', [character(len=12) :: 'wall_normal'], &
          [character(len=12) ::], error)
        if (allocated(error)) return
        call context%get_vector('wall_normal', dim, generator%wall_normal, error)
        if (allocated(error)) return
        if (sqrt(sum(generator%wall_normal**2)) <= 0.0_dp) then
          call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'wall_normal')) // &
            '&particles: wall_normal must not be zero')
          return
        end if
        generator%wall_normal = generator%wall_normal / sqrt(sum(generator%wall_normal**2))
        if (given(context, 'corner_normal')) then
          call read_corner_normal(context, dim, generator, case, error)
          if (allocated(error)) return
        end if
      end if
      call context%get('friction', generator%friction, error)
      if (allocated(error)) return
      call context%get('open_time', generator%open_time, error)
      if (allocated(error)) return
      call context%get('reverse_time', generator%reverse_time, error)
      if (allocated(error)) return
      call context%get('start_time', generator%start_time, error)
      if (allocated(error)) return
      if (generator%start_time > 0.0_dp .and. generator%reverse_time > 0.0_dp .and. &
          generator%reverse_time <= generator%start_time) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'reverse_time')) // &
          '&particles: reverse_time = ' // to_text(generator%reverse_time) // ' must come after start_time = ' // &
          to_text(generator%start_time) // ' (the wall reverses the motion it started)')
        return
      end if
      call context%get('stop_time', generator%stop_time, error)
      if (allocated(error)) return
      if (generator%stop_time > 0.0_dp .and. generator%stop_time <= max(generator%start_time, &
          generator%reverse_time)) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'stop_time')) // &
          '&particles: stop_time = ' // to_text(generator%stop_time) // ' must come after start_time and ' // &
          'reverse_time (the wall stops the motion it has)')
        return
      end if
    else
      call check_parameters_for(context, 'particles that are not a wall', [character(len=12) ::], &
        [character(len=13) :: 'wall_normal', 'friction', 'open_time', 'reverse_time', 'start_time', &
        'stop_time', 'wall_facing', 'corner_normal'], error)
      if (allocated(error)) return
    end if
  end subroutine read_generator

  !> A convex corner block (rectangle or box): its second face's unit normal, neither zero nor
  !> parallel to wall_normal.
  subroutine read_corner_normal(context, dim, generator, case, error)
    type(group_reader_t), intent(inout) :: context
    integer, intent(in) :: dim
    type(generator_settings_t), intent(inout) :: generator
    type(case_t), intent(inout) :: case
    type(error_t), allocatable, intent(out) :: error
    real(dp) :: length

    if (generator%shape /= shape_rectangle .and. generator%shape /= shape_box) then
      call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'corner_normal')) // &
        "&particles: corner_normal belongs to wall blocks of shape 'rectangle' or 'box' (the corner is " // &
        "the block's vertex between its two faces)")
      return
    end if
    call context%get_vector('corner_normal', dim, generator%corner_normal, error)
    if (allocated(error)) return
    length = sqrt(sum(generator%corner_normal**2))
    if (length > 0.0_dp) generator%corner_normal = generator%corner_normal / length
    if (length <= 0.0_dp .or. abs(dot_product(generator%corner_normal, generator%wall_normal)) > 0.999_dp) then
      call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'corner_normal')) // &
        '&particles: corner_normal must be neither zero nor parallel to wall_normal')
      return
    end if
  end subroutine read_corner_normal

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

  !> A relative path in a case file is relative to the case file's folder.
  function relative_to(case_path, path) result(resolved)
    character(len=*), intent(in) :: case_path, path
    character(len=:), allocatable :: resolved
    integer :: slash

    resolved = path
    if (len(path) == 0) return
    if (path(1:1) == '/') return
    slash = index(case_path, '/', back=.true.)
    if (slash > 0) resolved = case_path(1:slash) // path
  end function relative_to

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
