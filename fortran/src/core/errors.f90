!> Error reporting for library code, which never stops the program (inside f2py a stop would
!> kill Python). A routine that can fail takes `type(error_t), allocatable, intent(out) :: error`;
!> the caller checks `if (allocated(error)) return` and the top level turns it into an exit code
!> or a Python exception.
module errors
  implicit none
  private
  public :: error_t, fatal_error
  public :: status_ok, status_case_error, status_run_failure, status_io_error

  !> Status codes shared by the executable (exit status) and the Python layer (exception class).
  integer, parameter :: status_ok = 0
  integer, parameter :: status_case_error = 2   !< bad input: case file, parameter, value
  integer, parameter :: status_run_failure = 3  !< the simulation failed (non-finite value, dt collapse)
  integer, parameter :: status_io_error = 4     !< results file could not be written

  type :: error_t
    integer :: status = status_case_error
    character(len=:), allocatable :: message
  end type error_t

contains

  !> Create an error with a status code and a message.
  subroutine fatal_error(error, status, message)
    type(error_t), allocatable, intent(out) :: error
    integer, intent(in) :: status
    character(len=*), intent(in) :: message

    allocate (error)
    error%status = status
    error%message = message
  end subroutine fatal_error

end module errors
