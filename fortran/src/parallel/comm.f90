!> The communication layer: the solver asks this module, and only this one, about ranks. Its
!> interface is declared here once; a build with MPI implements it in the submodule comm_mpi
!> (mpi_f08), a build without MPI in comm_serial (one rank), and meson compiles one of the two,
!> so the solver has no preprocessor branches and the two cannot drift apart.
module comm
  use kinds, only: dp, i8
  implicit none
  private
  public :: comm_init, comm_finalize, comm_rank, comm_size, comm_active, comm_built_with_mpi, comm_library
  public :: comm_min, comm_max, comm_sum, comm_any, comm_allgather, comm_alltoall, comm_alltoallv
  public :: comm_exchange, comm_gatherv, comm_bcast_text, comm_time

  !> The smallest, largest or summed value over every rank (one rank: the value itself).
  interface comm_min
    module procedure min_real, min_int
  end interface comm_min
  interface comm_max
    module procedure max_real, max_int
  end interface comm_max
  interface comm_sum
    module procedure sum_real, sum_int, sum_int8
  end interface comm_sum
  !> Every rank's `values` side by side: out(:, r + 1) is rank r's.
  interface comm_allgather
    module procedure allgather_int, allgather_real, allgather_int8
  end interface comm_allgather
  !> Personalised all-to-all: send_counts(r + 1) values of `send`, in rank order, go to rank r;
  !> `received` holds what comes from each rank, in rank order.
  interface comm_alltoallv
    module procedure alltoallv_real, alltoallv_int8
  end interface comm_alltoallv

  interface
    module logical function comm_built_with_mpi()
    end function comm_built_with_mpi

    !> The MPI library's own name and version (for `sphsim --version`); 'none' without MPI.
    module function comm_library() result(text)
      character(len=:), allocatable :: text
    end function comm_library

    !> Start MPI when a launcher started this process on several ranks.
    module subroutine comm_init()
    end subroutine comm_init

    module subroutine comm_finalize()
    end subroutine comm_finalize

    module integer function comm_rank()
    end function comm_rank

    module integer function comm_size()
    end function comm_size

    !> Whether there is more than one rank.
    module logical function comm_active()
    end function comm_active

    module real(dp) function comm_time()
    end function comm_time

    !> `value` combined over every rank by the minimum (0), maximum (1) or sum (2).
    module real(dp) function reduce_real(value, op) result(out)
      real(dp), intent(in) :: value
      integer, intent(in) :: op
    end function reduce_real

    module integer function reduce_int(value, op) result(out)
      integer, intent(in) :: value, op
    end function reduce_int

    module integer(i8) function sum_int8(value) result(out)
      integer(i8), intent(in) :: value
    end function sum_int8

    module logical function comm_any(value) result(out)
      logical, intent(in) :: value
    end function comm_any

    module subroutine allgather_int(values, out)
      integer, intent(in) :: values(:)
      integer, allocatable, intent(out) :: out(:, :)
    end subroutine allgather_int

    module subroutine allgather_int8(values, out)
      integer(i8), intent(in) :: values(:)
      integer(i8), allocatable, intent(out) :: out(:, :)
    end subroutine allgather_int8

    module subroutine allgather_real(values, out)
      real(dp), intent(in) :: values(:)
      real(dp), allocatable, intent(out) :: out(:, :)
    end subroutine allgather_real

    !> send(r + 1) values go to rank r; returns what each rank sends here.
    module function comm_alltoall(send) result(received)
      integer, intent(in) :: send(:)
      integer :: received(size(send))
    end function comm_alltoall

    module subroutine alltoallv_real(send, send_counts, received, receive_counts)
      real(dp), intent(in) :: send(:)
      integer, intent(in) :: send_counts(:), receive_counts(:)
      real(dp), allocatable, intent(out) :: received(:)
    end subroutine alltoallv_real

    module subroutine alltoallv_int8(send, send_counts, received, receive_counts)
      integer(i8), intent(in) :: send(:)
      integer, intent(in) :: send_counts(:), receive_counts(:)
      integer(i8), allocatable, intent(out) :: received(:)
    end subroutine alltoallv_int8

    !> Neighbour exchange: like alltoallv, but only the ranks with something to send or receive
    !> talk (a halo has a few neighbours, not all ranks).
    module subroutine comm_exchange(send, send_counts, received, receive_counts)
      real(dp), intent(in), contiguous, target, asynchronous :: send(:)
      integer, intent(in) :: send_counts(:), receive_counts(:)
      real(dp), intent(inout), contiguous, target, asynchronous :: received(:)
    end subroutine comm_exchange

    !> Rank 0 receives every rank's `values` one after another (rank order); other ranks get an
    !> empty array.
    module subroutine comm_gatherv(values, gathered)
      real(dp), intent(in) :: values(:)
      real(dp), allocatable, intent(out) :: gathered(:)
    end subroutine comm_gatherv

    !> Rank `root`'s text on every rank.
    module subroutine comm_bcast_text(text, root)
      character(len=:), allocatable, intent(inout) :: text
      integer, intent(in) :: root
    end subroutine comm_bcast_text
  end interface

  integer, parameter :: op_min = 0, op_max = 1, op_sum = 2

contains

  real(dp) function min_real(value)
    real(dp), intent(in) :: value
    min_real = reduce_real(value, op_min)
  end function min_real

  real(dp) function max_real(value)
    real(dp), intent(in) :: value
    max_real = reduce_real(value, op_max)
  end function max_real

  real(dp) function sum_real(value)
    real(dp), intent(in) :: value
    sum_real = reduce_real(value, op_sum)
  end function sum_real

  integer function min_int(value)
    integer, intent(in) :: value
    min_int = reduce_int(value, op_min)
  end function min_int

  integer function max_int(value)
    integer, intent(in) :: value
    max_int = reduce_int(value, op_max)
  end function max_int

  integer function sum_int(value)
    integer, intent(in) :: value
    sum_int = reduce_int(value, op_sum)
  end function sum_int

end module comm
