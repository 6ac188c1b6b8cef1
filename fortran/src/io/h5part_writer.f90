!> Results in HDF5 with the H5Part layout (ParaView and VisIt read it directly): one group
!> `Step#<k>` per frame with attribute `TimeValue` and 1-D datasets per field, in particle-id
!> order; `/case` holds the case text and every resolved parameter as attributes; `/run` holds
!> the code version, status and timings. The file is flushed after every frame, so a run that
!> is killed loses at most the frame being written. Each flushed frame is also added to the
!> XDMF sidecar `<stem>.xmf` (module xdmf_writer), which ParaView opens as a time series.
module h5part_writer
  use hdf5
  use kinds, only: dp
  use errors, only: error_t, fatal_error, status_io_error
  use strings, only: to_text
  use case_type, only: case_t
  use parameters, only: kind_string
  use version, only: code_version
  use xdmf_writer, only: xdmf_sidecar_t, xdmf_start, xdmf_add_frame
  use, intrinsic :: iso_c_binding, only: c_ptr, c_loc, c_null_ptr
  use hdf5_arrays, only: hdf5_group_t, has_member, get_scalar, member_length, put_data, write_string_attribute, &
    write_real_attribute, write_integer_attribute
  implicit none
  private
  public :: h5part_file_t, h5part_create, h5part_open_existing, h5part_resume_after, h5part_write_frame, h5part_write_run, h5part_close
  public :: run_record_t

  type :: h5part_file_t
    integer(hid_t) :: file_id = -1
    integer(hid_t) :: run_id = -1
    integer :: frames = 0
    logical :: is_open = .false.
    character(len=:), allocatable :: path
    type(xdmf_sidecar_t) :: sidecar
  end type h5part_file_t

  !> What /run records.
  type :: run_record_t
    character(len=:), allocatable :: status
    integer :: steps = 0
    real(dp) :: time = 0.0_dp
    integer :: threads = 1
    real(dp) :: phase_seconds(7) = 0.0_dp   !< wall-clock time of search, density, forces, update, output, total, stress
    integer :: counters(4) = 0     !< global searches, insertion sorts, radix sorts, wall returns
    integer :: ranks = 1           !< MPI ranks
    !> per rank of an MPI run (ranks, 6): owned particles, halo particles, seconds of halo
    !> exchange, seconds of global searches (sort, migration, halo build), times the ranges
    !> were cut, work (pairs + particles of the owned particles)
    real(dp), allocatable :: rank_load(:, :)
  end type run_record_t

  character(len=*), parameter :: counter_names(4) = [character(len=24) :: 'search_global', &
    'search_insertion_sorts', 'search_radix_sorts', 'wall_returns']
  character(len=*), parameter :: rank_load_names(6) = [character(len=24) :: 'rank_particles', 'rank_halo', &
    'rank_exchange_seconds', 'rank_migration_seconds', 'rank_cuts', 'rank_work']
  character(len=*), parameter :: phase_names(7) = [character(len=12) :: 'wall_search', 'wall_density', &
    'wall_forces', 'wall_update', 'wall_output', 'wall_total', 'wall_stress']

