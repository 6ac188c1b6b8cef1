!> The implementation behind the f2py API module pysph_api (which f2py scans and must stay
!> trivial): handles, status codes and messages instead of stops.
module api_backend
  use kinds, only: dp
  use errors, only: error_t, status_ok, status_case_error
  use simulation, only: simulation_t, simulation_init, simulation_advance, simulation_finish, &
    simulation_field, simulation_synchronise, simulation_is_finished
  use simulation_handles, only: new_handle, get_simulation, free_handle, valid_handle
  use case_type, only: case_t
  use case_reader, only: read_case
  use parameters, only: describe_parameters
  use kernel, only: kernel_w_dwdr, kernel_cubic_spline, kernel_quintic_spline, kernel_wendland_c2
  implicit none
  private
  public :: backend_create, backend_check_case, backend_advance, backend_finish, backend_info, backend_get_field
  public :: backend_describe, backend_kernel, backend_threads

  integer, parameter :: message_length = 2048

contains

  subroutine backend_create(case_path, out_path, handle, status, message)
    character(len=*), intent(in) :: case_path, out_path
    integer, intent(out) :: handle, status
    character(len=message_length), intent(out) :: message
    type(error_t), allocatable :: error
    type(simulation_t), pointer :: sim

    handle = new_handle()
    sim => get_simulation(handle)
    call simulation_init(sim, case_path, out_path, error)
    call report(error, status, message)
    if (status /= status_ok) then
      ! Close what was opened; the failure is recorded in the file where there is one.
      block
        type(error_t), allocatable :: ignored
        call simulation_finish(sim, ignored)
      end block
      call free_handle(handle)
      handle = 0
    end if
  end subroutine backend_create

  subroutine backend_check_case(case_path, status, message)
    character(len=*), intent(in) :: case_path
    integer, intent(out) :: status
    character(len=message_length), intent(out) :: message
    type(error_t), allocatable :: error
    type(case_t) :: case

    call read_case(case_path, case, error)
    call report(error, status, message)
  end subroutine backend_check_case

  subroutine backend_advance(handle, n_steps, t_target, status, message)
    integer, intent(in) :: handle, n_steps
    real(dp), intent(in) :: t_target
    integer, intent(out) :: status
    character(len=message_length), intent(out) :: message
    type(error_t), allocatable :: error

    if (.not. checked(handle, status, message)) return
    call simulation_advance(get_simulation(handle), n_steps, t_target, error)
    call report(error, status, message)
  end subroutine backend_advance

  subroutine backend_finish(handle, status, message)
    integer, intent(in) :: handle
    integer, intent(out) :: status
    character(len=message_length), intent(out) :: message
    type(error_t), allocatable :: error

    if (.not. checked(handle, status, message)) return
    call simulation_finish(get_simulation(handle), error)
    call report(error, status, message)
    call free_handle(handle)
  end subroutine backend_finish

  subroutine backend_info(handle, n_particles, n_dimension, step, time, dt, t_end, max_steps, finished)
    integer, intent(in) :: handle
    integer, intent(out) :: n_particles, n_dimension, step, max_steps, finished
    real(dp), intent(out) :: time, dt, t_end
    type(simulation_t), pointer :: sim

    n_particles = 0; n_dimension = 0; step = 0; max_steps = 0; finished = 0
    time = 0.0_dp; dt = 0.0_dp; t_end = 0.0_dp
    if (.not. valid_handle(handle)) return
    sim => get_simulation(handle)
    n_particles = sim%p%n
    n_dimension = sim%p%dim
    step = sim%step
    time = sim%time
    dt = sim%dt
    t_end = sim%case%run%t_end
    max_steps = sim%case%run%n_steps
    if (simulation_is_finished(sim)) finished = 1
  end subroutine backend_info

  !> A field of the state at the current time (rates are evaluated first if needed).
  subroutine backend_get_field(handle, name, n, values, status, message)
    integer, intent(in) :: handle, n
    character(len=*), intent(in) :: name
    real(dp), intent(out) :: values(n)
    integer, intent(out) :: status
    character(len=message_length), intent(out) :: message
    type(error_t), allocatable :: error
    type(simulation_t), pointer :: sim

    values = 0.0_dp
    if (.not. checked(handle, status, message)) return
    sim => get_simulation(handle)
    if (.not. sim%failed) call simulation_synchronise(sim, error)
    if (.not. allocated(error)) call simulation_field(sim, name, values, error)
    call report(error, status, message)
  end subroutine backend_get_field

  subroutine backend_describe(path, fmt, status, message)
    character(len=*), intent(in) :: path, fmt
    integer, intent(out) :: status
    character(len=message_length), intent(out) :: message
    integer :: unit, iostat

    message = ''
    open (newunit=unit, file=path, status='replace', action='write', iostat=iostat)
    if (iostat /= 0) then
      status = 4
      message = "cannot write '" // path // "'"
      return
    end if
    call describe_parameters(unit, fmt == 'markdown')
    close (unit)
    status = status_ok
  end subroutine backend_describe

  !> A kernel value, for tests of the kernels and of the double-precision mapping.
  subroutine backend_kernel(kernel_name, dim, r, h, w, dwdr, status)
    character(len=*), intent(in) :: kernel_name
    integer, intent(in) :: dim
    real(dp), intent(in) :: r, h
    real(dp), intent(out) :: w, dwdr
    integer, intent(out) :: status
    integer :: kernel_id

    w = 0.0_dp
    dwdr = 0.0_dp
    status = status_ok
    select case (kernel_name)
    case ('cubic_spline')
      kernel_id = kernel_cubic_spline
    case ('quintic_spline')
      kernel_id = kernel_quintic_spline
    case ('wendland_c2')
      kernel_id = kernel_wendland_c2
    case default
      status = status_case_error
      return
    end select
    if (dim < 1 .or. dim > 3 .or. h <= 0.0_dp .or. r < 0.0_dp) then
      status = status_case_error
      return
    end if
    call kernel_w_dwdr(kernel_id, dim, r, h, w, dwdr)
  end subroutine backend_kernel

  subroutine backend_threads(threads)
    !$ use omp_lib, only: omp_get_max_threads
    integer, intent(out) :: threads
    threads = 1
    !$ threads = omp_get_max_threads()
  end subroutine backend_threads

  logical function checked(handle, status, message)
    integer, intent(in) :: handle
    integer, intent(out) :: status
    character(len=message_length), intent(out) :: message

    checked = valid_handle(handle)
    status = status_ok
    message = ''
    if (.not. checked) then
      status = status_case_error
      message = 'invalid simulation handle (already finished or never created)'
    end if
  end function checked

  subroutine report(error, status, message)
    type(error_t), allocatable, intent(in) :: error
    integer, intent(out) :: status
    character(len=message_length), intent(out) :: message

    status = status_ok
    message = ''
    if (allocated(error)) then
      status = error%status
      message = error%message
    end if
  end subroutine report

end module api_backend
