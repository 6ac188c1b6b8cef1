!> The communication layer of an MPI build (mpi_f08). The solver asks this module, and only
!> this one, about ranks; the serial build compiles comm_serial.f90 instead, with the same
!> interface. MPI is started only when an MPI launcher started the program (its environment
!> says how many ranks there are): a plain `sphsim CASE` and the Python extension stay one
!> process without MPI, and every call below then acts on one rank.
module comm
  use mpi_f08
  use kinds, only: dp, i8
  implicit none
  private
  public :: comm_init, comm_finalize, comm_rank, comm_size, comm_active, comm_built_with_mpi, comm_library
  public :: comm_min, comm_max, comm_sum, comm_any, comm_allgather, comm_alltoall, comm_alltoallv
  public :: comm_exchange, comm_gatherv, comm_bcast_text, comm_time

  logical, save :: started = .false.
  integer, save :: my_rank = 0, n_ranks = 1

  interface comm_min
    module procedure min_real, min_int
  end interface comm_min
  interface comm_max
    module procedure max_real, max_int
  end interface comm_max
  interface comm_sum
    module procedure sum_real, sum_int, sum_int8
  end interface comm_sum
  interface comm_allgather
    module procedure allgather_int, allgather_real, allgather_int8
  end interface comm_allgather
  interface comm_alltoallv
    module procedure alltoallv_real, alltoallv_int8
  end interface comm_alltoallv