contains

  subroutine h5part_create(file, path, case, error)
    type(h5part_file_t), intent(inout) :: file
    character(len=*), intent(in) :: path
    type(case_t), intent(in) :: case
    type(error_t), allocatable, intent(out) :: error
    integer :: status, k
    integer(hid_t) :: case_id

    file%path = path
    call h5open_f(status)
    if (status /= 0) then
      call fatal_error(error, status_io_error, 'cannot initialise the HDF5 library')
      return
    end if
    call h5fcreate_f(path, H5F_ACC_TRUNC_F, file%file_id, status)
    if (status /= 0) then
      call fatal_error(error, status_io_error, "cannot create results file '" // path // "'")
      return
    end if
    file%is_open = .true.
    file%frames = 0

    call h5gcreate_f(file%file_id, 'case', case_id, status)
    if (status == 0) call write_string_attribute(case_id, 'text', case%text, status)
    if (status == 0) call write_string_attribute(case_id, 'path', case%path, status)
    do k = 1, size(case%resolved)
      if (status /= 0) exit
      if (case%resolved(k)%kind == kind_string) then
        call write_string_attribute(case_id, case%resolved(k)%key, case%resolved(k)%text, status)
      else if (size(case%resolved(k)%values) == 1 .and. is_whole(case%resolved(k)%values(1)) .and. &
               is_integer_kind(case%resolved(k)%kind)) then
        call write_integer_attribute(case_id, case%resolved(k)%key, nint(case%resolved(k)%values(1)), status)
      else
        call write_real_attribute(case_id, case%resolved(k)%key, case%resolved(k)%values, status)
      end if
    end do
    if (status == 0) call h5gclose_f(case_id, status)
    if (status == 0) call h5gcreate_f(file%file_id, 'run', file%run_id, status)
    if (status == 0) call write_string_attribute(file%run_id, 'code_version', code_version, status)
    if (status /= 0) then
      call fatal_error(error, status_io_error, "cannot write the case record to '" // path // "'")
      return
    end if
    call xdmf_start(file%sidecar, path, error)
  end subroutine h5part_create

  !> Open the results file of an earlier run to continue it (h5part_resume_after follows).
  subroutine h5part_open_existing(file, path, error)
    type(h5part_file_t), intent(inout) :: file
    character(len=*), intent(in) :: path
    type(error_t), allocatable, intent(out) :: error
    integer :: status

    file%path = path
    call h5open_f(status)
    if (status == 0) call h5fopen_f(path, H5F_ACC_RDWR_F, file%file_id, status)
    if (status /= 0) then
      call fatal_error(error, status_io_error, "cannot open results file '" // path // "' to continue it")
      return
    end if
    file%is_open = .true.
    call h5gopen_f(file%file_id, 'run', file%run_id, status)
    if (status /= 0) then
      call fatal_error(error, status_io_error, "'" // path // "' has no /run record: not a results file of sphsim")
      call h5fclose_f(file%file_id, status)
      file%is_open = .false.
    end if
  end subroutine h5part_open_existing

  !> Keep frames 0 to `last_frame` of a reopened file: later ones (written after the restart
  !> record, or cut short) are removed, and the sidecar is rewritten for the frames kept, with
  !> the field names of the run.
  subroutine h5part_resume_after(file, last_frame, real_names, int_names, error)
    type(h5part_file_t), intent(inout) :: file
    integer, intent(in) :: last_frame
    character(len=*), intent(in) :: real_names(:), int_names(:)
    type(error_t), allocatable, intent(out) :: error
    integer :: status, k, count, closed
    type(hdf5_group_t) :: frame
    real(dp) :: time

    status = 0
    k = last_frame + 1
    do while (has_member(file%file_id, 'Step#' // to_text(k)))
      call h5ldelete_f(file%file_id, 'Step#' // to_text(k), status)
      if (status /= 0) exit
      k = k + 1
    end do
    if (status /= 0) then
      call fatal_error(error, status_io_error, "cannot remove the frames after Step#" // to_text(last_frame) // &
        " from '" // file%path // "'")
      return
    end if
    file%frames = last_frame + 1
    count = 0
    call xdmf_start(file%sidecar, file%path, error)
    do k = 0, last_frame
      if (allocated(error)) return
      call h5gopen_f(file%file_id, 'Step#' // to_text(k), frame%id, status)
      if (status /= 0) exit
      call get_scalar(frame, 'TimeValue', time)
      status = frame%status
      count = member_length(frame%id, 'id', 1)
      call h5gclose_f(frame%id, closed)
      if (status /= 0 .or. count < 0) exit
      call xdmf_add_frame(file%sidecar, time, count, real_names, int_names, error)
    end do
    if (status /= 0 .or. count < 0) call fatal_error(error, status_io_error, "frame Step#" // to_text(k) // &
      " of '" // file%path // "' is unreadable")
  end subroutine h5part_resume_after

  logical function is_whole(value)
    real(dp), intent(in) :: value
    is_whole = abs(value) < 2.0e9_dp .and. value == aint(value)
  end function is_whole

  logical function is_integer_kind(kind)
    use parameters, only: kind_integer
    integer, intent(in) :: kind
    is_integer_kind = kind == kind_integer
  end function is_integer_kind

  !> Write one frame. `real_fields`/`int_fields` are (n, k) with their names.
  subroutine h5part_write_frame(file, time, step, real_names, real_fields, int_names, int_fields, error, &
      removed_mass, removed_count)
    type(h5part_file_t), intent(inout) :: file
    real(dp), intent(in) :: time
    integer, intent(in) :: step
    real(dp), intent(in), optional :: removed_mass   !< mass removed from the domain so far
    integer, intent(in), optional :: removed_count
    character(len=*), intent(in) :: real_names(:), int_names(:)
    real(dp), intent(in), target, contiguous :: real_fields(:, :)
    integer, intent(in), target, contiguous :: int_fields(:, :)
    type(error_t), allocatable, intent(out) :: error
    type(hdf5_group_t) :: frame
    type(c_ptr) :: column
    integer(hsize_t) :: dims(1)
    integer :: status, k
    character(len=:), allocatable :: name

    name = 'Step#' // to_text(file%frames)
    call h5gcreate_f(file%file_id, name, frame%id, status)
    if (status == 0) call write_real_attribute(frame%id, 'TimeValue', [time], status)
    if (status == 0) call write_integer_attribute(frame%id, 'Step', step, status)
    if (present(removed_mass) .and. status == 0) call write_real_attribute(frame%id, 'RemovedMass', &
      [removed_mass], status)
    if (present(removed_count) .and. status == 0) call write_integer_attribute(frame%id, 'RemovedCount', &
      removed_count, status)
    ! a frame of no particles still has every dataset, with no elements
    frame%status = status
    dims(1) = size(real_fields, 1)
    column = c_null_ptr
    do k = 1, size(real_names)
      if (dims(1) > 0) column = c_loc(real_fields(1, k))
      call put_data(frame, trim(real_names(k)), H5T_NATIVE_DOUBLE, dims, column)
    end do
    do k = 1, size(int_names)
      if (dims(1) > 0) column = c_loc(int_fields(1, k))
      call put_data(frame, trim(int_names(k)), H5T_NATIVE_INTEGER, dims, column)
    end do
    status = frame%status
    if (status == 0) call h5gclose_f(frame%id, status)
    if (status == 0) call h5fflush_f(file%file_id, H5F_SCOPE_GLOBAL_F, status)
    if (status /= 0) then
      call fatal_error(error, status_io_error, "cannot write frame " // name // " to '" // file%path // "'")
      return
    end if
    file%frames = file%frames + 1
    ! only now, with the frame flushed, may the sidecar point readers at it
    call xdmf_add_frame(file%sidecar, time, size(real_fields, 1), real_names, int_names, error)
  end subroutine h5part_write_frame

  !> (Re)write the /run record and flush.
  subroutine h5part_write_run(file, record, error)
    type(h5part_file_t), intent(inout) :: file
    type(run_record_t), intent(in) :: record
    type(error_t), allocatable, intent(out) :: error
    integer :: status, k

    call write_string_attribute(file%run_id, 'status', record%status, status)
    if (status == 0) call write_integer_attribute(file%run_id, 'steps', record%steps, status)
    if (status == 0) call write_real_attribute(file%run_id, 'time', [record%time], status)
    if (status == 0) call write_integer_attribute(file%run_id, 'frames', file%frames, status)
    if (status == 0) call write_integer_attribute(file%run_id, 'threads', record%threads, status)
    if (status == 0) call write_integer_attribute(file%run_id, 'ranks', record%ranks, status)
    if (allocated(record%rank_load)) then
      do k = 1, size(rank_load_names)
        if (status == 0) call write_real_attribute(file%run_id, trim(rank_load_names(k)), record%rank_load(:, k), &
          status)
      end do
    end if
    do k = 1, size(phase_names)
      if (status == 0) call write_real_attribute(file%run_id, trim(phase_names(k)), [record%phase_seconds(k)], status)
    end do
    do k = 1, size(counter_names)
      if (status == 0) call write_integer_attribute(file%run_id, trim(counter_names(k)), record%counters(k), status)
    end do
    if (status == 0) call h5fflush_f(file%file_id, H5F_SCOPE_GLOBAL_F, status)
    if (status /= 0) call fatal_error(error, status_io_error, "cannot write the run record to '" // &
      file%path // "'")
  end subroutine h5part_write_run

  subroutine h5part_close(file)
    type(h5part_file_t), intent(inout) :: file
    integer :: status

    if (.not. file%is_open) return
    call h5gclose_f(file%run_id, status)
    call h5fclose_f(file%file_id, status)
    file%is_open = .false.
  end subroutine h5part_close

end module h5part_writer
