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
  use particle_fields, only: field_info_t, field_visitor_t, visit_fields
  use neighbour_search, only: search_state_t
  use total_lagrangian, only: reference_state_t
  use hdf5_arrays, only: put_array, get_array, put_scalar, get_scalar, has_member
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
    integer(hid_t) :: group = -1
    integer :: status = 0
  contains
    procedure :: real1 => write_real1
    procedure :: real2 => write_real2
    procedure :: real3 => write_real3
    procedure :: int1 => write_int1
  end type field_writer_t

  type, extends(field_visitor_t) :: field_reader_t
    integer(hid_t) :: group = -1
    integer :: n = 0
    integer :: status = 0
    character(len=:), allocatable :: bad   !< a field whose particle count is not n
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
    integer(hid_t) :: group_id
    integer :: status, closed

    status = 0
    if (has_member(file_id, 'restart_new')) call h5ldelete_f(file_id, 'restart_new', status)
    if (status == 0) call h5gcreate_f(file_id, 'restart_new', group_id, status)
    if (status == 0) then
      call write_scalars(group_id, scalars, p, status)
      if (status == 0) call write_particles(group_id, p, status)
      if (status == 0) call write_search(group_id, search, status)
      if (status == 0 .and. reference%ready) call write_reference(group_id, reference, status)
      call h5gclose_f(group_id, closed)
      if (status == 0) status = closed
    end if
    if (status == 0 .and. has_member(file_id, 'restart')) call h5ldelete_f(file_id, 'restart', status)
    if (status == 0) call h5lmove_f(file_id, 'restart_new', file_id, 'restart', status)
    if (status == 0) call h5fflush_f(file_id, H5F_SCOPE_GLOBAL_F, status)
    if (status /= 0) call fatal_error(error, status_io_error, 'cannot write the restart record of frame ' // &
      to_text(scalars%frame))
  end subroutine restart_write

  subroutine write_scalars(group_id, scalars, p, status)
    integer(hid_t), intent(in) :: group_id
    type(restart_scalars_t), intent(in) :: scalars
    type(particles_t), intent(in) :: p
    integer, intent(out) :: status
    integer :: k, values(size(trait_names))

    call put_scalar(group_id, 'frame', scalars%frame, status)
    if (status == 0) call put_scalar(group_id, 'step', scalars%step, status)
    if (status == 0) call put_scalar(group_id, 'removed_count', scalars%removed_count, status)
    if (status == 0) call put_scalar(group_id, 'wall_returns', scalars%wall_returns, status)
    if (status == 0) call put_scalar(group_id, 'time', scalars%time, status)
    if (status == 0) call put_scalar(group_id, 'dt', scalars%dt, status)
    if (status == 0) call put_scalar(group_id, 'dt_previous', scalars%dt_previous, status)
    if (status == 0) call put_scalar(group_id, 'dt_floor', scalars%dt_floor, status)
    if (status == 0) call put_scalar(group_id, 'next_output_time', scalars%next_output_time, status)
    if (status == 0) call put_scalar(group_id, 'removed_mass', scalars%removed_mass, status)
    if (status == 0) call put_array(group_id, 'wall_times', scalars%phase_seconds, status)
    if (status == 0) call put_scalar(group_id, 'n', p%n, status)
    values = traits(p)
    do k = 1, size(trait_names)
      if (status == 0) call put_scalar(group_id, trim(trait_names(k)), values(k), status)
    end do
  end subroutine write_scalars

  subroutine write_particles(parent_id, p, status)
    integer(hid_t), intent(in) :: parent_id
    type(particles_t), intent(inout) :: p
    integer, intent(out) :: status
    type(field_writer_t) :: writer
    integer :: closed

    call h5gcreate_f(parent_id, 'particles', writer%group, status)
    if (status /= 0) return
    call visit_fields(p, writer, present_only=.true.)
    status = writer%status
    call h5gclose_f(writer%group, closed)
    if (status == 0) status = closed
  end subroutine write_particles

  subroutine write_search(parent_id, search, status)
    integer(hid_t), intent(in) :: parent_id
    type(search_state_t), intent(in) :: search
    integer, intent(out) :: status
    integer(hid_t) :: group_id
    integer :: closed

    call h5gcreate_f(parent_id, 'search', group_id, status)
    if (status /= 0) return
    call put_scalar(group_id, 'valid', merge(1, 0, search%valid), status)
    if (status == 0) call put_scalar(group_id, 'sorted_before', merge(1, 0, search%sorted_before), status)
    if (status == 0) call put_scalar(group_id, 'steps_since', search%steps_since, status)
    if (status == 0) call put_scalar(group_id, 'steps_allowed', search%steps_allowed, status)
    if (status == 0) call put_scalar(group_id, 'global_searches', search%global_searches, status)
    if (status == 0) call put_scalar(group_id, 'insertion_sorts', search%insertion_sorts, status)
    if (status == 0) call put_scalar(group_id, 'radix_sorts', search%radix_sorts, status)
    if (status == 0) call put_scalar(group_id, 'skin', search%skin, status)
    if (search%valid) then
      if (status == 0 .and. allocated(search%x_at_search)) call put_array(group_id, 'x_at_search', &
        search%x_at_search, status)
      if (status == 0 .and. allocated(search%h_at_search)) call put_array(group_id, 'h_at_search', &
        search%h_at_search, status)
      if (status == 0 .and. allocated(search%candidate_start)) call put_array(group_id, 'candidate_start', &
        search%candidate_start, status)
      if (status == 0 .and. allocated(search%candidates)) call put_array(group_id, 'candidates', &
        search%candidates, status)
    end if
    call h5gclose_f(group_id, closed)
    if (status == 0) status = closed
  end subroutine write_search

  subroutine write_reference(parent_id, ref, status)
    integer(hid_t), intent(in) :: parent_id
    type(reference_state_t), intent(in) :: ref
    integer, intent(out) :: status
    integer(hid_t) :: group_id
    integer :: closed

    call h5gcreate_f(parent_id, 'reference', group_id, status)
    if (status /= 0) return
    call put_array(group_id, 'volume', ref%volume, status)
    if (status == 0) call put_array(group_id, 'rho0', ref%rho0, status)
    if (status == 0) call put_array(group_id, 'start', ref%start, status)
    if (status == 0) call put_array(group_id, 'neighbour', ref%neighbour, status)
    if (status == 0) call put_array(group_id, 'reverse', ref%reverse, status)
    if (status == 0) call put_array(group_id, 'kernel_gradient', ref%kernel_gradient, status)
    if (status == 0) call put_array(group_id, 'gradient', ref%gradient, status)
    if (status == 0) call put_array(group_id, 'piola', ref%piola, status)
    if (status == 0) call put_array(group_id, 'lambda', ref%lambda, status)
    if (status == 0) call put_array(group_id, 'mu', ref%mu, status)
    call h5gclose_f(group_id, closed)
    if (status == 0) status = closed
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
    integer(hid_t) :: group_id
    integer :: status, closed, n, k, stored, values(size(trait_names))

    if (.not. has_member(file_id, 'restart')) then
      call fatal_error(error, status_case_error, "'" // path // "' has no restart record (no frame was " // &
        'completed, or the file was not written by sphsim)')
      return
    end if
    call h5gopen_f(file_id, 'restart', group_id, status)
    if (status == 0) call read_scalars(group_id, scalars, n, status)
    values = traits(p)
    do k = 1, size(trait_names)
      if (status /= 0) exit
      call get_scalar(group_id, trim(trait_names(k)), stored, status)
      if (status == 0 .and. stored /= values(k)) then
        call fatal_error(error, status_case_error, "'" // path // "' was written by a different case: its " // &
          trim(trait_names(k)) // ' is ' // to_text(stored) // ', the case gives ' // to_text(values(k)))
        call h5gclose_f(group_id, closed)
        return
      end if
    end do
    if (status == 0) call read_particles(group_id, n, p, error)
    if (allocated(error)) then
      error%message = "'" // path // "': " // error%message
      call h5gclose_f(group_id, closed)
      return
    end if
    if (status == 0) call read_search(group_id, search, status)
    if (status == 0 .and. has_member(group_id, 'reference')) call read_reference(group_id, n, reference, status)
    call h5gclose_f(group_id, closed)
    if (status == 0) status = closed
    if (status /= 0) call fatal_error(error, status_io_error, "cannot read the restart record of '" // path // "'")
  end subroutine restart_read

  subroutine read_scalars(group_id, scalars, n, status)
    integer(hid_t), intent(in) :: group_id
    type(restart_scalars_t), intent(inout) :: scalars
    integer, intent(out) :: n, status
    real(dp), allocatable :: wall(:)

    call get_scalar(group_id, 'frame', scalars%frame, status)
    if (status == 0) call get_scalar(group_id, 'step', scalars%step, status)
    if (status == 0) call get_scalar(group_id, 'removed_count', scalars%removed_count, status)
    if (status == 0) call get_scalar(group_id, 'wall_returns', scalars%wall_returns, status)
    if (status == 0) call get_scalar(group_id, 'time', scalars%time, status)
    if (status == 0) call get_scalar(group_id, 'dt', scalars%dt, status)
    if (status == 0) call get_scalar(group_id, 'dt_previous', scalars%dt_previous, status)
    if (status == 0) call get_scalar(group_id, 'dt_floor', scalars%dt_floor, status)
    if (status == 0) call get_scalar(group_id, 'next_output_time', scalars%next_output_time, status)
    if (status == 0) call get_scalar(group_id, 'removed_mass', scalars%removed_mass, status)
    allocate (wall(size(scalars%phase_seconds)))
    if (status == 0) call get_array(group_id, 'wall_times', wall, size(scalars%phase_seconds), status)
    if (status == 0 .and. size(wall) == size(scalars%phase_seconds)) scalars%phase_seconds = wall
    if (status == 0) call get_scalar(group_id, 'n', n, status)
  end subroutine read_scalars

  subroutine read_particles(parent_id, n, p, error)
    integer(hid_t), intent(in) :: parent_id
    integer, intent(in) :: n
    type(particles_t), intent(inout) :: p
    type(error_t), allocatable, intent(out) :: error
    type(field_reader_t) :: reader
    integer :: status, closed

    call h5gopen_f(parent_id, 'particles', reader%group, status)
    if (status /= 0) then
      call fatal_error(error, status_io_error, 'the restart record has no particles')
      return
    end if
    reader%n = n
    call visit_fields(p, reader, present_only=.true.)
    call h5gclose_f(reader%group, closed)
    if (allocated(reader%bad)) then
      call fatal_error(error, status_case_error, 'the restart field ' // reader%bad // ' does not hold ' // &
        to_text(n) // ' particles')
    else if (reader%status /= 0) then
      call fatal_error(error, status_io_error, 'cannot read the restart fields')
    end if
    p%n = n
  end subroutine read_particles

  subroutine read_search(parent_id, search, status)
    integer(hid_t), intent(in) :: parent_id
    type(search_state_t), intent(inout) :: search
    integer, intent(out) :: status
    integer(hid_t) :: group_id
    integer :: flag, closed

    call h5gopen_f(parent_id, 'search', group_id, status)
    if (status /= 0) return
    call get_scalar(group_id, 'valid', flag, status)
    search%valid = flag == 1
    if (status == 0) call get_scalar(group_id, 'sorted_before', flag, status)
    search%sorted_before = flag == 1
    if (status == 0) call get_scalar(group_id, 'steps_since', search%steps_since, status)
    if (status == 0) call get_scalar(group_id, 'steps_allowed', search%steps_allowed, status)
    if (status == 0) call get_scalar(group_id, 'global_searches', search%global_searches, status)
    if (status == 0) call get_scalar(group_id, 'insertion_sorts', search%insertion_sorts, status)
    if (status == 0) call get_scalar(group_id, 'radix_sorts', search%radix_sorts, status)
    if (status == 0) call get_scalar(group_id, 'skin', search%skin, status)
    if (search%valid .and. status == 0) then
      call ensure2(search%x_at_search)
      call ensure(search%h_at_search)
      call ensure_int(search%candidate_start)
      call ensure_int(search%candidates)
      call get_array(group_id, 'x_at_search', search%x_at_search, 0, status)
      if (status == 0) call get_array(group_id, 'h_at_search', search%h_at_search, 0, status)
      if (status == 0) call get_array(group_id, 'candidate_start', search%candidate_start, 0, status)
      if (status == 0) call get_array(group_id, 'candidates', search%candidates, 0, status)
    end if
    call h5gclose_f(group_id, closed)
    if (status == 0) status = closed
  end subroutine read_search

  subroutine read_reference(parent_id, n, ref, status)
    integer(hid_t), intent(in) :: parent_id
    integer, intent(in) :: n
    type(reference_state_t), intent(inout) :: ref
    integer, intent(out) :: status
    integer(hid_t) :: group_id
    integer :: closed

    call h5gopen_f(parent_id, 'reference', group_id, status)
    if (status /= 0) return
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
    call get_array(group_id, 'volume', ref%volume, n, status)
    if (status == 0) call get_array(group_id, 'rho0', ref%rho0, n, status)
    if (status == 0) call get_array(group_id, 'start', ref%start, 0, status)
    if (status == 0) call get_array(group_id, 'neighbour', ref%neighbour, 0, status)
    if (status == 0) call get_array(group_id, 'reverse', ref%reverse, 0, status)
    if (status == 0) call get_array(group_id, 'kernel_gradient', ref%kernel_gradient, 0, status)
    if (status == 0) call get_array(group_id, 'gradient', ref%gradient, 0, status)
    if (status == 0) call get_array(group_id, 'piola', ref%piola, n, status)
    if (status == 0) call get_array(group_id, 'lambda', ref%lambda, n, status)
    if (status == 0) call get_array(group_id, 'mu', ref%mu, n, status)
    ref%ready = status == 0
    call h5gclose_f(group_id, closed)
    if (status == 0) status = closed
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

  ! ---- the field visitors

  subroutine note_status(status, bad_status)
    integer, intent(in) :: status
    integer, intent(inout) :: bad_status
    if (bad_status == 0) bad_status = status
  end subroutine note_status

  subroutine write_real1(self, info, a)
    class(field_writer_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:)
    integer :: status
    if (.not. info%restart) return
    call put_array(self%group, trim(info%name), a, status)
    call note_status(status, self%status)
  end subroutine write_real1

  subroutine write_real2(self, info, a)
    class(field_writer_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :)
    integer :: status
    if (.not. info%restart) return
    call put_array(self%group, trim(info%name), a, status)
    call note_status(status, self%status)
  end subroutine write_real2

  subroutine write_real3(self, info, a)
    class(field_writer_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :, :)
    integer :: status
    if (.not. info%restart) return
    call put_array(self%group, trim(info%name), a, status)
    call note_status(status, self%status)
  end subroutine write_real3

  subroutine write_int1(self, info, a)
    class(field_writer_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    integer, allocatable, intent(inout) :: a(:)
    integer :: status
    if (.not. info%restart) return
    call put_array(self%group, trim(info%name), a, status)
    call note_status(status, self%status)
  end subroutine write_int1

  subroutine check_count(self, info, count)
    class(field_reader_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    integer, intent(in) :: count
    if (count /= self%n .and. .not. allocated(self%bad)) self%bad = trim(info%name)
  end subroutine check_count

  subroutine read_real1(self, info, a)
    class(field_reader_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:)
    integer :: status
    if (.not. info%restart) return
    call get_array(self%group, trim(info%name), a, self%n, status)
    call note_status(status, self%status)
    call check_count(self, info, size(a))
  end subroutine read_real1

  subroutine read_real2(self, info, a)
    class(field_reader_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :)
    integer :: status
    if (.not. info%restart) return
    call get_array(self%group, trim(info%name), a, self%n, status)
    call note_status(status, self%status)
    call check_count(self, info, size(a, 2))
  end subroutine read_real2

  subroutine read_real3(self, info, a)
    class(field_reader_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :, :)
    integer :: status
    if (.not. info%restart) return
    call get_array(self%group, trim(info%name), a, self%n, status)
    call note_status(status, self%status)
    call check_count(self, info, size(a, 3))
  end subroutine read_real3

  subroutine read_int1(self, info, a)
    class(field_reader_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    integer, allocatable, intent(inout) :: a(:)
    integer :: status
    if (.not. info%restart) return
    call get_array(self%group, trim(info%name), a, self%n, status)
    call note_status(status, self%status)
    call check_count(self, info, size(a))
  end subroutine read_int1

end module restart_state