contains

  logical function comm_built_with_mpi()
    comm_built_with_mpi = .true.
  end function comm_built_with_mpi

  !> The MPI library's own name and version (for `sphsim --version`).
  function comm_library() result(text)
    character(len=:), allocatable :: text
    character(len=MPI_MAX_LIBRARY_VERSION_STRING) :: version
    integer :: length

    call MPI_Get_library_version(version, length)
    text = version(1:min(length, index(version(1:length) // new_line('a'), new_line('a')) - 1))
  end function comm_library

  !> Start MPI when a launcher started this process on several ranks (Open MPI:
  !> OMPI_COMM_WORLD_SIZE; MPICH, Intel MPI: PMI_SIZE); otherwise (no launcher, or one rank)
  !> stay serial.
  subroutine comm_init()
    character(len=*), parameter :: names(2) = [character(len=20) :: 'OMPI_COMM_WORLD_SIZE', 'PMI_SIZE']
    character(len=32) :: text
    integer :: k, length, status, ranks, provided
    logical :: launched

    launched = .false.
    do k = 1, size(names)
      call get_environment_variable(trim(names(k)), text, length, status)
      if (status /= 0 .or. length == 0) cycle
      read (text, *, iostat=status) ranks
      if (status == 0 .and. ranks > 1) launched = .true.
    end do
    if (.not. launched) return
    ! threads run inside a rank between the calls; only the main thread talks to MPI
    call MPI_Init_thread(MPI_THREAD_FUNNELED, provided)
    started = .true.
    call MPI_Comm_rank(MPI_COMM_WORLD, my_rank)
    call MPI_Comm_size(MPI_COMM_WORLD, n_ranks)
  end subroutine comm_init

  subroutine comm_finalize()
    if (started) call MPI_Finalize()
    started = .false.
  end subroutine comm_finalize

  integer function comm_rank()
    comm_rank = my_rank
  end function comm_rank

  integer function comm_size()
    comm_size = n_ranks
  end function comm_size

  !> Whether there is more than one rank.
  logical function comm_active()
    comm_active = started .and. n_ranks > 1
  end function comm_active

  real(dp) function comm_time()
    comm_time = MPI_Wtime()
  end function comm_time

  real(dp) function min_real(value) result(out)
    real(dp), intent(in) :: value
    out = reduce_real(value, MPI_MIN)
  end function min_real

  real(dp) function max_real(value) result(out)
    real(dp), intent(in) :: value
    out = reduce_real(value, MPI_MAX)
  end function max_real

  real(dp) function sum_real(value) result(out)
    real(dp), intent(in) :: value
    out = reduce_real(value, MPI_SUM)
  end function sum_real

  integer function min_int(value) result(out)
    integer, intent(in) :: value
    out = reduce_int(value, MPI_MIN)
  end function min_int

  integer function max_int(value) result(out)
    integer, intent(in) :: value
    out = reduce_int(value, MPI_MAX)
  end function max_int

  integer function sum_int(value) result(out)
    integer, intent(in) :: value
    out = reduce_int(value, MPI_SUM)
  end function sum_int

  integer(i8) function sum_int8(value) result(out)
    integer(i8), intent(in) :: value
    out = value
    if (comm_active()) call MPI_Allreduce(value, out, 1, MPI_INTEGER8, MPI_SUM, MPI_COMM_WORLD)
  end function sum_int8

  !> `value` combined over every rank by `op` (one rank: the value itself).
  real(dp) function reduce_real(value, op) result(out)
    real(dp), intent(in) :: value
    type(MPI_Op), intent(in) :: op
    out = value
    if (comm_active()) call MPI_Allreduce(value, out, 1, MPI_DOUBLE_PRECISION, op, MPI_COMM_WORLD)
  end function reduce_real

  integer function reduce_int(value, op) result(out)
    integer, intent(in) :: value
    type(MPI_Op), intent(in) :: op
    out = value
    if (comm_active()) call MPI_Allreduce(value, out, 1, MPI_INTEGER, op, MPI_COMM_WORLD)
  end function reduce_int

  logical function comm_any(value) result(out)
    logical, intent(in) :: value
    out = value
    if (comm_active()) call MPI_Allreduce(value, out, 1, MPI_LOGICAL, MPI_LOR, MPI_COMM_WORLD)
  end function comm_any

  !> Every rank's `values` side by side: out(:, r + 1) is rank r's.
  subroutine allgather_int(values, out)
    integer, intent(in) :: values(:)
    integer, allocatable, intent(out) :: out(:, :)
    allocate (out(size(values), n_ranks))
    if (comm_active()) then
      call MPI_Allgather(values, size(values), MPI_INTEGER, out, size(values), MPI_INTEGER, MPI_COMM_WORLD)
    else
      out(:, 1) = values
    end if
  end subroutine allgather_int

  subroutine allgather_int8(values, out)
    integer(i8), intent(in) :: values(:)
    integer(i8), allocatable, intent(out) :: out(:, :)
    allocate (out(size(values), n_ranks))
    if (comm_active()) then
      call MPI_Allgather(values, size(values), MPI_INTEGER8, out, size(values), MPI_INTEGER8, MPI_COMM_WORLD)
    else
      out(:, 1) = values
    end if
  end subroutine allgather_int8

  subroutine allgather_real(values, out)
    real(dp), intent(in) :: values(:)
    real(dp), allocatable, intent(out) :: out(:, :)
    allocate (out(size(values), n_ranks))
    if (comm_active()) then
      call MPI_Allgather(values, size(values), MPI_DOUBLE_PRECISION, out, size(values), MPI_DOUBLE_PRECISION, &
        MPI_COMM_WORLD)
    else
      out(:, 1) = values
    end if
  end subroutine allgather_real

  !> send(r + 1) values go to rank r; returns what each rank sends here.
  function comm_alltoall(send) result(received)
    integer, intent(in) :: send(:)
    integer :: received(size(send))
    received = send
    if (comm_active()) call MPI_Alltoall(send, 1, MPI_INTEGER, received, 1, MPI_INTEGER, MPI_COMM_WORLD)
  end function comm_alltoall

  !> Personalised all-to-all: send_counts(r + 1) values of `send`, in rank order, go to rank r;
  !> `received` holds what comes from each rank, in rank order.
  subroutine alltoallv_real(send, send_counts, received, receive_counts)
    real(dp), intent(in) :: send(:)
    integer, intent(in) :: send_counts(:), receive_counts(:)
    real(dp), allocatable, intent(out) :: received(:)

    allocate (received(sum(receive_counts)))
    if (.not. comm_active()) then
      received = send(1:size(received))
      return
    end if
    call MPI_Alltoallv(send, send_counts, offsets(send_counts), MPI_DOUBLE_PRECISION, received, receive_counts, &
      offsets(receive_counts), MPI_DOUBLE_PRECISION, MPI_COMM_WORLD)
  end subroutine alltoallv_real

  subroutine alltoallv_int8(send, send_counts, received, receive_counts)
    integer(i8), intent(in) :: send(:)
    integer, intent(in) :: send_counts(:), receive_counts(:)
    integer(i8), allocatable, intent(out) :: received(:)

    allocate (received(sum(receive_counts)))
    if (.not. comm_active()) then
      received = send(1:size(received))
      return
    end if
    call MPI_Alltoallv(send, send_counts, offsets(send_counts), MPI_INTEGER8, received, receive_counts, &
      offsets(receive_counts), MPI_INTEGER8, MPI_COMM_WORLD)
  end subroutine alltoallv_int8

  !> Neighbour exchange: like alltoallv, but only the ranks with something to send or receive
  !> talk, by non-blocking point-to-point messages (a halo has a few neighbours, not all ranks).
  subroutine comm_exchange(send, send_counts, received, receive_counts)
    real(dp), intent(in), contiguous, target, asynchronous :: send(:)
    integer, intent(in) :: send_counts(:), receive_counts(:)
    real(dp), intent(inout), contiguous, target, asynchronous :: received(:)
    type(MPI_Request), allocatable :: requests(:)
    integer, allocatable :: send_at(:), receive_at(:)
    integer :: r, used

    if (.not. comm_active()) then
      received(1:sum(receive_counts)) = send(1:sum(receive_counts))
      return
    end if
    send_at = offsets(send_counts) + 1
    receive_at = offsets(receive_counts) + 1
    allocate (requests(2 * n_ranks))
    used = 0
    do r = 0, n_ranks - 1
      if (receive_counts(r + 1) == 0) cycle
      used = used + 1
      call MPI_Irecv(received(receive_at(r + 1):receive_at(r + 1) + receive_counts(r + 1) - 1), receive_counts(r + 1), MPI_DOUBLE_PRECISION, r, 7, &
        MPI_COMM_WORLD, requests(used))
    end do
    do r = 0, n_ranks - 1
      if (send_counts(r + 1) == 0) cycle
      used = used + 1
      call MPI_Isend(send(send_at(r + 1):send_at(r + 1) + send_counts(r + 1) - 1), send_counts(r + 1), MPI_DOUBLE_PRECISION, r, 7, MPI_COMM_WORLD, &
        requests(used))
    end do
    call MPI_Waitall(used, requests(1:used), MPI_STATUSES_IGNORE)
  end subroutine comm_exchange

  !> Rank 0 receives every rank's `values` one after another (rank order); other ranks get an
  !> empty array.
  subroutine comm_gatherv(values, gathered)
    real(dp), intent(in) :: values(:)
    real(dp), allocatable, intent(out) :: gathered(:)
    integer, allocatable :: counts(:, :)
    integer :: counts_flat(n_ranks)

    if (.not. comm_active()) then
      gathered = values
      return
    end if
    call allgather_int([size(values)], counts)
    counts_flat = counts(1, :)
    if (my_rank == 0) then
      allocate (gathered(sum(counts_flat)))
    else
      allocate (gathered(0))
    end if
    call MPI_Gatherv(values, size(values), MPI_DOUBLE_PRECISION, gathered, counts_flat, offsets(counts_flat), &
      MPI_DOUBLE_PRECISION, 0, MPI_COMM_WORLD)
  end subroutine comm_gatherv

  !> Rank `root`'s text on every rank.
  subroutine comm_bcast_text(text, root)
    character(len=:), allocatable, intent(inout) :: text
    integer, intent(in) :: root
    integer :: length

    if (.not. comm_active()) return
    length = 0
    if (my_rank == root) length = len(text)
    call MPI_Bcast(length, 1, MPI_INTEGER, root, MPI_COMM_WORLD)
    if (my_rank /= root) then
      if (allocated(text)) deallocate (text)
      allocate (character(len=length) :: text)
    end if
    if (length > 0) call MPI_Bcast(text, length, MPI_CHARACTER, root, MPI_COMM_WORLD)
  end subroutine comm_bcast_text

  pure function offsets(counts) result(at)
    integer, intent(in) :: counts(:)
    integer :: at(size(counts))
    integer :: r

    if (size(counts) == 0) return
    at(1) = 0
    do r = 2, size(counts)
      at(r) = at(r - 1) + counts(r - 1)
    end do
  end function offsets

end module comm
