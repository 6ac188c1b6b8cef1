!> The restart record: everything a run needs to continue from its last frame and take the same
!> steps, bit for bit, as a run that was never stopped. It is the group `/restart` of the
!> results file, replaced after each frame:
!>   - attributes: the frame it belongs to, the step counters and times of the run, the
!>     particle count and the particle set's traits (checked against the case on reading);
!>   - `particles/`: every stored field of the field list (particle_fields), in storage order
!>     (the order the pair sums run in);
!>   - `search/`: the position code's candidate rows and the positions they were built at, so
!>     the next steps reuse them exactly as the uninterrupted run does;
!>   - `reference/`: the total-Lagrangian reference state.
!> The new record is written as `/restart_new` and renamed over the old one only when whole, so
!> a run killed while writing it still has the previous frame's record.
module restart_state
  use hdf5
  use kinds, only: dp
  use errors, only: error_t, fatal_error, status_io_error, status_case_error
  use strings, only: to_text
  use particles, only: particles_t
  use particle_fields, only: field_info_t, field_visitor_t, visit_fields, particle_field_table, field_present
  use neighbour_search, only: search_state_t
  use total_lagrangian, only: reference_state_t
  use hdf5_arrays, only: hdf5_group_t, enter_group, leave_group, put_array, get_array, put_scalar, get_scalar, &
    has_member, member_length
  implicit none
  private
  public :: restart_scalars_t, restart_write, restart_read

  !> The run's own counters and clocks.
  type :: restart_scalars_t
    integer :: frame = 0           !< index of the frame the record belongs to
    integer :: step = 0
    integer :: removed_count = 0
    integer :: wall_returns = 0
    real(dp) :: time = 0.0_dp, dt = 0.0_dp, dt_previous = 0.0_dp, dt_floor = 0.0_dp
    real(dp) :: next_output_time = 0.0_dp, removed_mass = 0.0_dp
    real(dp) :: phase_seconds(7) = 0.0_dp   !< phase timers, carried on
  end type restart_scalars_t

  type, extends(field_visitor_t) :: field_writer_t
    type(hdf5_group_t) :: group
  contains
    procedure :: real1 => write_real1
    procedure :: real2 => write_real2
    procedure :: real3 => write_real3
    procedure :: int1 => write_int1
  end type field_writer_t

  type, extends(field_visitor_t) :: field_reader_t
    type(hdf5_group_t) :: group
    integer :: n = 0
  contains
    procedure :: real1 => read_real1
    procedure :: real2 => read_real2
    procedure :: real3 => read_real3
    procedure :: int1 => read_int1
  end type field_reader_t

  character(len=*), parameter :: trait_names(8) = [character(len=20) :: 'dim', 'strength', &
    'artificial_stress', 'corrected', 'volumetric', 'has_walls', 'axisymmetric', 'n_history']

