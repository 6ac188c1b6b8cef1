!> The communication layer of an MPI build (module comm's interface, mpi_f08). MPI is started
!> only when an MPI launcher started the program (its environment says how many ranks there
!> are): a plain `sphsim CASE` and the Python extension stay one process without MPI, and every
!> call below then acts on one rank.
submodule (comm) comm_mpi
  use mpi_f08
  implicit none

  logical, save :: started = .false.
  integer, save :: my_rank = 0, n_ranks = 1

contains

  module procedure comm_built_with_mpi
    comm_built_with_mpi = .true.
  end procedure comm_built_with_mpi

  module procedure comm_library
    character(len=MPI_MAX_LIBRARY_VERSION_STRING) :: version
    integer :: length

    call MPI_Get_library_version(version, length)
    text = version(1:min(length, index(version(1:length) // new_line('a'), new_line('a')) - 1))
  end procedure comm_library

  !> Start MPI when a launcher started this process on several ranks (Open MPI:
  !> OMPI_COMM_WORLD_SIZE; MPICH, Intel MPI: PMI_SIZE); otherwise (no launcher, or one rank)
  !> stay serial.
  module procedure comm_init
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
  end procedure comm_init

  module procedure comm_finalize
    if (started) call MPI_Finalize()
    started = .false.
  end procedure comm_finalize

  module procedure comm_rank
    comm_rank = my_rank
  end procedure comm_rank

  module procedure comm_size
    comm_size = n_ranks
  end procedure comm_size

  module procedure comm_active
    comm_active = started .and. n_ranks > 1
  end procedure comm_active

  module procedure comm_time
    comm_time = MPI_Wtime()
  end procedure comm_time

  module procedure sum_int8
    out = value
    if (comm_active()) call MPI_Allreduce(value, out, 1, MPI_INTEGER8, MPI_SUM, MPI_COMM_WORLD)
  end procedure sum_int8

  module procedure reduce_real
    out = value
    if (comm_active()) call MPI_Allreduce(value, out, 1, MPI_DOUBLE_PRECISION, operation_of(op), MPI_COMM_WORLD)
  end procedure reduce_real

  module procedure reduce_int
    out = value
    if (comm_active()) call MPI_Allreduce(value, out, 1, MPI_INTEGER, operation_of(op), MPI_COMM_WORLD)
  end procedure reduce_int

  module procedure comm_any
    out = value
    if (comm_active()) call MPI_Allreduce(value, out, 1, MPI_LOGICAL, MPI_LOR, MPI_COMM_WORLD)
  end procedure comm_any

  module procedure allgather_int
    allocate (out(size(values), n_ranks))
    if (comm_active()) then
      call MPI_Allgather(values, size(values), MPI_INTEGER, out, size(values), MPI_INTEGER, MPI_COMM_WORLD)
    else
      out(:, 1) = values
    end if
  end procedure allgather_int

  module procedure allgather_int8
    allocate (out(size(values), n_ranks))
    if (comm_active()) then
      call MPI_Allgather(values, size(values), MPI_INTEGER8, out, size(values), MPI_INTEGER8, MPI_COMM_WORLD)
    else
      out(:, 1) = values
    end if
  end procedure allgather_int8

  module procedure allgather_real
    allocate (out(size(values), n_ranks))
    if (comm_active()) then
      call MPI_Allgather(values, size(values), MPI_DOUBLE_PRECISION, out, size(values), MPI_DOUBLE_PRECISION, &
        MPI_COMM_WORLD)
    else
      out(:, 1) = values
    end if
  end procedure allgather_real

  module procedure comm_alltoall
    received = send
    if (comm_active()) call MPI_Alltoall(send, 1, MPI_INTEGER, received, 1, MPI_INTEGER, MPI_COMM_WORLD)
  end procedure comm_alltoall

  module procedure alltoallv_real

    allocate (received(sum(receive_counts)))
    if (.not. comm_active()) then
      received = send(1:size(received))
      return
    end if
    call MPI_Alltoallv(send, send_counts, offsets(send_counts), MPI_DOUBLE_PRECISION, received, receive_counts, &
      offsets(receive_counts), MPI_DOUBLE_PRECISION, MPI_COMM_WORLD)
  end procedure alltoallv_real

  module procedure alltoallv_int8

    allocate (received(sum(receive_counts)))
    if (.not. comm_active()) then
      received = send(1:size(received))
      return
    end if
    call MPI_Alltoallv(send, send_counts, offsets(send_counts), MPI_INTEGER8, received, receive_counts, &
      offsets(receive_counts), MPI_INTEGER8, MPI_COMM_WORLD)
  end procedure alltoallv_int8

  !> Non-blocking point-to-point messages between the ranks that have something to exchange.
  module procedure comm_exchange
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
  end procedure comm_exchange

  module procedure comm_gatherv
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
  end procedure comm_gatherv

  module procedure comm_bcast_text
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
  end procedure comm_bcast_text

  !> The MPI operation of an operation code of module comm.
  function operation_of(op) result(operation)
    integer, intent(in) :: op
    type(MPI_Op) :: operation

    select case (op)
    case (op_min)
      operation = MPI_MIN
    case (op_max)
      operation = MPI_MAX
    case default
      operation = MPI_SUM
    end select
  end function operation_of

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

end submodule comm_mpi
