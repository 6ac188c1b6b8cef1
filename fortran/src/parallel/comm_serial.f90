!> The communication layer of a build without MPI: one rank, the same interface as
!> comm_mpi.f90 (meson compiles one of the two), so the solver has no preprocessor branches.
module comm
  use kinds, only: dp, i8
  implicit none
  private
  public :: comm_init, comm_finalize, comm_rank, comm_size, comm_active, comm_built_with_mpi, comm_library
  public :: comm_min, comm_max, comm_sum, comm_any, comm_allgather, comm_alltoall, comm_alltoallv
  public :: comm_exchange, comm_gatherv, comm_bcast_text, comm_time

  interface comm_min
    module procedure same_real, same_int
  end interface comm_min
  interface comm_max
    module procedure same_real, same_int
  end interface comm_max
  interface comm_sum
    module procedure same_real, same_int, same_int8
  end interface comm_sum
  interface comm_allgather
    module procedure allgather_int, allgather_real, allgather_int8
  end interface comm_allgather
  interface comm_alltoallv
    module procedure alltoallv_real, alltoallv_int8
  end interface comm_alltoallv

contains

  logical function comm_built_with_mpi()
    comm_built_with_mpi = .false.
  end function comm_built_with_mpi

  function comm_library() result(text)
    character(len=:), allocatable :: text
    text = 'none'
  end function comm_library

  subroutine comm_init()
  end subroutine comm_init

  subroutine comm_finalize()
  end subroutine comm_finalize

  integer function comm_rank()
    comm_rank = 0
  end function comm_rank

  integer function comm_size()
    comm_size = 1
  end function comm_size

  logical function comm_active()
    comm_active = .false.
  end function comm_active

  real(dp) function comm_time()
    integer(i8) :: now, rate
    call system_clock(now, rate)
    comm_time = real(now, dp) / real(rate, dp)
  end function comm_time

  real(dp) function same_real(value) result(out)
    real(dp), intent(in) :: value
    out = value
  end function same_real

  integer function same_int(value) result(out)
    integer, intent(in) :: value
    out = value
  end function same_int

  integer(i8) function same_int8(value) result(out)
    integer(i8), intent(in) :: value
    out = value
  end function same_int8

  logical function comm_any(value) result(out)
    logical, intent(in) :: value
    out = value
  end function comm_any

  subroutine allgather_int(values, out)
    integer, intent(in) :: values(:)
    integer, allocatable, intent(out) :: out(:, :)
    allocate (out(size(values), 1))
    out(:, 1) = values
  end subroutine allgather_int

  subroutine allgather_int8(values, out)
    integer(i8), intent(in) :: values(:)
    integer(i8), allocatable, intent(out) :: out(:, :)
    allocate (out(size(values), 1))
    out(:, 1) = values
  end subroutine allgather_int8

  subroutine allgather_real(values, out)
    real(dp), intent(in) :: values(:)
    real(dp), allocatable, intent(out) :: out(:, :)
    allocate (out(size(values), 1))
    out(:, 1) = values
  end subroutine allgather_real

  function comm_alltoall(send) result(received)
    integer, intent(in) :: send(:)
    integer :: received(size(send))
    received = send
  end function comm_alltoall

  subroutine alltoallv_real(send, send_counts, received, receive_counts)
    real(dp), intent(in) :: send(:)
    integer, intent(in) :: send_counts(:), receive_counts(:)
    real(dp), allocatable, intent(out) :: received(:)
    received = send(1:sum(receive_counts))
  end subroutine alltoallv_real

  subroutine alltoallv_int8(send, send_counts, received, receive_counts)
    integer(i8), intent(in) :: send(:)
    integer, intent(in) :: send_counts(:), receive_counts(:)
    integer(i8), allocatable, intent(out) :: received(:)
    received = send(1:sum(receive_counts))
  end subroutine alltoallv_int8

  subroutine comm_exchange(send, send_counts, received, receive_counts)
    real(dp), intent(in), contiguous :: send(:)
    integer, intent(in) :: send_counts(:), receive_counts(:)
    real(dp), intent(inout), contiguous :: received(:)
    received(1:sum(receive_counts)) = send(1:sum(receive_counts))
  end subroutine comm_exchange

  subroutine comm_gatherv(values, gathered)
    real(dp), intent(in) :: values(:)
    real(dp), allocatable, intent(out) :: gathered(:)
    gathered = values
  end subroutine comm_gatherv

  subroutine comm_bcast_text(text, root)
    character(len=:), allocatable, intent(inout) :: text
    integer, intent(in) :: root
  end subroutine comm_bcast_text

end module comm