contains

  !> The traits of a particle set that its arrays' shapes follow from.
  function traits(p) result(values)
    type(particles_t), intent(in) :: p
    integer :: values(size(trait_names))

    values = [p%dim, merge(1, 0, p%strength), merge(1, 0, p%artificial_stress), merge(1, 0, p%corrected), &
      merge(1, 0, p%volumetric), merge(1, 0, p%has_walls), merge(1, 0, p%axisymmetric), size(p%history, 1)]
  end function traits

  !> Write the record of the state just written as frame `scalars%frame`, replacing the old one.
  subroutine restart_write(file_id, scalars, p, search, reference, error)
    integer(hid_t), intent(in) :: file_id
    type(restart_scalars_t), intent(in) :: scalars
    type(particles_t), intent(inout) :: p
    type(search_state_t), intent(in) :: search
    type(reference_state_t), intent(in) :: reference
    type(error_t), allocatable, intent(out) :: error
    type(hdf5_group_t) :: file, record

    file%id = file_id
    if (has_member(file_id, 'restart_new')) call h5ldelete_f(file_id, 'restart_new', file%status)
    call enter_group(file, 'restart_new', .true., record)
    call write_scalars(record, scalars, p)
    call write_particles(record, p)
    call write_search(record, search)
    call write_reference(record, reference)
    call leave_group(file, record)
    if (file%status == 0 .and. has_member(file_id, 'restart')) call h5ldelete_f(file_id, 'restart', file%status)
    if (file%status == 0) call h5lmove_f(file_id, 'restart_new', file_id, 'restart', file%status)
    if (file%status == 0) call h5fflush_f(file_id, H5F_SCOPE_GLOBAL_F, file%status)
    if (file%status /= 0) call fatal_error(error, status_io_error, 'cannot write the restart record of frame ' // &
      to_text(scalars%frame))
  end subroutine restart_write

  subroutine write_scalars(group, scalars, p)
    type(hdf5_group_t), intent(inout) :: group
    type(restart_scalars_t), intent(in) :: scalars
    type(particles_t), intent(in) :: p
    integer :: k, values(size(trait_names))

    call put_scalar(group, 'frame', scalars%frame)
    call put_scalar(group, 'step', scalars%step)
    call put_scalar(group, 'removed_count', scalars%removed_count)
    call put_scalar(group, 'wall_returns', scalars%wall_returns)
    call put_scalar(group, 'time', scalars%time)
    call put_scalar(group, 'dt', scalars%dt)
    call put_scalar(group, 'dt_previous', scalars%dt_previous)
    call put_scalar(group, 'dt_floor', scalars%dt_floor)
    call put_scalar(group, 'next_output_time', scalars%next_output_time)
    call put_scalar(group, 'removed_mass', scalars%removed_mass)
    call put_array(group, 'wall_times', scalars%phase_seconds)
    call put_scalar(group, 'n', p%n)
    values = traits(p)
    do k = 1, size(trait_names)
      call put_scalar(group, trim(trait_names(k)), values(k))
    end do
  end subroutine write_scalars

  subroutine write_particles(record, p)
    type(hdf5_group_t), intent(inout) :: record
    type(particles_t), intent(inout) :: p
    type(field_writer_t) :: writer

    call enter_group(record, 'particles', .true., writer%group)
    call visit_fields(p, writer, present_only=.true.)
    call leave_group(record, writer%group)
  end subroutine write_particles

  subroutine write_search(record, search)
    type(hdf5_group_t), intent(inout) :: record
    type(search_state_t), intent(in) :: search
    type(hdf5_group_t) :: group

    call enter_group(record, 'search', .true., group)
    call put_scalar(group, 'valid', merge(1, 0, search%valid))
    call put_scalar(group, 'sorted_before', merge(1, 0, search%sorted_before))
    call put_scalar(group, 'steps_since', search%steps_since)
    call put_scalar(group, 'steps_allowed', search%steps_allowed)
    call put_scalar(group, 'global_searches', search%global_searches)
    call put_scalar(group, 'insertion_sorts', search%insertion_sorts)
    call put_scalar(group, 'radix_sorts', search%radix_sorts)
    call put_scalar(group, 'skin', search%skin)
    if (search%valid) then
      if (allocated(search%x_at_search)) call put_array(group, 'x_at_search', search%x_at_search)
      if (allocated(search%h_at_search)) call put_array(group, 'h_at_search', search%h_at_search)
      if (allocated(search%candidate_start)) call put_array(group, 'candidate_start', search%candidate_start)
      if (allocated(search%candidates)) call put_array(group, 'candidates', search%candidates)
    end if
    call leave_group(record, group)
  end subroutine write_search

  subroutine write_reference(record, ref)
    type(hdf5_group_t), intent(inout) :: record
    type(reference_state_t), intent(in) :: ref
    type(hdf5_group_t) :: group

    if (.not. ref%ready) return   ! no total-Lagrangian state (yet)
    call enter_group(record, 'reference', .true., group)
    call put_array(group, 'volume', ref%volume)
    call put_array(group, 'rho0', ref%rho0)
    call put_array(group, 'start', ref%start)
    call put_array(group, 'neighbour', ref%neighbour)
    call put_array(group, 'reverse', ref%reverse)
    call put_array(group, 'kernel_gradient', ref%kernel_gradient)
    call put_array(group, 'gradient', ref%gradient)
    call put_array(group, 'piola', ref%piola)
    call put_array(group, 'lambda', ref%lambda)
    call put_array(group, 'mu', ref%mu)
    call leave_group(record, group)
  end subroutine write_reference

  !> Read the record of an open results file into the state set up from the case (which fixes
  !> the fields' existence and leading extents); `path` is for messages.
  subroutine restart_read(file_id, path, scalars, p, search, reference, error)
    integer(hid_t), intent(in) :: file_id
    character(len=*), intent(in) :: path
    type(restart_scalars_t), intent(out) :: scalars
    type(particles_t), intent(inout) :: p
    type(search_state_t), intent(inout) :: search
    type(reference_state_t), intent(inout) :: reference
    type(error_t), allocatable, intent(out) :: error
    type(hdf5_group_t) :: file, record
    integer :: n

    if (.not. has_member(file_id, 'restart')) then
      call fatal_error(error, status_case_error, "'" // path // "' has no restart record (no frame was " // &
        'completed, or the file was not written by sphsim)')
      return
    end if
    file%id = file_id
    call enter_group(file, 'restart', .false., record)
    call read_scalars(record, scalars, n)
    call check_traits(record, p, path, error)
    if (.not. allocated(error)) then
      call read_particles(record, n, p, error)
      if (allocated(error)) error%message = "'" // path // "': " // error%message
    end if
    if (.not. allocated(error)) then
      call read_search(record, search)
      if (has_member(record%id, 'reference')) call read_reference(record, n, reference)
    end if
    call leave_group(file, record)
    if (.not. allocated(error) .and. file%status /= 0) call fatal_error(error, status_io_error, &
      "cannot read the restart record of '" // path // "'")
  end subroutine restart_read

  subroutine read_scalars(group, scalars, n)
    type(hdf5_group_t), intent(inout) :: group
    type(restart_scalars_t), intent(inout) :: scalars
    integer, intent(out) :: n
    real(dp), allocatable :: wall(:)

    call get_scalar(group, 'frame', scalars%frame)
    call get_scalar(group, 'step', scalars%step)
    call get_scalar(group, 'removed_count', scalars%removed_count)
    call get_scalar(group, 'wall_returns', scalars%wall_returns)
    call get_scalar(group, 'time', scalars%time)
    call get_scalar(group, 'dt', scalars%dt)
    call get_scalar(group, 'dt_previous', scalars%dt_previous)
    call get_scalar(group, 'dt_floor', scalars%dt_floor)
    call get_scalar(group, 'next_output_time', scalars%next_output_time)
    call get_scalar(group, 'removed_mass', scalars%removed_mass)
    allocate (wall(size(scalars%phase_seconds)))
    call get_array(group, 'wall_times', wall, size(scalars%phase_seconds))
    if (group%status == 0 .and. size(wall) == size(scalars%phase_seconds)) scalars%phase_seconds = wall
    call get_scalar(group, 'n', n)
  end subroutine read_scalars

  !> The record's particle set must have the traits the case gives it.
  subroutine check_traits(record, p, path, error)
    type(hdf5_group_t), intent(inout) :: record
    type(particles_t), intent(in) :: p
    character(len=*), intent(in) :: path
    type(error_t), allocatable, intent(out) :: error
    integer :: k, stored, values(size(trait_names))

    values = traits(p)
    do k = 1, size(trait_names)
      call get_scalar(record, trim(trait_names(k)), stored)
      if (record%status /= 0) return
      if (stored /= values(k)) then
        call fatal_error(error, status_case_error, "'" // path // "' was written by a different case: its " // &
          trim(trait_names(k)) // ' is ' // to_text(stored) // ', the case gives ' // to_text(values(k)))
        return
      end if
    end do
  end subroutine check_traits

  !> The stored fields, checked first to hold `n` particles each (so a record of another particle
  !> count is named as such rather than read).
  subroutine read_particles(record, n, p, error)
    type(hdf5_group_t), intent(inout) :: record
    integer, intent(in) :: n
    type(particles_t), intent(inout) :: p
    type(error_t), allocatable, intent(out) :: error
    character(len=:), allocatable :: bad
    type(field_reader_t) :: reader

    if (record%status /= 0) return
    call enter_group(record, 'particles', .false., reader%group)
    if (reader%group%status /= 0) then
      call fatal_error(error, status_io_error, 'the restart record has no particles')
      return
    end if
    bad = miscounted_field(reader%group%id, p, n)
    if (len(bad) > 0) then
      call fatal_error(error, status_case_error, 'the restart field ' // bad // ' does not hold ' // &
        to_text(n) // ' particles')
    else
      reader%n = n
      call visit_fields(p, reader, present_only=.true.)
      if (reader%group%status /= 0) call fatal_error(error, status_io_error, 'cannot read the restart fields')
    end if
    call leave_group(record, reader%group)
    p%n = n
  end subroutine read_particles

  !> The first restart field of `p` stored with a particle count other than `n` ('' if none);
  !> a field that was not stored (it had no particles) is read as `n` particles.
  function miscounted_field(group_id, p, n) result(name)
    integer(hid_t), intent(in) :: group_id
    type(particles_t), intent(in) :: p
    integer, intent(in) :: n
    character(len=:), allocatable :: name
    type(field_info_t), allocatable :: fields(:)
    integer :: k, stored

    fields = particle_field_table()
    name = ''
    do k = 1, size(fields)
      if (fields(k)%derived .or. .not. fields(k)%restart .or. .not. field_present(p, fields(k))) cycle
      stored = member_length(group_id, trim(fields(k)%name), fields(k)%rank)
      if (stored >= 0 .and. stored /= n) then
        name = trim(fields(k)%name)
        return
      end if
    end do
  end function miscounted_field

  subroutine read_search(record, search)
    type(hdf5_group_t), intent(inout) :: record
    type(search_state_t), intent(inout) :: search
    integer :: flag
    type(hdf5_group_t) :: group

    call enter_group(record, 'search', .false., group)
    if (group%status /= 0) return
    call get_scalar(group, 'valid', flag)
    search%valid = flag == 1
    call get_scalar(group, 'sorted_before', flag)
    search%sorted_before = flag == 1
    call get_scalar(group, 'steps_since', search%steps_since)
    call get_scalar(group, 'steps_allowed', search%steps_allowed)
    call get_scalar(group, 'global_searches', search%global_searches)
    call get_scalar(group, 'insertion_sorts', search%insertion_sorts)
    call get_scalar(group, 'radix_sorts', search%radix_sorts)
    call get_scalar(group, 'skin', search%skin)
    if (search%valid .and. group%status == 0) then
      call ensure2(search%x_at_search)
      call ensure(search%h_at_search)
      call ensure_int(search%candidate_start)
      call ensure_int(search%candidates)
      call get_array(group, 'x_at_search', search%x_at_search, 0)
      call get_array(group, 'h_at_search', search%h_at_search, 0)
      call get_array(group, 'candidate_start', search%candidate_start, 0)
      call get_array(group, 'candidates', search%candidates, 0)
    end if
    call leave_group(record, group)
  end subroutine read_search

  subroutine read_reference(record, n, ref)
    type(hdf5_group_t), intent(inout) :: record
    integer, intent(in) :: n
    type(reference_state_t), intent(inout) :: ref
    type(hdf5_group_t) :: group

    call enter_group(record, 'reference', .false., group)
    if (group%status /= 0) return
    call ensure(ref%volume)
    call ensure(ref%rho0)
    call ensure_int(ref%start)
    call ensure_int(ref%neighbour)
    call ensure_int(ref%reverse)
    call ensure2(ref%kernel_gradient)
    call ensure2(ref%gradient)
    call ensure3(ref%piola)
    call ensure(ref%lambda)
    call ensure(ref%mu)
    call get_array(group, 'volume', ref%volume, n)
    call get_array(group, 'rho0', ref%rho0, n)
    call get_array(group, 'start', ref%start, 0)
    call get_array(group, 'neighbour', ref%neighbour, 0)
    call get_array(group, 'reverse', ref%reverse, 0)
    call get_array(group, 'kernel_gradient', ref%kernel_gradient, 0)
    call get_array(group, 'gradient', ref%gradient, 0)
    call get_array(group, 'piola', ref%piola, n)
    call get_array(group, 'lambda', ref%lambda, n)
    call get_array(group, 'mu', ref%mu, n)
    ref%ready = group%status == 0
    call leave_group(record, group)
  end subroutine read_reference

  !> get_array replaces an allocated array; these allocate an empty one first.
  subroutine ensure(a)
    real(dp), allocatable, intent(inout) :: a(:)
    if (.not. allocated(a)) allocate (a(0))
  end subroutine ensure

  subroutine ensure2(a)
    real(dp), allocatable, intent(inout) :: a(:, :)
    if (.not. allocated(a)) allocate (a(1, 0))
  end subroutine ensure2

  subroutine ensure3(a)
    real(dp), allocatable, intent(inout) :: a(:, :, :)
    if (.not. allocated(a)) allocate (a(3, 3, 0))
  end subroutine ensure3

  subroutine ensure_int(a)
    integer, allocatable, intent(inout) :: a(:)
    if (.not. allocated(a)) allocate (a(0))
  end subroutine ensure_int

  ! ---- the field visitors: the group keeps the first failure

  subroutine write_real1(self, info, a)
    class(field_writer_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:)
    if (info%restart) call put_array(self%group, trim(info%name), a)
  end subroutine write_real1

  subroutine write_real2(self, info, a)
    class(field_writer_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :)
    if (info%restart) call put_array(self%group, trim(info%name), a)
  end subroutine write_real2

  subroutine write_real3(self, info, a)
    class(field_writer_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :, :)
    if (info%restart) call put_array(self%group, trim(info%name), a)
  end subroutine write_real3

  subroutine write_int1(self, info, a)
    class(field_writer_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    integer, allocatable, intent(inout) :: a(:)
    if (info%restart) call put_array(self%group, trim(info%name), a)
  end subroutine write_int1

  subroutine read_real1(self, info, a)
    class(field_reader_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:)
    if (info%restart) call get_array(self%group, trim(info%name), a, self%n)
  end subroutine read_real1

  subroutine read_real2(self, info, a)
    class(field_reader_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :)
    if (info%restart) call get_array(self%group, trim(info%name), a, self%n)
  end subroutine read_real2

  subroutine read_real3(self, info, a)
    class(field_reader_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :, :)
    if (info%restart) call get_array(self%group, trim(info%name), a, self%n)
  end subroutine read_real3

  subroutine read_int1(self, info, a)
    class(field_reader_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    integer, allocatable, intent(inout) :: a(:)
    if (info%restart) call get_array(self%group, trim(info%name), a, self%n)
  end subroutine read_int1

end module restart_state
