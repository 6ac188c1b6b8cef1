!> A &particles group: the shape that generates the particles, its own parameters checked
!> per shape, and the state and wall settings they start with.
module particles_group
  use kinds, only: dp
  use errors, only: error_t, fatal_error, status_case_error
  use strings, only: to_text
  use group_reader, only: group_reader_t, check_parameters_for, entry_line, given, where
  use case_type, only: case_t, generator_settings_t, shape_line, shape_rectangle, shape_box, shape_disc, &
    shape_cylinder, shape_file, shape_segment
  implicit none
  private
  public :: read_generator

contains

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
      call context%get_vector('x_max', dim, generator%x_max, error)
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
      call context%get('radius', generator%radius, error)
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
    call context%get('offset', generator%offset, error)
    call context%get('density', generator%density, error)
    call context%get('energy', generator%energy, error)
    call context%get_vector('velocity', dim, generator%velocity, error)
    call context%get('h', generator%h, error)
    call context%get('fixed', generator%fixed, error)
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
          call read_corner_normal(context, dim, generator, error)
          if (allocated(error)) return
        end if
      end if
      call context%get('friction', generator%friction, error)
      call context%get('open_time', generator%open_time, error)
      call context%get('reverse_time', generator%reverse_time, error)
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
  subroutine read_corner_normal(context, dim, generator, error)
    type(group_reader_t), intent(inout) :: context
    integer, intent(in) :: dim
    type(generator_settings_t), intent(inout) :: generator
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

end module particles_group
